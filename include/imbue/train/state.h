#pragma once
// Everything a run needs to continue exactly where it stopped, as plain values:
// what a checkpoint (train/checkpoint.h) stores, and what Trainer and the run
// directory capture and restore. Nothing here knows about bytes on disk.

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "imbue/core/rng.h"
#include "imbue/core/status.h"
#include "imbue/nn/mlp.h"

namespace imbue {

struct NetworkState {
  nn::MlpShape shape;
  Eigen::VectorXf parameters;
};

struct OptimizerState {
  int64_t step = 0;  // Adam's bias-correction step count.
  Eigen::VectorXf first_moment;
  Eigen::VectorXf second_moment;
};

// The filled part of the replay ring: columns [0, size) of each matrix.
struct ReplayState {
  int capacity = 0;
  int size = 0;
  int next = 0;  // The slot the next transition overwrites.
  Eigen::MatrixXf observations;       // [N * obs, size]
  Eigen::MatrixXf actions;            // [N * M, size]
  Eigen::MatrixXf rewards;            // [N, size]
  Eigen::MatrixXf next_observations;  // [N * obs, size]
  Eigen::MatrixXf next_arrived;       // [N, size]
};

struct TrainerState {
  std::vector<NetworkState> networks;      // Maddpg::Networks() order: per agent actor, critic, targets.
  std::vector<OptimizerState> optimizers;  // Per agent: actor, then critic.
  ReplayState replay;
  RngState noise_rng;
  RngState sample_rng;
  // The environments' own bytes (MultiAgentEnv::Save): the training episode in
  // progress, then the testing-return episodes' generator. Only the
  // environment reads them, when the trainer restores the state.
  std::string env_kind;
  std::string environments;
  size_t environments_offset = 0;  // Where they start in the checkpoint file, for messages.
  int64_t iteration = 0;  // Iterations completed; also the exploration schedule's position.
  int64_t env_steps = 0;
  int64_t episodes = 0;   // Training episodes ended so far.
  std::vector<double> episode_returns;  // Per agent, of the running episode.
  // Per agent, the lambda the next update uses: what an automatic lambda's
  // dual steps reached (format 6; empty from older formats, whose lambdas
  // were all fixed, so the config's stand).
  std::vector<double> lambdas;
};

// The same state borrowed from whoever holds it (a live Trainer, or a
// TrainerState), so that a checkpoint is checked and written straight from
// the memory training uses: a copy of a wide run's state is tens of MB, made
// only to be written and dropped. Valid while the holder is unchanged.
struct MatrixView {  // Column-major.
  const float* data = nullptr;
  int64_t rows = 0;
  int64_t cols = 0;
  int64_t size() const { return rows * cols; }
};

struct NetworkStateView {
  nn::MlpShape shape;
  std::span<const float> parameters;
};

struct OptimizerStateView {
  int64_t step = 0;
  std::span<const float> first_moment;
  std::span<const float> second_moment;
};

struct ReplayStateView {
  int capacity = 0;
  int size = 0;
  int next = 0;
  MatrixView observations, actions, rewards, next_observations, next_arrived;
  // In ReplayState's (and the checkpoint's) order.
  std::array<MatrixView, 5> matrices() const {
    return {observations, actions, rewards, next_observations, next_arrived};
  }
};

struct TrainerStateView {
  std::vector<NetworkStateView> networks;
  std::vector<OptimizerStateView> optimizers;
  ReplayStateView replay;
  RngState noise_rng;
  RngState sample_rng;
  std::string_view env_kind;
  // Owned: a live environment writes its bytes (MultiAgentEnv::Save) on demand.
  std::string environments;
  size_t environments_offset = 0;
  int64_t iteration = 0;
  int64_t env_steps = 0;
  int64_t episodes = 0;
  std::span<const double> episode_returns;
  std::vector<double> lambdas;  // Owned: a few numbers, read from the live agents.
};

MatrixView ViewOf(const Eigen::MatrixXf& matrix);
// A vector's (or a matrix's, column by column) floats, borrowed; and a copy
// of borrowed floats as a vector.
inline std::span<const float> FloatsOf(const Eigen::VectorXf& vector) {
  return {vector.data(), static_cast<size_t>(vector.size())};
}
inline std::span<const float> FloatsOf(const Eigen::MatrixXf& matrix) {
  return {matrix.data(), static_cast<size_t>(matrix.size())};
}
inline Eigen::VectorXf VectorOf(std::span<const float> floats) {
  return Eigen::Map<const Eigen::VectorXf>(floats.data(), static_cast<Eigen::Index>(floats.size()));
}
std::vector<NetworkStateView> ViewOf(const std::vector<NetworkState>& networks);
TrainerStateView ViewOf(const TrainerState& state);

// What the run directory has accumulated: the metrics.csv text so far and what
// summary.json is computed from.
struct RunLog {
  std::string metrics_csv;            // Header and one row per completed iteration.
  std::vector<double> train_returns;  // Per iteration; NaN where no episode ended.
  double last_test_return = 0;        // NaN until the first test.
  double rollout_seconds = 0;
  double update_seconds = 0;
  double wall_seconds = 0;            // Summed over every session of the run.
  int64_t sessions = 1;               // 1 + the number of resumes.
  // The stopping rule (train.stop_when, train/stopping.h), over every session;
  // in the checkpoint from format 4 on (earlier files: no checks, not stopped).
  int64_t checks = 0;                 // Checks run.
  int64_t passing_checks = 0;         // Consecutive passing checks up to the last one.
  int64_t stopped_at = 0;             // The iteration the rule ended the run at; 0 while it has not.
  double check_seconds = 0;           // Time the checks took.
  std::string last_check;             // The last check's figures (JSON text); empty before the first.
  // The kernel the run's products ran on (nn::MatmulKernelName): the same in
  // every session so far, or kMixedMatmulKernels once a resume resolved
  // train.matmul to another ("auto" and "fastest" pick by machine). In the
  // checkpoint from format 5 on; empty when read from an earlier one.
  std::string matmul_kernel;
};

// RunLog::matmul_kernel of a run whose sessions computed on different kernels.
inline constexpr const char* kMixedMatmulKernels = "mixed";

// "agent 1 target critic": network k of Maddpg::Networks().
std::string NetworkName(size_t k);

bool AllFinite(const float* values, Eigen::Index count);

// Whether stored networks can be loaded into `networks`: the same count, each
// with the same shape and parameter count, and every parameter finite. On
// failure the Status names the first network that does not fit and both shapes.
Status CheckNetworksFit(const std::vector<NetworkStateView>& stored, const std::vector<nn::Mlp*>& networks);

}  // namespace imbue
