#pragma once
// The training loop of Algorithm 1: each iteration collects steps_per_iteration
// joint environment steps with the behaviour policy (episodes continue across
// iterations), then runs updates_per_iteration MADDPG updates on uniform batches.

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "imbue/algo/maddpg.h"
#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"
#include "imbue/core/status.h"
#include "imbue/env/env.h"
#include "imbue/replay/replay_buffer.h"
#include "imbue/train/state.h"

namespace imbue {

struct IterationMetrics {
  int iteration = 0;            // 1-based.
  int64_t env_steps = 0;        // Joint environment steps so far.
  int episodes_ended = 0;       // Episodes that ended during this iteration.
  double train_return = 0;      // Mean over those episodes of the agents' summed return; NaN if none.
  std::optional<double> test_return;  // Deterministic policy, measured every test_interval.
  double rollout_seconds = 0;
  double update_seconds = 0;
  std::vector<AgentUpdateStats> agents;  // Averaged over the iteration's updates.
  // Non-empty when an update of this iteration produced a non-finite value: what
  // ("agent 0 critic gradient"). The iteration stops at that update. Also when
  // the exploration produced a non-finite action ("agent 0 exploration's
  // action"): the rollout stops before it reaches the replay buffer, and no
  // update runs.
  std::string divergence;
  bool divergence_in_exploration = false;  // Which of the two: they need different fixes.
};

// The independent random streams of a run, all forked from the run's seed.
struct RunSeeds {
  uint64_t init;    // Network initialization.
  uint64_t env;     // Training episodes' destinations.
  uint64_t noise;   // Exploration.
  uint64_t sample;  // Replay sampling.
  uint64_t test;    // Testing-return episodes.
  uint64_t stop;    // The stopping rule's check episodes (train/stopping.h); forked after the others, so they are as before.
  uint64_t contract;  // The automatic lambda's check episodes; forked last.
  static RunSeeds FromSeed(uint64_t seed);
};

// The run's learner, initialized from its seed, sized by its environment's
// spec, computing with the run's own kernel and threads.
std::unique_ptr<Maddpg> MakeModel(const RunConfig& config);

// Trains one run. Everything it computes runs with the run's compute settings
// (train.matmul, train.threads), set per call on the calling thread: nothing
// process-wide changes, so trainers in one process do not affect each other.
class Trainer {
 public:
  explicit Trainer(const RunConfig& config);

  // Runs one iteration and returns what it measured; the reference stays valid
  // until the next call (reused, so that an iteration allocates nothing).
  const IterationMetrics& RunIteration();

  // Mean summed return of the deterministic policy over `episodes` fresh episodes
  // drawn from the testing stream.
  double TestReturn(int episodes);

  // Everything that determines the rest of the run (train/state.h), in place:
  // valid until the next RunIteration, RestoreState or TestReturn.
  TrainerStateView ViewState() const;
  // The same, copied.
  void CaptureState(TrainerState* state) const;
  // Checks every part of the state against this trainer's config (network
  // shapes, sizes, counters, the environments' own checks) before changing
  // anything; on failure the trainer is unchanged and the Status names the
  // part that is wrong.
  Status RestoreState(const TrainerState& state);
  // RestoreState's checks alone: what a checkpoint of state would be refused
  // for when read back. Checked before one is written, so that none is ever
  // written that this binary then refuses. The environments' own bytes are
  // left out: they come from the environment's Save, and checking them would
  // make two environments per checkpoint (for a Python one, two calls of the
  // user's factory).
  Status CheckState(const TrainerStateView& state) const;

  int iteration() const { return iteration_; }
  int64_t env_steps() const { return env_steps_; }
  int64_t episodes() const { return episodes_; }
  const RunConfig& config() const { return config_; }
  const EnvSpec& spec() const { return config_.env_spec(); }
  Maddpg& maddpg() { return *maddpg_; }
  // The model, handed to a caller done with training (evaluation reads a
  // run back through a trainer, which checks it): the trainer keeps none.
  std::unique_ptr<Maddpg> ReleaseModel() && { return std::move(maddpg_); }
  const MultiAgentEnv& env() const { return *env_; }

 private:
  RunConfig config_;
  std::unique_ptr<MultiAgentEnv> env_;
  std::unique_ptr<MultiAgentEnv> test_env_;
  // What RestoreState applies once CheckedState has checked it; the
  // environments only where make_environments (null otherwise).
  struct CheckedParts {
    std::unique_ptr<MultiAgentEnv> env, test_env;
    Rng noise, sample;
  };
  StatusOr<CheckedParts> CheckedState(const TrainerStateView& state, bool make_environments) const;
  std::unique_ptr<Maddpg> maddpg_;
  ReplayBuffer replay_;
  Rng noise_rng_;
  Rng sample_rng_;
  int iteration_ = 0;
  int64_t env_steps_ = 0;
  int64_t episodes_ = 0;
  std::vector<double> episode_returns_;  // Per agent, of the running episode.

  // Reused buffers.
  std::vector<float> observations_;  // Every agent's, before the step.
  Eigen::MatrixXf distributions_;  // [M, N]
  Eigen::MatrixXf stored_actions_; // [M, N]
  std::vector<int> executed_;
  ReplayBatch batch_;
  std::vector<AgentUpdateStats> update_stats_;

  // lambda = "auto": every algo.lambda_interval iterations, the contract's
  // check episodes under its policy, and each automatic lambda's dual step.
  void StepAutoLambdas();
  bool auto_lambda_ = false;
  EvaluationOptions contract_options_;
  std::unique_ptr<MultiAgentEnv> contract_env_;  // Made at the first check.
  IterationMetrics metrics_;
};

}  // namespace imbue
