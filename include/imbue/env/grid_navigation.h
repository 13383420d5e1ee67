#pragma once
// The paper's grid-navigation problem, exactly as shared/spec/grid-navigation.md
// fixes it, with a multi-agent parallel interface in the spirit of PettingZoo:
// Reset(seed) gives observations; Step(actions) gives observations, rewards and
// per-agent terminated/truncated flags.

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "imbue/core/rng.h"

namespace imbue {

enum class ObservationMode {
  kDisplacement,  // D - L: the paper's; heading is hidden, so partially observable.
  kHeading,       // D - L, one-hot heading.
  kFull,          // D - L, one-hot heading, L.
};

// What a step costs an agent that had not arrived before it.
enum class RewardKind {
  kDistance,  // -||D - L|| after the move: the paper's. Its return-optimal paths are
              // not always the shortest ones (docs/results.md measures how often).
  kStep,      // -1 per step, 0 on the arriving step: return-optimal means shortest.
};

const char* RewardKindName(RewardKind kind);
bool ParseRewardKind(const std::string& name, RewardKind* kind);

int ObservationSize(ObservationMode mode);
const char* ObservationModeName(ObservationMode mode);
bool ParseObservationMode(const std::string& name, ObservationMode* mode);

inline constexpr int kNumActions = 3;  // 0 = turn left, 1 = go straight, 2 = turn right.
inline constexpr int kNumHeadings = 4;  // 0 = north, 1 = east, 2 = south, 3 = west.
inline constexpr std::array<int, kNumHeadings> kHeadingDx = {0, 1, 0, -1};
inline constexpr std::array<int, kNumHeadings> kHeadingDy = {1, 0, -1, 0};
inline constexpr std::array<int, kNumActions> kActionTurn = {-1, 0, 1};

struct Cell {
  int x = 0;
  int y = 0;
  friend bool operator==(const Cell&, const Cell&) = default;
};

struct EnvConfig {
  int width = 6;
  int height = 6;
  int num_agents = 1;
  Cell start = {3, 0};
  int start_heading = 0;
  int max_steps = 50;  // T: truncation, not termination.
  ObservationMode observation = ObservationMode::kDisplacement;
  RewardKind reward = RewardKind::kDistance;
};

// One agent's pose after the turn-and-move rule; walls block the move but keep the turn.
struct Pose {
  Cell cell;
  int heading = 0;
  friend bool operator==(const Pose&, const Pose&) = default;
};

// The running episode and the destination generator: what a checkpoint needs
// to continue an environment exactly where it stood.
struct EnvState {
  RngState rng;
  std::vector<Pose> poses;
  std::vector<Cell> destinations;
  std::vector<uint8_t> arrived;
  std::vector<float> rewards;  // Of the last step.
  int step_count = 0;
  friend bool operator==(const EnvState&, const EnvState&) = default;
};
Pose ApplyAction(const Pose& pose, int action, int width, int height);

class GridNavigation {
 public:
  explicit GridNavigation(const EnvConfig& config);

  // Reseeds the environment's own generator, then starts an episode.
  void Reset(uint64_t seed);
  // Starts an episode drawing destinations from the generator as it stands.
  void Reset();

  // actions[i] in [0, kNumActions); ignored for agents that have arrived.
  void Step(const int* actions);

  // [obs_size, num_agents], one column per agent; valid until the next Reset/Step.
  const Eigen::MatrixXf& observations() const { return observations_; }
  const std::vector<float>& rewards() const { return rewards_; }
  // terminated[i]: agent i has arrived. The episode terminates when all have.
  const std::vector<uint8_t>& terminated() const { return arrived_; }
  bool all_terminated() const { return arrived_count_ == config_.num_agents; }
  bool truncated() const { return !all_terminated() && step_count_ >= config_.max_steps; }
  bool done() const { return all_terminated() || truncated(); }

  const EnvConfig& config() const { return config_; }
  int num_agents() const { return config_.num_agents; }
  int observation_size() const { return ObservationSize(config_.observation); }
  int step_count() const { return step_count_; }
  const Pose& pose(int agent) const { return poses_[agent]; }
  const Cell& destination(int agent) const { return destinations_[agent]; }

  // Puts the episode into an exact state (tests, BFS cross-checks).
  void SetState(const std::vector<Pose>& poses, const std::vector<Cell>& destinations);

  Rng& rng() { return rng_; }

  EnvState state() const;
  // Checks the state against the config first (agent count, cells inside the
  // grid, headings, step count, arrived agents on their destinations): on
  // failure the environment is unchanged and *error names the problem.
  bool RestoreState(const EnvState& state, std::string* error);

 private:
  void WriteObservations();

  EnvConfig config_;
  Rng rng_;
  std::vector<Pose> poses_;
  std::vector<Cell> destinations_;
  std::vector<uint8_t> arrived_;
  int arrived_count_ = 0;
  int step_count_ = 0;
  Eigen::MatrixXf observations_;
  std::vector<float> rewards_;
};

// A terminal picture of the grid: agents as arrows (^ > v <) labelled by index,
// destinations as digits in brackets; '*' marks an agent on its destination.
std::string RenderAscii(const GridNavigation& env);

}  // namespace imbue
