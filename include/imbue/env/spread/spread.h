#pragma once
// PettingZoo's simple_spread_v3 (MPE cooperative navigation) behind imbue's
// environment interface (env/env.h): N agents and N landmarks on an
// unbounded plane, five discrete actions, a damped point-mass world with a
// soft contact force between agents, a shared coverage reward and a local
// collision penalty. docs/environments/spread.md states every rule and
// constant, and where PettingZoo's source fixes each one.
//
// The state and every computation on it are double precision, as in
// PettingZoo (numpy float64); only observations() and rewards() are handed
// out as float. The pure helpers below (action force, contact force, one
// physics step, the rewards) are what the environment itself runs, exposed
// so that tests can check them against hand-worked values.

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "imbue/core/rng.h"
#include "imbue/env/env.h"

namespace imbue {

// The world's constants (PettingZoo's World, Agent and Scenario defaults).
namespace spread {
inline constexpr double kDt = 0.1;              // Seconds per world step.
inline constexpr double kDamping = 0.25;        // Velocity kept per step: 1 - kDamping.
inline constexpr double kMass = 1.0;            // Every agent's mass.
inline constexpr double kContactForce = 100.0;  // Stiffness of the soft contact.
inline constexpr double kContactMargin = 1e-3;  // Softness k of the contact's penetration.
inline constexpr double kAgentSize = 0.15;      // Agent radius.
inline constexpr double kLandmarkSize = 0.05;   // Landmark radius (drawn only: landmarks do not collide).
inline constexpr double kSensitivity = 5.0;     // Acceleration of a discrete move action.
inline constexpr int kCommDim = 2;              // Communication channel size (agents are silent: zeros).
inline constexpr int kNumMoves = 5;             // The discrete actions:
// 0 no-op, 1 move -x, 2 move +x, 3 move -y, 4 move +y.
inline constexpr std::array<const char*, kNumMoves> kActionNames = {"noop", "left", "right", "down", "up"};

// PettingZoo's versions of simple_spread, which differ in when a position
// moves (core.py integrate_state): v3 (PettingZoo PR #970, 2023-05-15) moves
// it with the velocity from before the step's damping and force, v2 with the
// new one. imbue's v2 is v2's integration with v3's reward (an agent never
// collides with itself), which is what imbue ran before the key existed.
inline constexpr int kLatestVersion = 3;
// What an [env] table that states no version reads as: every run directory
// written before env.version existed ran the v2 integration, and reading it
// so keeps it reproducible. New configs state the version (the presets say 3).
inline constexpr int kUnstatedVersion = 2;
}  // namespace spread

struct Vec2 {
  double x = 0;
  double y = 0;
  friend bool operator==(const Vec2&, const Vec2&) = default;
};

struct SpreadConfig {
  int num_agents = 3;        // Also the number of landmarks.
  double local_ratio = 0.5;  // Weight of the local (collision) part of the reward, in [0, 1].
  int max_cycles = 25;       // World steps per episode; the episode is truncated after them.
  // spread::kLatestVersion (3) or 2: which PettingZoo integration (above).
  // A config's [env] table without the key reads as spread::kUnstatedVersion.
  int version = spread::kLatestVersion;
};

// Floats per agent: own velocity (2), own position (2), every landmark
// relative to the agent (2N), every other agent relative to it (2(N-1)),
// the other agents' communication (2(N-1)): 6N floats, 18 for N = 3.
int SpreadObservationSize(int num_agents);

// Bounds on every entry of any agent's observation at steps 0 .. steps - 1 of
// an episode (steps 1: the reset's observations), from the rules alone: starts
// in [-1, 1]^2 at rest, and per axis a force of at most kSensitivity plus, per
// other agent, kContactForce times the largest penetration (at distance 0,
// about 2 kAgentSize), damped and integrated as `config.version` does. The
// plane has no walls, so these grow with steps; they hold for every policy,
// and most of what they hold no episode reaches. lo, hi: SpreadObservationSize.
void SpreadObservationBounds(const SpreadConfig& config, int steps, std::vector<double>* lo, std::vector<double>* hi);

// N agents, SpreadObservationSize each, the five named actions, max_cycles,
// no success.
EnvSpec SpreadSpec(const SpreadConfig& config);

// The force a discrete action applies to its agent: a unit push along the
// action's axis times spread::kSensitivity (zero for the no-op).
Vec2 SpreadActionForce(int action);

// sqrt(dx^2 + dy^2) of a - b, summed in that order.
double SpreadDistance(const Vec2& a, const Vec2& b);

// The softplus penetration k * log(1 + exp(-(dist - dist_min) / k)),
// evaluated as numpy's logaddexp(0, x) is (stably for large |x|).
double SpreadPenetration(double dist, double dist_min, double k);

// The contact force on an agent at `a` from an agent at `b` (both of size
// spread::kAgentSize): kContactForce * (a - b) / dist * penetration, pushing
// a away from b; b receives its negative. It is not zero at any finite
// distance (the softplus only decays), but underflows to zero beyond about
// 0.3 + 0.75 apart. At dist == 0 the direction is undefined (PettingZoo
// divides 0 by 0 and gets NaN): imbue returns zero force.
Vec2 SpreadContactForce(const Vec2& a, const Vec2& b);

// One world step of every agent, in PettingZoo's order: each agent's force
// is its action force plus the contact forces from every other agent in
// increasing index order; then, agent by agent, as `version` integrates:
//   3: p <- p + v * dt, then v <- v * (1 - damping), v <- v + (force / mass) * dt
//      (the position moves with the velocity from before the step: explicit Euler);
//   2: v <- v * (1 - damping), v <- v + (force / mass) * dt, then p <- p + v * dt
//      (with the NEW velocity: semi-implicit Euler).
// Landmarks never move. version must be 2 or 3 (SpreadEnv checks it).
void SpreadPhysicsStep(std::vector<Vec2>& positions, std::vector<Vec2>& velocities, std::span<const int> actions,
                       int version = spread::kLatestVersion);
// The same with the caller's buffer for the forces (one per agent), which
// the environment keeps so that a step allocates nothing.
void SpreadPhysicsStep(std::span<Vec2> positions, std::span<Vec2> velocities, std::span<const int> actions,
                       std::span<Vec2> forces, int version = spread::kLatestVersion);

// Whether two agents at a and b overlap: their distance < 2 * kAgentSize.
bool SpreadIsCollision(const Vec2& a, const Vec2& b);
// How many OTHER agents overlap `agent` (PettingZoo's reward excludes the agent itself).
int SpreadCollisions(std::span<const Vec2> positions, int agent);
// -sum over landmarks (in order) of the distance from the landmark to its nearest agent.
double SpreadGlobalReward(std::span<const Vec2> positions, std::span<const Vec2> landmarks);
// Per agent: global * (1 - local_ratio) + (-SpreadCollisions) * local_ratio.
std::vector<double> SpreadRewards(std::span<const Vec2> positions, std::span<const Vec2> landmarks,
                                  double local_ratio);
// The same into out (one per agent).
void SpreadRewards(std::span<const Vec2> positions, std::span<const Vec2> landmarks, double local_ratio,
                   std::span<double> out);

// The running episode and the generator: what a checkpoint needs to continue
// an environment exactly where it stood.
struct SpreadState {
  RngState rng;
  int step_count = 0;
  std::vector<Vec2> positions;   // Per agent.
  std::vector<Vec2> velocities;  // Per agent.
  std::vector<Vec2> landmarks;   // Per landmark (as many as agents).
  std::vector<double> rewards;   // Per agent, of the last step (0 after a reset).
  friend bool operator==(const SpreadState&, const SpreadState&) = default;
};

// The largest |coordinate| or |velocity| a loaded state may hold: far beyond
// anything an episode reaches, small enough that squared distances stay finite.
inline constexpr double kSpreadMaxMagnitude = 1e9;

class SpreadEnv final : public MultiAgentEnv {
 public:
  explicit SpreadEnv(const SpreadConfig& config);

  const EnvSpec& spec() const override { return spec_; }
  // Reseeds the generator, then starts an episode.
  void Reset(uint64_t seed) override;
  // Starts an episode from the generator as it stands: agents' positions
  // first (x then y, agent by agent), then the landmarks', each uniform in
  // [-1, 1); velocities 0.
  void ResetNext() override;
  // One action in [0, 5) per agent; anything else throws (std::invalid_argument
  // for the count, std::out_of_range for an index) before the state changes.
  // Stepping an episode that has already ended throws std::logic_error.
  void Step(std::span<const int> actions) override;

  std::span<const float> observations() const override { return observations_; }
  std::span<const float> rewards() const override { return rewards_float_; }
  std::span<const uint8_t> terminated() const override { return terminated_; }
  bool truncated() const override { return step_count_ >= config_.max_cycles; }
  int step_count() const override { return step_count_; }

  void Save(ByteWriter& out) const override;
  Status Load(ByteReader& in) override;

  const SpreadConfig& config() const { return config_; }
  int num_agents() const { return config_.num_agents; }
  const Vec2& position(int agent) const { return positions_[agent]; }
  const Vec2& velocity(int agent) const { return velocities_[agent]; }
  const Vec2& landmark(int index) const { return landmarks_[index]; }
  std::span<const Vec2> positions() const { return positions_; }
  std::span<const Vec2> velocities() const { return velocities_; }
  std::span<const Vec2> landmarks() const { return landmarks_; }
  // The last step's rewards in double precision (rewards() is these, rounded to float).
  std::span<const double> reward_values() const { return rewards_; }

  SpreadState state() const;
  // Checks the state against the config first (counts, finite values within
  // kSpreadMaxMagnitude, step count in 0..max_cycles, the generator): on
  // failure the environment is unchanged and the Status names the problem.
  Status RestoreState(const SpreadState& state);
  // Places an episode's start exactly (tests, replays): step count 0,
  // rewards 0, the generator as it stands. Checked as RestoreState is.
  Status SetState(const std::vector<Vec2>& positions, const std::vector<Vec2>& velocities,
                  const std::vector<Vec2>& landmarks);

 private:
  void WriteObservations();

  SpreadConfig config_;
  EnvSpec spec_;
  Rng rng_;
  int step_count_ = 0;
  std::vector<Vec2> positions_;
  std::vector<Vec2> velocities_;
  std::vector<Vec2> landmarks_;
  std::vector<double> rewards_;
  std::vector<float> rewards_float_;
  std::vector<Vec2> forces_;  // Scratch for the physics step.
  std::vector<float> observations_;
  std::vector<uint8_t> terminated_;  // Always 0: spread episodes end by truncation only.
};

// The checkpoint layout of a spread state: its generator, i32 step count,
// u32 agents, then per agent f64 x, y, vx, vy and f64 last reward, then per
// landmark f64 x, y.
void WriteSpreadState(const SpreadState& state, ByteWriter& out);
SpreadState ReadSpreadState(ByteReader& in);

// A short text picture: the step, every agent's position and velocity, every landmark.
std::string RenderSpreadText(const SpreadEnv& env);

}  // namespace imbue
