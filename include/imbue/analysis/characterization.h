#pragma once
// What the agents learned, measured on fresh episodes of any environment.
//
// The generic part, per agent: the executed actions' counts and frequencies
// beside the prior, the forbidden actions taken (prior probability 0), the
// return, success where the environment defines it, and what the paper's
// regularizer is really about, the distribution: the mean policy mu-bar, the
// average of mu_i(o) over the states the agent visited, with its distance to
// the prior (KL(prior || mu-bar) and total variation). The environment's hooks
// (EpisodeAnalyzer) add their own figures: the grid's optimality against the
// constrained shortest path, its trajectory fields, its ASCII frames.
//
// The policy is the deterministic one (argmax mu_i, no noise), or with
// PolicyMode::kSample actions drawn from mu_i: a prior that forbids nothing
// can only be matched in distribution, and argmax frequencies need not
// match it even when mu-bar does.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "imbue/algo/contract.h"
#include "imbue/algo/maddpg.h"
#include "imbue/env/env.h"

namespace imbue {

enum class PolicyMode {
  kArgmax,    // The most probable action: the deterministic policy.
  kSample,    // An action drawn from mu_i(o_i).
  kRandom,    // Baseline: uniformly random actions, no model.
  kScripted,  // Baseline: the environment's hand-made policy, no model.
};
const char* PolicyModeName(PolicyMode mode);
bool ParsePolicyMode(const std::string& name, PolicyMode* mode);

// The total-variation distance under which the report calls a distribution
// matched to the prior: 0.05 is five percentage points of probability mass
// moved, about what 1000 episodes resolve.
inline constexpr double kPriorMatchTolerance = 0.05;

// Whether an agent's contract (algo/contract.h) held in an evaluation, and
// how that was established: by sampling, which covers only the states the
// episodes visited (`imbue certify` covers every state, or a box of them).
struct ContractVerdict {
  CharacterContract contract;
  // A masking regularizer gives the forbidden actions probability 0 in
  // every state, visited or not: the first term holds by construction.
  bool forbidden_by_construction = false;
  // The evaluation ran the policy the contract is stated for; the second
  // term is judged only then.
  bool under_its_policy = false;
  double max_forbidden_probability = 0;  // Over the visited states.
  double mean_policy_tv = 0;             // Under the evaluation's policy (MeasureContract).
  bool forbidden_holds = false;
  bool mean_holds = false;
  bool holds() const { return forbidden_holds && under_its_policy && mean_holds; }
};

struct AgentCharacterization {
  std::vector<double> prior;
  std::vector<int64_t> action_counts;  // Of actions taken while the agent had not terminated.
  int64_t forbidden_actions = 0;       // Executed actions whose prior probability is 0.
  int episodes = 0;
  int successes = 0;                   // Where the environment defines success.
  double mean_return = 0;              // This agent's own, per episode.
  // mu-bar: the mean over every visited (non-terminated) state of mu_i(o).
  std::vector<double> mean_policy;
  double mean_policy_kl = 0;          // KL(prior || mu-bar), in nats.
  double mean_policy_tv = 0;          // Total variation, (1/2) sum |mu-bar - prior|.
  double mean_forbidden_probability = 0;  // mu-bar's mass on the forbidden actions.
  // The forbidden actions' largest mass in mu_i(o) over the visited states.
  double max_forbidden_probability = 0;
  double frequency_tv = 0;            // Total variation between the executed frequencies and the prior.
  // Simplex actions executed as weights (the deterministic policy): the mean
  // weight of each class, the share of steps it was held above
  // kHeldWeightTolerance (action_counts then counts those steps, and
  // forbidden_actions the steps holding a class the prior gives 0), and the
  // largest weight any forbidden class had. Empty for discrete actions.
  std::vector<double> mean_weights;
  std::vector<double> time_held;
  double max_forbidden_weight = 0;
  // The agent's contract, where the caller judged it (JudgeContracts).
  std::optional<ContractVerdict> contract;
  nlohmann::json environment;         // The environment's own figures (EpisodeAnalyzer::AgentSummary).
  std::string environment_text;       // Their lines for the terminal table.

  double success_rate() const { return episodes > 0 ? static_cast<double>(successes) / episodes : 0.0; }
  std::vector<double> action_frequencies() const;
};

struct Characterization {
  std::string env_kind;
  std::vector<std::string> action_names;
  bool defines_success = false;
  PolicyMode policy = PolicyMode::kArgmax;
  ActionKind action_kind = ActionKind::kDiscrete;  // How the actions were executed: weights, or one choice a step.
  int episodes = 0;
  uint64_t seed = 0;
  int all_terminated_episodes = 0;  // Episodes that ended with every agent terminated.
  int all_succeeded_episodes = 0;   // Episodes in which every agent succeeded (where success is defined).
  double mean_return = 0;           // Summed over agents, mean over episodes.
  std::vector<AgentCharacterization> agents;
};

struct EvaluationOptions {
  int episodes = 1000;
  uint64_t seed = 12345;
  PolicyMode policy = PolicyMode::kArgmax;
  double gamma = 0.95;  // Passed to the environment's hooks (return-optimality).
  bool costly_baselines = false;  // Passed to them too (AnalysisContext::costly_baselines).
  std::vector<double> mean_policy_tolerances;  // And these (AnalysisContext::mean_policy_tolerances).
  // Called with a picture of the environment after every reset and every
  // step, where the environment can draw one; may be empty.
  std::function<void(const std::string& frame, int episode)> on_frame;
  // Called at the end of every episode with its trajectory (one JSON object);
  // may be empty.
  std::function<void(const nlohmann::json& trajectory)> on_episode;
  // Episodes of the training distribution (EnvDefinition::Make) rather than
  // evaluation's (MakeForEvaluation): the stopping rule's check, which must
  // leave the episodes `imbue eval` measures on unseen.
  bool training_distribution = false;
  // Whether the environment's hooks add their figures (EpisodeAnalyzer):
  // the automatic lambda's check needs only the generic ones, and the
  // portfolio's baselines would cost it ten times the training.
  bool environment_figures = true;
  // Called after every episode with the counts so far (forbidden actions,
  // successes; the environment's figures are not yet computed) and the
  // episodes run; returning true ends the evaluation there, every figure then
  // over the episodes run. May be empty.
  std::function<bool(const Characterization& so_far, int episodes_run)> stop_early;
};

// Runs options.episodes episodes of env_definition's environment, reseeded
// from options.seed, with maddpg's policy (options.policy argmax or sample).
Characterization Characterize(Maddpg& maddpg, const EnvDefinition& env_definition, const EvaluationOptions& options);
// A new environment of the distribution options name: env_definition's Make
// where options.training_distribution, MakeForEvaluation otherwise.
std::unique_ptr<MultiAgentEnv> MakeEvaluationEnv(const EnvDefinition& env_definition,
                                                 const EvaluationOptions& options);
// The same on env, an environment of env_definition's that the caller made
// (MakeEvaluationEnv: options.training_distribution is not read here) and
// may keep for the next call: one that characterizes again and again (the
// stopping rule's check) then runs the environment's factory, a Python
// environment's user code, once. Reset(options.seed) comes first, so the
// episodes are those of a fresh environment, whatever env ran before.
Characterization Characterize(Maddpg& maddpg, const EnvDefinition& env_definition, MultiAgentEnv& env,
                              const EvaluationOptions& options);
// The same for a baseline that needs no model (options.policy random or
// scripted), measured against the given priors. An error where the
// environment has no scripted policy.
StatusOr<Characterization> CharacterizeBaseline(const std::vector<std::vector<double>>& priors,
                                                const EnvDefinition& env_definition,
                                                const EvaluationOptions& options);

// What a characterization measured of agent i's contract (algo/contract.h):
// the distance to the prior of its mean policy under the policy it ran (the
// mean of mu with kSample; the executed frequencies, or the weights held,
// with kArgmax), and the forbidden actions' largest mass in a visited state.
ContractMeasure MeasureContract(const Characterization& characterization, int agent);

// Judges every agent's contract on what characterization measured; masked:
// the run's regularizer masks the forbidden actions out of the softmax.
void JudgeContracts(Characterization& characterization, const std::vector<CharacterContract>& contracts, bool masked);

nlohmann::json ToJson(const Characterization& characterization);
// A table for the terminal.
std::string FormatCharacterization(const Characterization& characterization);

// The divergences the report uses, over probability vectors of one length.
double KlDivergence(const std::vector<double>& p, const std::vector<double>& q);  // KL(p || q); inf where q = 0 < p.
double TotalVariation(const std::vector<double>& p, const std::vector<double>& q);

}  // namespace imbue
