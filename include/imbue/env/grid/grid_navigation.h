#pragma once
// The paper's grid-navigation problem, exactly as docs/environments/grid.md
// fixes it, behind the MultiAgentEnv interface (env/env.h): Reset(seed) gives
// observations; Step(actions) gives observations, rewards and per-agent
// terminated flags, and truncation at max_steps.

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "imbue/core/rng.h"
#include "imbue/env/env.h"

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

constexpr int ObservationSize(ObservationMode mode) {
  switch (mode) {
    case ObservationMode::kDisplacement: return 2;
    case ObservationMode::kHeading: return 6;  // 2 + kNumHeadings
    case ObservationMode::kFull: return 8;     // 2 + kNumHeadings + 2
  }
  return 0;
}
const char* ObservationModeName(ObservationMode mode);
bool ParseObservationMode(const std::string& name, ObservationMode* mode);

inline constexpr int kNumActions = 3;  // 0 = turn left, 1 = go straight, 2 = turn right.
inline constexpr std::array<const char*, kNumActions> kActionNames = {"left", "straight", "right"};
inline constexpr int kNumHeadings = 4;  // 0 = north, 1 = east, 2 = south, 3 = west.
inline constexpr std::array<int, kNumHeadings> kHeadingDx = {0, 1, 0, -1};
inline constexpr std::array<int, kNumHeadings> kHeadingDy = {1, 0, -1, 0};
inline constexpr std::array<int, kNumActions> kActionTurn = {-1, 0, 1};

struct Cell {
  int x = 0;
  int y = 0;
  friend bool operator==(const Cell&, const Cell&) = default;
};

struct GridConfig {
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
struct GridState {
  RngState rng;
  std::vector<Pose> poses;
  std::vector<Cell> destinations;
  std::vector<uint8_t> arrived;
  std::vector<float> rewards;  // Of the last step.
  int step_count = 0;
  friend bool operator==(const GridState&, const GridState&) = default;
};

// The tables above as arithmetic, which needs no memory reads (checked
// against them at compile time).
constexpr int ActionTurn(int action) { return action - 1; }
constexpr int HeadingDx(int heading) { return (heading & 1) * (2 - heading); }
constexpr int HeadingDy(int heading) { return (1 - (heading & 1)) * (1 - heading); }
static_assert([] {
  for (int a = 0; a < kNumActions; ++a) {
    if (ActionTurn(a) != kActionTurn[a]) return false;
  }
  for (int h = 0; h < kNumHeadings; ++h) {
    if (HeadingDx(h) != kHeadingDx[h] || HeadingDy(h) != kHeadingDy[h]) return false;
  }
  return true;
}());

// The turn, then the move one cell along the new heading unless it leaves
// the grid. action in [0, kNumActions).
inline Pose ApplyAction(const Pose& pose, int action, int width, int height) {
  static_assert(kNumHeadings == 4, "headings wrap with & 3");
  Pose next = pose;
  next.heading = (pose.heading + ActionTurn(action) + kNumHeadings) & (kNumHeadings - 1);
  const int dx = HeadingDx(next.heading);
  const int dy = HeadingDy(next.heading);
  // Whether a wall stops the move is as good as random to a branch: the
  // move is taken times 0 or 1 (0 <= x < width and 0 <= y < height).
  const int inside = (static_cast<unsigned>(pose.cell.x + dx) < static_cast<unsigned>(width)) &
                     (static_cast<unsigned>(pose.cell.y + dy) < static_cast<unsigned>(height));
  next.cell = {pose.cell.x + inside * dx, pose.cell.y + inside * dy};
  return next;
}

// The grid's rules over one episode's agents (num_agents of each array),
// the only place they are written: GridNavigation runs them on its own
// state, the batched grid (grid_batch.h) on each copy's slice of its arrays
// and straight into the vector environment's blocks.

// Starts an episode: every agent at the start facing start_heading, not
// arrived, toward a destination drawn from rng uniformly over every cell but
// the start (the agents' draws in order).
inline void StartGridEpisode(const GridConfig& config, Rng& rng, Pose* poses, Cell* destinations, uint8_t* arrived) {
  const int cells = config.width * config.height;
  const int start_index = config.start.y * config.width + config.start.x;
  for (int i = 0; i < config.num_agents; ++i) {
    poses[i] = {config.start, config.start_heading};
    // Draw from cells-1 and skip the start.
    int index = static_cast<int>(rng.UniformInt(static_cast<uint64_t>(cells - 1)));
    if (index >= start_index) ++index;
    destinations[i] = {index % config.width, index / config.width};
    arrived[i] = 0;
  }
}

// One agent's observation, ObservationSize(kMode) floats, every one written:
// D - L, then (heading, full) the one-hot heading, then (full) L.
template <ObservationMode kMode>
inline void WriteGridObservationAs(const Pose& pose, const Cell& destination, float* o) {
  o[0] = static_cast<float>(destination.x - pose.cell.x);
  o[1] = static_cast<float>(destination.y - pose.cell.y);
  if constexpr (kMode != ObservationMode::kDisplacement) {
    for (int h = 0; h < kNumHeadings; ++h) o[2 + h] = 0.0f;
    o[2 + pose.heading] = 1.0f;  // A store, not a branch on the heading.
  }
  if constexpr (kMode == ObservationMode::kFull) {
    o[6] = static_cast<float>(pose.cell.x);
    o[7] = static_cast<float>(pose.cell.y);
  }
}

// Every agent's observation, agent i's at out + i * ObservationSize(kMode).
template <ObservationMode kMode>
inline void WriteGridObservationsAs(int num_agents, const Pose* poses, const Cell* destinations, float* out) {
  for (int i = 0; i < num_agents; ++i) {
    WriteGridObservationAs<kMode>(poses[i], destinations[i], out + i * ObservationSize(kMode));
  }
}

inline void WriteGridObservations(ObservationMode mode, int num_agents, const Pose* poses, const Cell* destinations,
                                  float* out) {
  switch (mode) {
    case ObservationMode::kDisplacement:
      WriteGridObservationsAs<ObservationMode::kDisplacement>(num_agents, poses, destinations, out);
      break;
    case ObservationMode::kHeading:
      WriteGridObservationsAs<ObservationMode::kHeading>(num_agents, poses, destinations, out);
      break;
    case ObservationMode::kFull:
      WriteGridObservationsAs<ObservationMode::kFull>(num_agents, poses, destinations, out);
      break;
  }
}

// One step of num_agents (config.num_agents; a caller may pass it as a
// constant) with valid actions: each agent that had not arrived turns and
// moves, and is rewarded by config.reward; one that had stays, rewarded 0.
// Writes every agent's reward and its observation after the step (as
// WriteGridObservationsAs), and returns how many arrived in this step.
//
// Every agent's move is worked out and an arrived one's discarded by
// arithmetic, not branches (which agents have arrived is as good as random),
// and the observation is written from the pose just computed rather than
// read back from memory.
template <ObservationMode kMode>
inline int StepGridAgents(const GridConfig& config, int num_agents, const int* actions, Pose* poses,
                          const Cell* destinations, uint8_t* arrived, float* rewards, float* observations) {
  int arrivals = 0;
  for (int i = 0; i < num_agents; ++i) {
    const int was = arrived[i] != 0;
    const int go = 1 - was;
    const Pose old = poses[i];
    const Cell destination = destinations[i];
    const Pose moved = ApplyAction(old, actions[i], config.width, config.height);
    const Pose pose = {{old.cell.x + go * (moved.cell.x - old.cell.x), old.cell.y + go * (moved.cell.y - old.cell.y)},
                       old.heading + go * (moved.heading - old.heading)};
    const float dx = static_cast<float>(destination.x - pose.cell.x);
    const float dy = static_cast<float>(destination.y - pose.cell.y);
    const int arrives = pose.cell == destination;
    float reward;
    if (config.reward == RewardKind::kDistance) {
      reward = -std::sqrt(dx * dx + dy * dy);  // Distance after the move (exact sums of squares: integers).
    } else {
      reward = static_cast<float>(arrives) - 1.0f;  // 0 (+0.0) arriving, else -1.
    }
    WriteGridObservationAs<kMode>(pose, destination, observations + i * ObservationSize(kMode));
    poses[i] = pose;
    // An arrived agent's reward is +0.0: every bit of the reward masked off.
    rewards[i] = std::bit_cast<float>(std::bit_cast<uint32_t>(reward) & (0u - static_cast<uint32_t>(go)));
    arrived[i] = static_cast<uint8_t>(was | arrives);
    arrivals += arrives & go;
  }
  return arrivals;
}

// The grid's spec: kNumActions named actions, every agent's observation of
// ObservationSize(config.observation) floats, success = arrival.
EnvSpec GridSpec(const GridConfig& config);

class GridNavigation final : public MultiAgentEnv {
 public:
  explicit GridNavigation(const GridConfig& config);

  const EnvSpec& spec() const override { return spec_; }

  // Reseeds the environment's own generator, then starts an episode.
  void Reset(uint64_t seed) override;
  // Starts an episode drawing destinations from the generator as it stands.
  void ResetNext() override;

  // actions[i] in [0, kNumActions); ignored for agents that have arrived.
  void Step(std::span<const int> actions) override;

  // Column i holds agent i's observation; column-major, so the columns are
  // the concatenation the interface promises.
  std::span<const float> observations() const override {
    return {observations_.data(), static_cast<size_t>(observations_.size())};
  }
  // [obs_size, num_agents], one column per agent; valid until the next Reset/Step.
  const Eigen::MatrixXf& observation_matrix() const { return observations_; }
  std::span<const float> rewards() const override { return rewards_; }
  // terminated[i]: agent i has arrived. The episode terminates when all have.
  std::span<const uint8_t> terminated() const override { return arrived_; }
  bool truncated() const override { return arrived_count_ < config_.num_agents && step_count_ >= config_.max_steps; }
  int step_count() const override { return step_count_; }

  void Save(ByteWriter& out) const override;
  Status Load(ByteReader& in) override;

  const GridConfig& config() const { return config_; }
  int num_agents() const { return config_.num_agents; }
  int observation_size() const { return ObservationSize(config_.observation); }
  const Pose& pose(int agent) const { return poses_[agent]; }
  const Cell& destination(int agent) const { return destinations_[agent]; }

  // Puts the episode into an exact state (tests, BFS cross-checks).
  void SetState(const std::vector<Pose>& poses, const std::vector<Cell>& destinations);

  Rng& rng() { return rng_; }

  GridState state() const;
  // Checks the state against the config first (agent count, cells inside the
  // grid, headings, step count, arrived agents on their destinations): on
  // failure the environment is unchanged and the Status names the problem.
  Status RestoreState(const GridState& state);

 private:
  void WriteObservations();

  GridConfig config_;
  EnvSpec spec_;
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

// The checkpoint layout of a grid's state (format 2 wrote the same bytes):
// its generator, i32 step count, u32 agents, then per agent i32 x, y,
// heading, destination x, y, u8 arrived, f32 last reward.
void WriteGridState(const GridState& state, ByteWriter& out);
GridState ReadGridState(ByteReader& in, const char* what);

}  // namespace imbue
