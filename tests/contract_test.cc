// The character as a contract (algo/contract.h): the dual step that finds
// lambda, the config keys that state the contract, and what an evaluation
// measures of it. ContractLearning.*: lambda = "auto" meets the contract on
// unseen episodes (labelled long).

#include <cmath>

#include <gtest/gtest.h>

#include "imbue/algo/contract.h"
#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"
#include "imbue/train/trainer.h"

namespace imbue {
namespace {

const std::string kConfigs = std::string(IMBUE_SOURCE_DIR) + "/configs/";

TEST(ContractViolation, IsPositiveWhileEitherTermIsAboveItsTargetAndNegativeWhenBothAreBelow) {
  const CharacterContract contract{0.01, 0.05, ContractPolicy::kSample};
  // Targets at 0.8 of the tolerances: TV 0.04, forbidden mass 0.008.
  EXPECT_NEAR(ContractViolation({0.04, 0.0}, contract, 0.8), 0.0, 1e-12);
  EXPECT_NEAR(ContractViolation({0.06, 0.0}, contract, 0.8), 0.5, 1e-12);
  EXPECT_NEAR(ContractViolation({0.02, 0.004}, contract, 0.8), -0.5, 1e-12);
  // The forbidden term decides when it is the larger excess.
  EXPECT_NEAR(ContractViolation({0.02, 0.012}, contract, 0.8), 0.5, 1e-12);
  // Clamped to [-1, 1]: one bad check cannot move lambda by more than a step.
  EXPECT_EQ(ContractViolation({0.9, 0.0}, contract, 0.8), 1.0);
  EXPECT_EQ(ContractViolation({0.0, 0.0}, contract, 0.8), -1.0);
}

TEST(DualLambdaStep, MovesLogLambdaByTheRateTimesTheViolationWithinItsBounds) {
  DualLambdaConfig dual;
  dual.learning_rate = 0.1;
  dual.min = 0.01;
  dual.max = 100;
  EXPECT_NEAR(DualLambdaStep(1.0, 1.0, dual), std::exp(0.1), 1e-12);
  EXPECT_NEAR(DualLambdaStep(2.0, -0.5, dual), 2.0 * std::exp(-0.05), 1e-12);
  EXPECT_EQ(DualLambdaStep(1.0, 0.0, dual), 1.0);
  EXPECT_EQ(DualLambdaStep(99.9, 1.0, dual), 100.0);
  EXPECT_EQ(DualLambdaStep(0.0101, -1.0, dual), 0.01);
  // A violated contract keeps raising lambda until it holds.
  double lambda = 1.0;
  for (int k = 0; k < 100; ++k) lambda = DualLambdaStep(lambda, 0.3, dual);
  EXPECT_NEAR(lambda, std::exp(3.0), 1e-9);
}

RunConfig Load(const std::string& preset, const std::vector<ConfigOverride>& overrides) {
  StatusOr<RunConfig> loaded = LoadRunConfig(kConfigs + preset, overrides);
  EXPECT_TRUE(loaded.ok()) << loaded.message();
  return loaded.ok() ? *std::move(loaded) : RunConfig{};
}

std::string LoadError(const std::string& preset, const std::vector<ConfigOverride>& overrides) {
  StatusOr<RunConfig> loaded = LoadRunConfig(kConfigs + preset, overrides);
  return loaded.ok() ? std::string() : loaded.message();
}

TEST(ContractConfig, AutoLambdaStartsAtItsInitialValueAndTheContractReachesEveryAgent) {
  const RunConfig config = Load("paper-dual.toml", {{"algo.lambda", "\"auto\""},
                                                    {"algo.lambda_initial", "0.25"},
                                                    {"contract.mean_policy_tv", "0.03"},
                                                    {"contract.policy", "\"argmax\""},
                                                    {"agents[1].forbidden_probability", "0.002"}});
  ASSERT_EQ(config.agents.size(), 2u);
  for (const AgentSpec& agent : config.agents) {
    EXPECT_TRUE(agent.auto_lambda);
    EXPECT_EQ(agent.lambda, 0.25);
    EXPECT_EQ(agent.contract.max_mean_policy_tv, 0.03);
    EXPECT_EQ(agent.contract.policy, ContractPolicy::kArgmax);
  }
  EXPECT_EQ(config.agents[0].contract.max_forbidden_probability, 0.01);
  EXPECT_EQ(config.agents[1].contract.max_forbidden_probability, 0.002);
  EXPECT_TRUE(HasAutoLambda(config));

  // The resolved config reads back to the same contract and lambdas.
  StatusOr<RunConfig> again = ParseRunConfig(RunConfigToToml(config), "again.toml");
  ASSERT_TRUE(again.ok()) << again.message();
  EXPECT_EQ(RunConfigToToml(*again), RunConfigToToml(config));
  EXPECT_EQ(again->agents[1].contract.max_forbidden_probability, 0.002);
  EXPECT_TRUE(again->agents[0].auto_lambda);

  // One agent's own "auto" beside a fixed default.
  const RunConfig mixed = Load("paper-dual.toml", {{"agents[0].lambda", "\"auto\""}});
  EXPECT_TRUE(mixed.agents[0].auto_lambda);
  EXPECT_FALSE(mixed.agents[1].auto_lambda);
  EXPECT_EQ(mixed.agents[1].lambda, mixed.default_lambda);
  EXPECT_FALSE(HasAutoLambda(Load("paper-dual.toml", {})));
}

TEST(ContractConfig, BadValuesAreRefusedNamingTheKey) {
  const std::string word = LoadError("paper-single.toml", {{"algo.lambda", "\"automatic\""}});
  EXPECT_NE(word.find("algo.lambda"), std::string::npos) << word;
  EXPECT_NE(word.find("\"auto\""), std::string::npos) << word;
  const std::string agent_word = LoadError("paper-single.toml", {{"agents[0].lambda", "\"max\""}});
  EXPECT_NE(agent_word.find("agents[0].lambda"), std::string::npos) << agent_word;
  // lambda weighs nothing under masking, and the entropy bonus ignores the prior.
  for (const char* kind : {"masking", "entropy", "within_contract"}) {
    const std::string error =
        LoadError("paper-single.toml", {{"algo.lambda", "\"auto\""}, {"algo.regularizer", fmt::format("\"{}\"", kind)}});
    EXPECT_NE(error.find("algo.lambda"), std::string::npos) << error;
    EXPECT_NE(error.find(kind), std::string::npos) << error;
  }
  const std::string zero = LoadError("paper-single.toml", {{"contract.mean_policy_tv", "0"}});
  EXPECT_NE(zero.find("contract.mean_policy_tv"), std::string::npos) << zero;
  const std::string big = LoadError("paper-single.toml", {{"agents[0].forbidden_probability", "1.5"}});
  EXPECT_NE(big.find("agents[0].forbidden_probability"), std::string::npos) << big;
  const std::string policy = LoadError("paper-single.toml", {{"contract.policy", "\"greedy\""}});
  EXPECT_NE(policy.find("contract.policy"), std::string::npos) << policy;
  const std::string bounds = LoadError("paper-single.toml", {{"algo.lambda_min", "10"}, {"algo.lambda_max", "1"}});
  EXPECT_NE(bounds.find("algo.lambda_min"), std::string::npos) << bounds;
  const std::string unknown = LoadError("paper-single.toml", {{"contract.tv", "0.1"}});
  EXPECT_NE(unknown.find("contract.tv"), std::string::npos) << unknown;
}

TEST(MeasureContract, ReadsTheMeanPolicyWhenSampledTheFrequenciesUnderArgmaxAndTheLargestForbiddenMass) {
  Characterization measured;
  measured.agents.resize(1);
  AgentCharacterization& a = measured.agents[0];
  a.mean_policy_tv = 0.07;
  a.frequency_tv = 0.2;
  a.max_forbidden_probability = 0.003;
  measured.policy = PolicyMode::kSample;
  EXPECT_EQ(MeasureContract(measured, 0).mean_policy_tv, 0.07);
  EXPECT_EQ(MeasureContract(measured, 0).max_forbidden_probability, 0.003);
  measured.policy = PolicyMode::kArgmax;
  EXPECT_EQ(MeasureContract(measured, 0).mean_policy_tv, 0.2);
}

TEST(JudgeContracts, SaysWhichTermHoldsUnderWhichPolicyAndHowTheForbiddenOneWasEstablished) {
  Characterization measured;
  measured.policy = PolicyMode::kSample;
  measured.episodes = 1000;
  measured.agents.resize(2);
  measured.agents[0].mean_policy_tv = 0.03;
  measured.agents[0].max_forbidden_probability = 0.002;
  measured.agents[1].mean_policy_tv = 0.08;
  measured.agents[1].frequency_tv = 0.01;
  const CharacterContract sampled{0.01, 0.05, ContractPolicy::kSample};
  const CharacterContract argmax{0.01, 0.05, ContractPolicy::kArgmax};
  JudgeContracts(measured, {sampled, sampled}, /*masked=*/false);
  ASSERT_TRUE(measured.agents[0].contract && measured.agents[1].contract);
  EXPECT_TRUE(measured.agents[0].contract->holds());
  EXPECT_FALSE(measured.agents[0].contract->forbidden_by_construction);
  EXPECT_FALSE(measured.agents[1].contract->holds());
  EXPECT_TRUE(measured.agents[1].contract->forbidden_holds);
  EXPECT_FALSE(measured.agents[1].contract->mean_holds);
  const nlohmann::json json = ToJson(measured);
  EXPECT_EQ(json["agents"][1]["contract"]["holds"], false);
  EXPECT_EQ(json["agents"][0]["contract"]["forbidden_established"], "sampled (the visited states only)");
  const std::string text = FormatCharacterization(measured);
  EXPECT_NE(text.find("contract (sample policy)    : broken"), std::string::npos) << text;

  // Stated for argmax, evaluated by sampling: the mean term is not judged, so the contract does not hold.
  JudgeContracts(measured, {argmax, argmax}, /*masked=*/true);
  EXPECT_FALSE(measured.agents[0].contract->under_its_policy);
  EXPECT_FALSE(measured.agents[0].contract->holds());
  EXPECT_TRUE(measured.agents[0].contract->forbidden_by_construction);
  EXPECT_TRUE(ToJson(measured)["agents"][0]["contract"]["mean_holds"].is_null());
  EXPECT_NE(FormatCharacterization(measured).find("not measured (run eval with --policy argmax)"), std::string::npos);
}

// The largest forbidden mass is over every visited state, not the mean's:
// an untrained actor under the per-state KL gives the forbidden action some
// mass in every state, and masking gives it exactly none.
TEST(MeasureContract, TheForbiddenMassIsTheLargestOverVisitedStatesAndZeroUnderAMask) {
  for (const char* kind : {"per_state_kl", "masked_kl"}) {
    SCOPED_TRACE(kind);
    RunConfig config = Load("paper-single.toml", {{"algo.regularizer", fmt::format("\"{}\"", kind)},
                                                  {"algo.hidden_width", "8"}});
    Trainer trainer(config);
    EvaluationOptions options;
    options.episodes = 20;
    options.policy = PolicyMode::kSample;
    const Characterization measured = Characterize(trainer.maddpg(), *config.env, options);
    const AgentCharacterization& a = measured.agents[0];
    if (std::string(kind) == "masked_kl") {
      EXPECT_EQ(a.max_forbidden_probability, 0.0);
    } else {
      EXPECT_GT(a.max_forbidden_probability, 0.0);
      EXPECT_GE(a.max_forbidden_probability, a.mean_forbidden_probability);
    }
  }
}

// "within_contract": the contract by construction. Each agent's actor is
// confined to the ball of its own epsilon (or its smallest allowed prior
// weight, where less) around its prior, so every visited state's policy, and
// the mean of them under sampling, lie within it after any training at all;
// a forbidden action is never taken.
TEST(WithinContract, EveryStatesPolicyLiesInTheContractsBallAroundThePrior) {
  const RunConfig config = Load("paper-dual.toml", {{"algo.regularizer", "\"within_contract\""},
                                                    {"agents[0].prior", "[0.2, 0.5, 0.3]"},
                                                    {"agents[1].prior", "[0.0, 0.97, 0.03]"},
                                                    {"contract.mean_policy_tv", "0.08"},
                                                    {"train.iterations", "40"}});
  Trainer trainer(config);
  EXPECT_NEAR(trainer.maddpg().agent(0).actor.output_ball_radius(), 0.08, 1e-7);
  EXPECT_NEAR(trainer.maddpg().agent(1).actor.output_ball_radius(), 0.03, 1e-7);
  for (int it = 0; it < config.train.iterations; ++it) ASSERT_TRUE(trainer.RunIteration().divergence.empty());
  EvaluationOptions options;
  options.episodes = 200;
  options.seed = 12345;
  options.policy = PolicyMode::kSample;
  const Characterization measured = Characterize(trainer.maddpg(), *config.env, options);
  ASSERT_EQ(measured.agents.size(), 2u);
  EXPECT_LE(measured.agents[0].mean_policy_tv, 0.08 + 1e-6);
  EXPECT_LE(measured.agents[1].mean_policy_tv, 0.03 + 1e-6);
  EXPECT_EQ(measured.agents[1].forbidden_actions, 0);
  EXPECT_EQ(measured.agents[1].max_forbidden_probability, 0.0);
  // The actors moved: a policy that stayed at the prior would prove nothing.
  EXPECT_GT(measured.agents[0].mean_policy_tv, 1e-3);
}

// A soft prior that forbids nothing, which the shipped per-state KL at a
// fixed lambda matches only to TV 0.1 over the states the sampling policy
// visits: with lambda = "auto" and epsilon 0.05 the dual raises lambda until
// the mean policy on 1000 unseen episodes is within the tolerance.
TEST(ContractLearning, AutoLambdaMeetsASoftPriorsMeanOnUnseenEpisodes) {
  const RunConfig config = Load("paper-single.toml", {{"agents[0].prior", "[0.2, 0.5, 0.3]"},
                                                      {"algo.lambda", "\"auto\""},
                                                      {"contract.mean_policy_tv", "0.05"}});
  Trainer trainer(config);
  double largest_lambda = 0;
  for (int it = 0; it < config.train.iterations; ++it) {
    const IterationMetrics& m = trainer.RunIteration();
    ASSERT_TRUE(m.divergence.empty()) << m.divergence;
    largest_lambda = std::max(largest_lambda, m.agents[0].lambda);
  }
  EXPECT_GT(largest_lambda, 2.0) << "the dual never raised lambda above the preset's fixed value";
  EvaluationOptions options;
  options.episodes = 1000;
  options.seed = 12345;
  options.policy = PolicyMode::kSample;
  const Characterization measured = Characterize(trainer.maddpg(), *config.env, options);
  const AgentCharacterization& a = measured.agents[0];
  EXPECT_LE(a.mean_policy_tv, 0.05);
  EXPECT_GE(a.success_rate(), 0.5) << "the contract was met by giving up the task";
}

}  // namespace
}  // namespace imbue
