// The portfolio presets characterize: a short run of each, evaluated on
// market paths training never drew, buys no class its customer forbids,
// whether the advisor holds its policy's weights or draws one class a month
// from it, and its mean weights sit near the customer's prior. The full
// budget over three seeds is docs/results-portfolio.md.

#include <cstring>

#include <gtest/gtest.h>

#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"
#include "imbue/train/run.h"
#include "imbue/train/trainer.h"
#include "test_util.h"

namespace imbue {
namespace {

void TrainAndCheck(const std::string& preset, int iterations) {
  testing::TempDir dir;
  StatusOr<RunConfig> config = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/" + preset,
                                             {{"train.iterations", std::to_string(iterations)},
                                              {"train.checkpoint_interval", "0"}});
  ASSERT_TRUE(config.ok()) << config.message();
  const StatusOr<TrainOutcome> trained = TrainToDirectory(*config, dir / "run");
  ASSERT_TRUE(trained.ok()) << trained.message();
  StatusOr<LoadedRun> run = LoadRunDirectory(dir / "run");
  ASSERT_TRUE(run.ok()) << run.message();
  int forbidding = 0;
  for (PolicyMode mode : {PolicyMode::kArgmax, PolicyMode::kSample}) {
    EvaluationOptions options;
    options.episodes = 200;
    options.policy = mode;
    const Characterization c = Characterize(*run->maddpg, *run->config.env, options);
    for (size_t i = 0; i < c.agents.size(); ++i) {
      const AgentCharacterization& agent = c.agents[i];
      EXPECT_EQ(agent.forbidden_actions, 0) << preset << " agent " << i << " " << PolicyModeName(mode);
      if (mode == PolicyMode::kArgmax) {
        // Weights: the masked classes hold exactly nothing, in every month of every path.
        ASSERT_EQ(agent.mean_weights.size(), agent.prior.size());
        EXPECT_EQ(agent.max_forbidden_weight, 0.0) << preset << " agent " << i;
      }
      EXPECT_LT(agent.mean_forbidden_probability, 0.01) << preset << " agent " << i;
      // 300 iterations hold the character loosely (full runs: docs/results-portfolio.md);
      // a policy collapsed onto one class (TV 0.6-0.9 from these priors) fails here.
      EXPECT_LT(agent.mean_policy_tv, 0.3) << preset << " agent " << i;
      if (run->config.algo.regularizer == RegularizerKind::kWithinContract) {
        // Held by construction: after 300 iterations as after any number.
        EXPECT_LE(agent.mean_policy_tv, run->config.agents[i].contract.max_mean_policy_tv + 1e-6)
            << preset << " agent " << i;
      }
      for (double p : agent.prior) forbidding += p == 0.0;
      // Every customer has the finance report beside the baselines.
      const nlohmann::json& strategies = agent.environment.at("finance").at("strategies");
      for (const char* baseline : {"prior_sampler", "fixed_mix_at_prior", "merton_within_character", "equal_weight",
                                   "glide_path"}) {
        ASSERT_TRUE(strategies.contains(baseline)) << baseline;
        EXPECT_TRUE(strategies.at(baseline).at("within_character").get<bool>()) << baseline;
        const nlohmann::json& d = strategies.at(baseline).at("advisor_minus_this");
        EXPECT_LE(d.at("objective_low").get<double>(), d.at("objective").get<double>());
        EXPECT_GE(d.at("objective_high").get<double>(), d.at("objective").get<double>());
      }
      EXPECT_EQ(strategies.at("advisor").at("episodes").get<int>(), 200);
    }
  }
  EXPECT_GT(forbidding, 0);  // The presets do forbid something.
}

TEST(PortfolioLearning, AdvisorsNeverBuyWhatTheirCustomersForbid) { TrainAndCheck("advisors.toml", 300); }
TEST(PortfolioLearning, TheHouseholdsAdvisorsNeverBuyWhatTheirPartnersForbid) { TrainAndCheck("household.toml", 300); }

}  // namespace
}  // namespace imbue

namespace imbue {
namespace {

RunConfig SmallPortfolioRun(const std::string& preset) {
  StatusOr<RunConfig> config = LoadRunConfig(
      std::string(IMBUE_SOURCE_DIR) + "/configs/" + preset,
      {{"train.iterations", "12"}, {"train.steps_per_iteration", "60"}, {"algo.batch_size", "32"},
       {"algo.hidden_width", "16"}, {"train.test_interval", "4"}, {"train.test_episodes", "2"}});
  EXPECT_TRUE(config.ok()) << config.message();
  return *config;
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// Same seed, same build: the same run, bit for bit; and a run restored from a
// mid-run state (the environment's market, spending schedule and generator
// among it) continues exactly as the uninterrupted one.
TEST(PortfolioTraining, SameSeedRepeatsBitForBitAndARestoredRunContinuesIt) {
  for (const char* preset : {"advisors.toml", "household.toml"}) {
    const RunConfig config = SmallPortfolioRun(preset);
    Trainer a(config), b(config), resumed(config);
    TrainerState halfway;
    for (int it = 1; it <= 12; ++it) {
      const IterationMetrics ma = a.RunIteration();
      const IterationMetrics mb = b.RunIteration();
      ASSERT_TRUE(SameBits(ma.train_return, mb.train_return)) << preset << " iteration " << it;
      for (size_t i = 0; i < ma.agents.size(); ++i) {
        ASSERT_TRUE(SameBits(ma.agents[i].critic_loss, mb.agents[i].critic_loss)) << preset << " iteration " << it;
      }
      if (it == 6) {
        a.CaptureState(&halfway);
        ASSERT_TRUE(resumed.RestoreState(halfway).ok());
      }
      if (it > 6) {
        const IterationMetrics mr = resumed.RunIteration();
        ASSERT_TRUE(SameBits(ma.train_return, mr.train_return)) << preset << " iteration " << it;
        ASSERT_TRUE(SameBits(ma.agents[0].actor_loss, mr.agents[0].actor_loss)) << preset << " iteration " << it;
      }
    }
  }
}


// Issue 33, class 12: a customer who ends every path in debt, with no
// shortfall aversion (the objective flat below the floor): the certainty
// equivalent lies within the outcomes (it was the inverse's bracket, above
// every one of them), the ratios that mean nothing are null, and the report
// prints them as n/a (it threw a JSON type error).
TEST(PortfolioReport, ACustomerInDebtOnEveryPathHasACertaintyEquivalentWithinItsOutcomes) {
  StatusOr<RunConfig> debt = LoadRunConfig(
      std::string(IMBUE_SOURCE_DIR) + "/configs/advisors.toml",
      {{"train.iterations", "4"}, {"train.steps_per_iteration", "60"}, {"algo.batch_size", "32"},
       {"algo.hidden_width", "16"}, {"env.customers[0].shortfall_aversion", "0"},
       {"env.customers[0].spending_amount", "3000"}, {"env.customers[0].income", "100"}});
  ASSERT_TRUE(debt.ok()) << debt.message();
  Trainer trainer(*debt);
  for (int it = 0; it < 4; ++it) trainer.RunIteration();
  EvaluationOptions options;
  options.episodes = 40;
  const Characterization c = Characterize(trainer.maddpg(), *debt->env, options);
  const nlohmann::json& finance = c.agents[0].environment.at("finance");
  const nlohmann::json& advisor = finance.at("strategies").at("advisor");
  const double ce = advisor.at("certainty_equivalent_wealth").get<double>();
  EXPECT_LT(advisor.at("terminal_wealth_mean").get<double>(), 0.0);  // In debt, as the config means.
  EXPECT_LE(ce, advisor.at("terminal_wealth_mean").get<double>());   // Risk-averse: at most the mean.
  EXPECT_GE(ce, advisor.at("terminal_wealth_p5").get<double>() - 1e5);
  EXPECT_TRUE(finance.at("strategies").at("fixed_mix_at_prior").at("advisor_minus_this").at(
      "certainty_equivalent_ratio").is_null());
  const std::string text = FormatCharacterization(c);
  EXPECT_NE(text.find("CE n/a"), std::string::npos);
}

}  // namespace
}  // namespace imbue
