#include "imbue/env/spread/spread.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

// This file is compiled with -ffp-contract=off (CMakeLists.txt): a fused
// multiply-add rounds once where numpy rounds twice, and the dynamics are to
// follow PettingZoo's float64 arithmetic operation by operation.

namespace imbue {

int SpreadObservationSize(int num_agents) {
  return 2 + 2 + 2 * num_agents + 2 * (num_agents - 1) + spread::kCommDim * (num_agents - 1);
}

void SpreadObservationBounds(const SpreadConfig& config, int steps, std::vector<double>* lo, std::vector<double>* hi) {
  const int n = config.num_agents;
  // Per axis: the action's push plus each other agent's contact force, whose
  // penetration is largest (about 2 * kAgentSize) at distance 0.
  const double penetration = SpreadPenetration(0.0, 2 * spread::kAgentSize, spread::kContactMargin);
  const double force = spread::kSensitivity + (n - 1) * spread::kContactForce * penetration;
  // Bounds on |v| and |p| per axis at step t, for t = 0 .. steps - 1.
  double v = 0, p = 1, speed = 0, reach = 1;
  for (int t = 1; t < steps; ++t) {
    const double v_next = v * (1 - spread::kDamping) + (force / spread::kMass) * spread::kDt;
    p += (config.version == 2 ? v_next : v) * spread::kDt;
    v = v_next;
    speed = std::max(speed, v);
    reach = std::max(reach, p);
  }
  // A relative margin for the double arithmetic of the state and the differences.
  speed *= 1 + 1e-9;
  reach *= 1 + 1e-9;
  lo->assign(SpreadObservationSize(n), 0.0);
  hi->assign(SpreadObservationSize(n), 0.0);
  const auto set = [&](int first, int count, double bound) {
    for (int d = first; d < first + count; ++d) {
      (*lo)[d] = -bound;
      (*hi)[d] = bound;
    }
  };
  set(0, 2, speed);                       // Own velocity.
  set(2, 2, reach);                       // Own position.
  set(4, 2 * n, 1 + reach);               // Landmarks (in [-1, 1]^2) relative to the agent.
  set(4 + 2 * n, 2 * (n - 1), 2 * reach);  // Other agents relative to it.
  // The others' communication: always 0.
}

EnvSpec SpreadSpec(const SpreadConfig& config) {
  EnvSpec spec;
  spec.num_agents = config.num_agents;
  spec.observation_sizes.assign(config.num_agents, SpreadObservationSize(config.num_agents));
  spec.num_actions = spread::kNumMoves;
  spec.action_names.assign(spread::kActionNames.begin(), spread::kActionNames.end());
  spec.max_steps = config.max_cycles;
  spec.defines_success = false;  // MPE defines no success.
  return spec;
}

Vec2 SpreadActionForce(int action) {
  // A unit push along the action's axis, then scaled by the sensitivity.
  Vec2 u;
  if (action == 1) u.x = -1.0;
  if (action == 2) u.x = +1.0;
  if (action == 3) u.y = -1.0;
  if (action == 4) u.y = +1.0;
  u.x *= spread::kSensitivity;
  u.y *= spread::kSensitivity;
  return u;
}

double SpreadDistance(const Vec2& a, const Vec2& b) {
  const double dx = a.x - b.x;
  const double dy = a.y - b.y;
  return std::sqrt(dx * dx + dy * dy);
}

double SpreadPenetration(double dist, double dist_min, double k) {
  const double x = -(dist - dist_min) / k;
  // logaddexp(0, x) = log(1 + e^x), as numpy evaluates it: log 2 where the
  // two arguments are equal, otherwise the larger plus log1p(exp(-|difference|)).
  double softplus;
  if (x == 0.0) {
    softplus = std::log(2.0);
  } else if (x < 0.0) {
    softplus = std::log1p(std::exp(x));
  } else {
    softplus = x + std::log1p(std::exp(-x));
  }
  return softplus * k;
}

namespace {

// Beyond this separation the softplus argument -(dist - 0.3) / 1e-3 is below
// -750, where exp() is exactly 0 in double precision (it underflows below
// about -745.13), so the penetration and the force are exactly zero. Skipping
// such pairs changes no bit of the result (adding a zero leaves every force,
// which is never -0, as it was) and spares the exp, log1p, sqrt and
// divisions of the pairs that are not touching: most of them.
constexpr double kContactReach = 2 * spread::kAgentSize + 750 * spread::kContactMargin;
constexpr double kContactReachSquared = kContactReach * kContactReach;

// Squared distances decide a collision without a square root except within
// a thin band around the threshold, where the exact test runs: sqrt is
// monotone, so outside the band both tests agree.
constexpr double kCollisionDistance = spread::kAgentSize + spread::kAgentSize;
constexpr double kCollisionSurelyBelow = 0.999 * kCollisionDistance * kCollisionDistance * 0.999;
constexpr double kCollisionSurelyAbove = 1.001 * kCollisionDistance * kCollisionDistance * 1.001;

double SquaredDistance(const Vec2& a, const Vec2& b) {
  const double dx = a.x - b.x;
  const double dy = a.y - b.y;
  return dx * dx + dy * dy;
}

bool IsCollisionSquared(double squared_distance) {
  if (squared_distance < kCollisionSurelyBelow) return true;
  if (squared_distance > kCollisionSurelyAbove) return false;
  return std::sqrt(squared_distance) < kCollisionDistance;
}

}  // namespace

Vec2 SpreadContactForce(const Vec2& a, const Vec2& b) {
  const Vec2 delta{a.x - b.x, a.y - b.y};
  const double squared = delta.x * delta.x + delta.y * delta.y;
  if (squared > kContactReachSquared) return {};
  const double dist = std::sqrt(squared);
  // Coincident agents: no direction to push along. PettingZoo computes 0/0
  // here and its state turns NaN; imbue applies no contact force.
  if (dist == 0.0) return {};
  const double penetration = SpreadPenetration(dist, 2 * spread::kAgentSize, spread::kContactMargin);
  // contact_force * delta / dist * penetration, left to right per component.
  return {spread::kContactForce * delta.x / dist * penetration, spread::kContactForce * delta.y / dist * penetration};
}

void SpreadPhysicsStep(std::vector<Vec2>& positions, std::vector<Vec2>& velocities, std::span<const int> actions,
                       int version) {
  std::vector<Vec2> forces(positions.size());
  SpreadPhysicsStep(std::span<Vec2>(positions), std::span<Vec2>(velocities), actions, std::span<Vec2>(forces),
                    version);
}

void SpreadPhysicsStep(std::span<Vec2> positions, std::span<Vec2> velocities, std::span<const int> actions,
                       std::span<Vec2> force, int version) {
  const size_t n = positions.size();
  for (size_t i = 0; i < n; ++i) force[i] = SpreadActionForce(actions[i]);
  // Every pair once (a < b): +f to a, -f to b, so each agent's sum runs over
  // the others in increasing index order, as PettingZoo accumulates it.
  for (size_t a = 0; a < n; ++a) {
    for (size_t b = a + 1; b < n; ++b) {
      const Vec2 f = SpreadContactForce(positions[a], positions[b]);
      force[a].x = f.x + force[a].x;
      force[a].y = f.y + force[a].y;
      force[b].x = -f.x + force[b].x;
      force[b].y = -f.y + force[b].y;
    }
  }
  // core.py integrate_state: v3 moves p with the velocity it had before this
  // step, v2 (below) with the one the step gives it.
  const bool position_first = version != 2;
  for (size_t i = 0; i < n; ++i) {
    Vec2& v = velocities[i];
    if (position_first) {
      positions[i].x += v.x * spread::kDt;
      positions[i].y += v.y * spread::kDt;
    }
    v.x = v.x * (1 - spread::kDamping);
    v.y = v.y * (1 - spread::kDamping);
    v.x += (force[i].x / spread::kMass) * spread::kDt;
    v.y += (force[i].y / spread::kMass) * spread::kDt;
    if (!position_first) {
      positions[i].x += v.x * spread::kDt;
      positions[i].y += v.y * spread::kDt;
    }
  }
}

bool SpreadIsCollision(const Vec2& a, const Vec2& b) {
  return SpreadDistance(a, b) < spread::kAgentSize + spread::kAgentSize;
}

int SpreadCollisions(std::span<const Vec2> positions, int agent) {
  int count = 0;
  for (size_t j = 0; j < positions.size(); ++j) {
    if (static_cast<int>(j) != agent && SpreadIsCollision(positions[j], positions[agent])) ++count;
  }
  return count;
}

double SpreadGlobalReward(std::span<const Vec2> positions, std::span<const Vec2> landmarks) {
  double reward = 0;
  for (const Vec2& landmark : landmarks) {
    // The nearest agent by squared distance, then one square root: sqrt is
    // monotone and correctly rounded, so this is the minimum of the
    // distances bit for bit.
    double nearest = SquaredDistance(positions[0], landmark);
    for (size_t j = 1; j < positions.size(); ++j) nearest = std::min(nearest, SquaredDistance(positions[j], landmark));
    reward -= std::sqrt(nearest);
  }
  return reward;
}

std::vector<double> SpreadRewards(std::span<const Vec2> positions, std::span<const Vec2> landmarks,
                                  double local_ratio) {
  std::vector<double> rewards(positions.size());
  SpreadRewards(positions, landmarks, local_ratio, rewards);
  return rewards;
}

void SpreadRewards(std::span<const Vec2> positions, std::span<const Vec2> landmarks, double local_ratio,
                   std::span<double> out) {
  const double global = SpreadGlobalReward(positions, landmarks);
  const size_t n = positions.size();
  // Collisions counted once per pair (distance is symmetric), into out.
  std::fill(out.begin(), out.end(), 0.0);
  for (size_t a = 0; a < n; ++a) {
    for (size_t b = a + 1; b < n; ++b) {
      if (IsCollisionSquared(SquaredDistance(positions[a], positions[b]))) {
        out[a] += 1.0;
        out[b] += 1.0;
      }
    }
  }
  for (size_t i = 0; i < n; ++i) {
    // PettingZoo subtracts 1.0 per colliding other agent from 0: an exact integer (+0 for none).
    const double local = 0.0 - out[i];
    out[i] = global * (1 - local_ratio) + local * local_ratio;
  }
}

namespace {

const SpreadConfig& Checked(const SpreadConfig& config) {
  if (config.num_agents < 1) throw std::invalid_argument("spread: at least one agent is needed");
  if (config.version != 2 && config.version != 3) {
    throw std::invalid_argument(fmt::format("spread: version {} is not 2 or 3", config.version));
  }
  return config;
}

}  // namespace

SpreadEnv::SpreadEnv(const SpreadConfig& config)
    : config_(Checked(config)),
      spec_(SpreadSpec(config)),
      positions_(config.num_agents),
      velocities_(config.num_agents),
      landmarks_(config.num_agents),
      rewards_(config.num_agents, 0.0),
      rewards_float_(config.num_agents, 0.0f),
      forces_(config.num_agents),
      observations_(static_cast<size_t>(spec_.total_observation_size()), 0.0f),
      terminated_(config.num_agents, 0) {
  Reset(0);
}

void SpreadEnv::Reset(uint64_t seed) {
  rng_.Seed(seed);
  ResetNext();
}

void SpreadEnv::ResetNext() {
  // numpy's uniform(low, high) is low + (high - low) * U with U in [0, 1).
  auto uniform = [this] { return -1.0 + 2.0 * rng_.Uniform(); };
  for (Vec2& p : positions_) {
    p.x = uniform();
    p.y = uniform();
  }
  for (Vec2& l : landmarks_) {
    l.x = uniform();
    l.y = uniform();
  }
  std::fill(velocities_.begin(), velocities_.end(), Vec2{});
  std::fill(rewards_.begin(), rewards_.end(), 0.0);
  std::fill(rewards_float_.begin(), rewards_float_.end(), 0.0f);
  step_count_ = 0;
  WriteObservations();
}

void SpreadEnv::Step(std::span<const int> actions) {
  if (actions.size() != static_cast<size_t>(config_.num_agents)) {
    throw std::invalid_argument(fmt::format("spread: Step takes one action per agent ({}), got {}",
                                            config_.num_agents, actions.size()));
  }
  for (size_t i = 0; i < actions.size(); ++i) {
    if (static_cast<unsigned>(actions[i]) >= static_cast<unsigned>(spread::kNumMoves)) [[unlikely]] {
      throw std::out_of_range(fmt::format("spread: agent {}'s action {} is not in 0..{}", i, actions[i],
                                          spread::kNumMoves - 1));
    }
  }
  if (truncated()) {
    throw std::logic_error(fmt::format("spread: Step after the episode ended at step {} (max_cycles); call ResetNext",
                                       step_count_));
  }
  SpreadPhysicsStep(std::span<Vec2>(positions_), std::span<Vec2>(velocities_), actions, std::span<Vec2>(forces_),
                    config_.version);
  SpreadRewards(positions_, landmarks_, config_.local_ratio, rewards_);
  for (int i = 0; i < config_.num_agents; ++i) rewards_float_[i] = static_cast<float>(rewards_[i]);
  ++step_count_;
  WriteObservations();
}

void SpreadEnv::WriteObservations() {
  const int n = config_.num_agents;
  const int size = SpreadObservationSize(n);
  for (int i = 0; i < n; ++i) {
    float* out = observations_.data() + static_cast<size_t>(i) * size;
    const Vec2& self = positions_[i];
    *out++ = static_cast<float>(velocities_[i].x);
    *out++ = static_cast<float>(velocities_[i].y);
    *out++ = static_cast<float>(self.x);
    *out++ = static_cast<float>(self.y);
    for (const Vec2& l : landmarks_) {
      *out++ = static_cast<float>(l.x - self.x);
      *out++ = static_cast<float>(l.y - self.y);
    }
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      *out++ = static_cast<float>(positions_[j].x - self.x);
      *out++ = static_cast<float>(positions_[j].y - self.y);
    }
    // The other agents' communication (silent agents' state c, all zeros)
    // fills the rest: zero since construction, and nothing else writes here.
  }
}

SpreadState SpreadEnv::state() const {
  SpreadState s;
  s.rng = rng_.state();
  s.step_count = step_count_;
  s.positions = positions_;
  s.velocities = velocities_;
  s.landmarks = landmarks_;
  s.rewards = rewards_;
  return s;
}

Status SpreadEnv::RestoreState(const SpreadState& s) {
  const size_t n = static_cast<size_t>(config_.num_agents);
  if (s.positions.size() != n || s.velocities.size() != n || s.landmarks.size() != n || s.rewards.size() != n) {
    return Status::Error(fmt::format("spread state: {} positions, {} velocities, {} landmarks and {} rewards for {} "
                                     "agents",
                                     s.positions.size(), s.velocities.size(), s.landmarks.size(), s.rewards.size(),
                                     n));
  }
  if (s.step_count < 0 || s.step_count > config_.max_cycles) {
    return Status::Error(
        fmt::format("spread state: step count {} outside 0..{} (max_cycles)", s.step_count, config_.max_cycles));
  }
  auto bad = [](double v) { return !std::isfinite(v) || std::abs(v) > kSpreadMaxMagnitude; };
  auto check = [&](const std::vector<Vec2>& values, const char* what) -> Status {
    for (size_t i = 0; i < values.size(); ++i) {
      if (bad(values[i].x) || bad(values[i].y)) {
        return Status::Error(fmt::format("spread state: {} {} is ({}, {}), not finite within {}", what, i,
                                         values[i].x, values[i].y, kSpreadMaxMagnitude));
      }
    }
    return OkStatus();
  };
  IMBUE_RETURN_IF_ERROR(check(s.positions, "agent position"));
  IMBUE_RETURN_IF_ERROR(check(s.velocities, "agent velocity"));
  IMBUE_RETURN_IF_ERROR(check(s.landmarks, "landmark"));
  for (size_t i = 0; i < n; ++i) {
    if (bad(s.rewards[i])) return Status::Error(fmt::format("spread state: agent {}'s reward {} is not finite", i,
                                                            s.rewards[i]));
  }
  if (!rng_.set_state(s.rng)) return Status::Error("spread state: its generator's state is invalid");
  step_count_ = s.step_count;
  positions_ = s.positions;
  velocities_ = s.velocities;
  landmarks_ = s.landmarks;
  rewards_ = s.rewards;
  for (size_t i = 0; i < n; ++i) rewards_float_[i] = static_cast<float>(rewards_[i]);
  WriteObservations();
  return OkStatus();
}

Status SpreadEnv::SetState(const std::vector<Vec2>& positions, const std::vector<Vec2>& velocities,
                           const std::vector<Vec2>& landmarks) {
  SpreadState s;
  s.rng = rng_.state();
  s.step_count = 0;
  s.positions = positions;
  s.velocities = velocities;
  s.landmarks = landmarks;
  s.rewards.assign(positions.size(), 0.0);
  return RestoreState(s);
}

void WriteSpreadState(const SpreadState& s, ByteWriter& out) {
  out.PutRng(s.rng);
  out.Put<int32_t>(s.step_count);
  out.Put<uint32_t>(static_cast<uint32_t>(s.positions.size()));
  for (size_t i = 0; i < s.positions.size(); ++i) {
    out.Put<double>(s.positions[i].x);
    out.Put<double>(s.positions[i].y);
    out.Put<double>(s.velocities[i].x);
    out.Put<double>(s.velocities[i].y);
    out.Put<double>(s.rewards[i]);
  }
  for (const Vec2& l : s.landmarks) {
    out.Put<double>(l.x);
    out.Put<double>(l.y);
  }
}

SpreadState ReadSpreadState(ByteReader& in) {
  SpreadState s;
  s.rng = in.GetRng("the spread environment's generator");
  s.step_count = in.Get<int32_t>("the spread environment's step count");
  const uint32_t n = in.Get<uint32_t>("the spread environment's agent count");
  // Five f64 per agent and two per landmark, checked before anything is allocated.
  if (!in.NeedElements(n, 7 * sizeof(double), "the spread environment's agents and landmarks")) return s;
  s.positions.resize(n);
  s.velocities.resize(n);
  s.rewards.resize(n);
  s.landmarks.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    s.positions[i].x = in.Get<double>("a spread agent's x");
    s.positions[i].y = in.Get<double>("a spread agent's y");
    s.velocities[i].x = in.Get<double>("a spread agent's x velocity");
    s.velocities[i].y = in.Get<double>("a spread agent's y velocity");
    s.rewards[i] = in.Get<double>("a spread agent's last reward");
  }
  for (uint32_t i = 0; i < n; ++i) {
    s.landmarks[i].x = in.Get<double>("a spread landmark's x");
    s.landmarks[i].y = in.Get<double>("a spread landmark's y");
  }
  return s;
}

void SpreadEnv::Save(ByteWriter& out) const { WriteSpreadState(state(), out); }

Status SpreadEnv::Load(ByteReader& in) {
  const SpreadState loaded = ReadSpreadState(in);
  IMBUE_RETURN_IF_ERROR(in.status());
  return RestoreState(loaded);
}

std::string RenderSpreadText(const SpreadEnv& env) {
  std::string out = fmt::format("step {}/{}\n", env.step_count(), env.config().max_cycles);
  for (int i = 0; i < env.num_agents(); ++i) {
    const Vec2& p = env.position(i);
    const Vec2& v = env.velocity(i);
    out += fmt::format("  agent {}    at ({:+.3f}, {:+.3f}) velocity ({:+.3f}, {:+.3f})\n", i, p.x, p.y, v.x, v.y);
  }
  for (int j = 0; j < env.num_agents(); ++j) {
    const Vec2& l = env.landmark(j);
    double nearest = SpreadDistance(env.position(0), l);
    for (int i = 1; i < env.num_agents(); ++i) nearest = std::min(nearest, SpreadDistance(env.position(i), l));
    out += fmt::format("  landmark {} at ({:+.3f}, {:+.3f}) nearest agent {:.3f} away\n", j, l.x, l.y, nearest);
  }
  return out;
}

}  // namespace imbue
