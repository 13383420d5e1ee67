#pragma once
// A run's whole configuration: one plain struct per component, gathered in
// RunConfig, read from TOML with every key typed and range-checked.
//
// Errors are values: LoadRunConfig returns the config or a Status whose
// message names the key path (e.g. "agents[1].prior") and what was expected.
// The [env] table's kind (default "grid") picks the environment
// (env/registry.h), whose own reader checks the rest of the table.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "imbue/algo/exploration.h"
#include "imbue/algo/maddpg.h"
#include "imbue/core/status.h"
#include "imbue/env/env.h"
#include "imbue/nn/matmul.h"

namespace imbue {

// Which kernel computes the networks' matrix products (nn/matmul.h): the
// blocked AVX-512 kernel, the bf16 kernel (AVX512-BF16, for the products
// train.bf16_products names), Eigen's products, or kAuto, the blocked kernel
// where the build has it and Eigen's products where it does not or where
// train.threads asks for Eigen's threads. kFastest is the bf16 kernel where
// the build has it and train.threads is 1, else kAuto's pick: for configs
// whose learning was checked on bf16 (the tuned paper presets), so that they
// take the fastest kernel without being refused where bf16 is missing.
enum class MatmulChoice { kAuto, kBlocked, kBf16, kEigen, kFastest };
// Every choice, in the order error messages list them.
inline constexpr MatmulChoice kMatmulChoices[] = {MatmulChoice::kAuto, MatmulChoice::kBlocked, MatmulChoice::kBf16,
                                                  MatmulChoice::kEigen, MatmulChoice::kFastest};
const char* MatmulChoiceName(MatmulChoice choice);
bool ParseMatmulChoice(const std::string& name, MatmulChoice* choice);
// Whether a run with this choice may compute on the bf16 kernel, and so
// reads train.bf16_products.
inline bool MayUseBf16(MatmulChoice choice) { return choice == MatmulChoice::kBf16 || choice == MatmulChoice::kFastest; }

// train.stop_when: whether a run ends before train.iterations once its agents
// are characterized (train/stopping.h). The budget, train.iterations, still
// sets the exploration schedule, so a stopped run is exactly the first
// iterations of the run that was not stopped.
enum class StopWhen { kNever, kCharacterized };
const char* StopWhenName(StopWhen when);
bool ParseStopWhen(const std::string& name, StopWhen* when);

// The stopping rule and its thresholds: every check_interval iterations the
// deterministic policy runs the same `episodes` training-distribution
// episodes; the run stops after `patience` consecutive checks that pass.
struct StopRule {
  StopWhen when = StopWhen::kNever;
  int interval = 10;             // train.stop_interval; when not given, train.test_interval.
  int episodes = 100;            // train.stop_episodes.
  int patience = 2;              // train.stop_patience: consecutive passing checks.
  int max_forbidden = 0;         // train.stop_max_forbidden: per agent, actions its prior forbids.
  double min_success = 1.0;      // train.stop_min_success: per agent, where the environment defines success.
  double min_optimal = 0.95;     // train.stop_min_optimal: per agent, where the analyzer reports optimal_fraction.
  double max_policy_tv = -1;     // train.stop_max_policy_tv: per agent, TV(mu-bar, prior); negative: off.
};

struct TrainConfig {
  int iterations = 3000;
  int steps_per_iteration = 256;   // Joint environment steps collected per iteration.
  int updates_per_iteration = 2;   // Gradient updates (batches) per iteration.
  int test_interval = 10;          // Iterations between testing-return measurements.
  int test_episodes = 10;          // Deterministic episodes per testing-return measurement.
  int checkpoint_interval = 0;     // Iterations between checkpoints (0: only at the end).
  int threads = 1;                 // Eigen threads inside each matrix product.
  MatmulChoice matmul = MatmulChoice::kAuto;
  nn::ProductRoles bf16_products = nn::kDefaultBf16Roles;  // Read only where matmul may be bf16.
  // The agents' update steps side by side: train.agent_threads, stored in MaddpgConfig.
  StopRule stop;
};

// The most [[agents]] a config may have: a checkpoint holds at most 4096
// networks (train/checkpoint.cc), four per agent, and a config must never train
// a run whose checkpoint this binary would then refuse.
inline constexpr int kMaxConfigAgents = 1024;

struct RunConfig {
  std::string name = "run";
  uint64_t seed = 1;
  // The parsed [env] table; its spec has agents.size() agents. Set by the
  // config reader (never null in a config it returns); shared, immutable.
  std::shared_ptr<const EnvDefinition> env;
  std::vector<AgentSpec> agents;
  MaddpgConfig algo;
  double default_lambda = 2.0;    // algo.lambda: the lambda of agents that name none.
  bool default_auto_lambda = false;     // algo.lambda = "auto".
  std::vector<bool> agent_sets_lambda;  // Whether agents[i] gave its own lambda (a number or "auto").
  // [contract]: the tolerances of agents that state none, and the policy
  // they are stated for. agents[i].forbidden_probability and
  // .mean_policy_tv override them; negative where agents[i] gave none.
  CharacterContract contract;
  struct AgentTolerances {
    double forbidden_probability = -1;
    double mean_policy_tv = -1;
  };
  std::vector<AgentTolerances> agent_tolerances;
  ExplorationConfig explore;
  int replay_capacity = 2048;
  TrainConfig train;

  int num_agents() const { return static_cast<int>(agents.size()); }
  const EnvSpec& env_spec() const { return env->spec(); }
};

// Whether any agent's lambda is "auto": its dual steps are logged and checkpointed.
inline bool HasAutoLambda(const RunConfig& config) {
  for (const AgentSpec& agent : config.agents) {
    if (agent.auto_lambda) return true;
  }
  return false;
}

// Whether TOML text gives a value for a dotted key ("train.matmul"); false
// for text that does not parse.
bool ConfigNamesKey(const std::string& toml_text, const std::string& dotted_key);

// The kernel a run with this config uses, and its name (summary.json's
// matmul_kernel, imbue bench's header).
nn::MatmulKernel ResolveMatmulKernel(const TrainConfig& train);
const char* ResolvedMatmulName(const TrainConfig& train);
// The kernel and Eigen threads a trainer or a loaded model of this config runs with.
nn::ComputeSettings ResolveComputeSettings(const TrainConfig& train);
// The learner's settings of a run: algo with its compute settings resolved.
MaddpgConfig ModelConfig(const RunConfig& config);

struct ConfigOverride {
  std::string key;    // Dotted path: "train.iterations", "agents[1].prior" or "agents.1.prior".
  std::string value;  // A TOML value ("3", "[0, 0.6, 0.4]", "\"full\""); bare words are strings.
};

// Parses "key=value" as given to --set.
StatusOr<ConfigOverride> ParseOverride(const std::string& text);

// Reads a TOML file, applies the overrides in order, validates every key.
StatusOr<RunConfig> LoadRunConfig(const std::string& path, const std::vector<ConfigOverride>& overrides = {});
// The same from TOML text; source names it in messages.
StatusOr<RunConfig> ParseRunConfig(const std::string& toml_text, const std::string& source,
                                   const std::vector<ConfigOverride>& overrides = {});

// An [env] table on its own (its keys, `kind` among them, at the top level of
// toml_text) for num_agents agents, checked as a config's [env] is; messages
// name "env.KEY". What imbue.make_env builds environments from.
StatusOr<std::shared_ptr<const EnvDefinition>> ParseEnvTable(const std::string& toml_text, const std::string& source,
                                                             int num_agents);

// The resolved config as TOML that LoadRunConfig reads back to an equal config.
std::string RunConfigToToml(const RunConfig& config);

}  // namespace imbue
