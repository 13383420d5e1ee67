#include "imbue/env/grid/grid_navigation.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace imbue {

const char* ObservationModeName(ObservationMode mode) {
  switch (mode) {
    case ObservationMode::kDisplacement: return "displacement";
    case ObservationMode::kHeading: return "heading";
    case ObservationMode::kFull: return "full";
  }
  return "?";
}

const char* RewardKindName(RewardKind kind) { return kind == RewardKind::kDistance ? "distance" : "step"; }

bool ParseRewardKind(const std::string& name, RewardKind* kind) {
  if (name == "distance") *kind = RewardKind::kDistance;
  else if (name == "step") *kind = RewardKind::kStep;
  else return false;
  return true;
}

bool ParseObservationMode(const std::string& name, ObservationMode* mode) {
  for (ObservationMode m : {ObservationMode::kDisplacement, ObservationMode::kHeading,
                            ObservationMode::kFull}) {
    if (name == ObservationModeName(m)) {
      *mode = m;
      return true;
    }
  }
  return false;
}

EnvSpec GridSpec(const GridConfig& config) {
  EnvSpec spec;
  spec.num_agents = config.num_agents;
  spec.observation_sizes.assign(config.num_agents, ObservationSize(config.observation));
  spec.num_actions = kNumActions;
  spec.action_names.assign(kActionNames.begin(), kActionNames.end());
  spec.max_steps = config.max_steps;
  spec.defines_success = true;
  return spec;
}

GridNavigation::GridNavigation(const GridConfig& config)
    : config_(config),
      spec_(GridSpec(config)),
      poses_(config.num_agents),
      destinations_(config.num_agents),
      arrived_(config.num_agents, 0),
      observations_(ObservationSize(config.observation), config.num_agents),
      rewards_(config.num_agents, 0.0f) {
  if (config.num_agents < 1) throw std::invalid_argument("GridNavigation: num_agents < 1");
  if (config.width * config.height < 2) throw std::invalid_argument("GridNavigation: grid < 2 cells");
  Reset(0);
}

void GridNavigation::Reset(uint64_t seed) {
  rng_.Seed(seed);
  ResetNext();
}

void GridNavigation::ResetNext() {
  StartGridEpisode(config_, rng_, poses_.data(), destinations_.data(), arrived_.data());
  std::fill(rewards_.begin(), rewards_.end(), 0.0f);
  arrived_count_ = 0;
  step_count_ = 0;
  WriteObservations();
}

void GridNavigation::SetState(const std::vector<Pose>& poses, const std::vector<Cell>& destinations) {
  poses_ = poses;
  destinations_ = destinations;
  arrived_count_ = 0;
  for (int i = 0; i < config_.num_agents; ++i) {
    arrived_[i] = poses_[i].cell == destinations_[i];
    arrived_count_ += arrived_[i];
  }
  step_count_ = 0;
  WriteObservations();
}

GridState GridNavigation::state() const {
  return {rng_.state(), poses_, destinations_, arrived_, rewards_, step_count_};
}

Status GridNavigation::RestoreState(const GridState& state) {
  const size_t n = static_cast<size_t>(config_.num_agents);
  if (state.poses.size() != n || state.destinations.size() != n || state.arrived.size() != n ||
      state.rewards.size() != n) {
    return Status::Error(fmt::format("environment state holds {} agents, the config has {}", state.poses.size(), n));
  }
  auto inside = [&](const Cell& c) { return c.x >= 0 && c.x < config_.width && c.y >= 0 && c.y < config_.height; };
  for (size_t i = 0; i < n; ++i) {
    const Pose& pose = state.poses[i];
    if (!inside(pose.cell) || !inside(state.destinations[i]) || pose.heading < 0 || pose.heading >= kNumHeadings) {
      return Status::Error(fmt::format("environment state: agent {} at ({}, {}) heading {}, destination ({}, {}): outside the "
                           "{}x{} grid or heading not in 0..3",
                           i, pose.cell.x, pose.cell.y, pose.heading, state.destinations[i].x,
                           state.destinations[i].y, config_.width, config_.height));
    }
    if (state.arrived[i] > 1 || (state.arrived[i] == 1 && !(pose.cell == state.destinations[i]))) {
      return Status::Error(fmt::format("environment state: agent {} is marked arrived ({}) away from its destination", i,
                           state.arrived[i]));
    }
    if (!std::isfinite(state.rewards[i])) {
      return Status::Error(fmt::format("environment state: agent {}'s last reward is not finite", i));
    }
  }
  if (state.step_count < 0 || state.step_count > config_.max_steps) {
    return Status::Error(fmt::format("environment state: step count {} outside 0..{} (env.max_steps)", state.step_count,
                         config_.max_steps));
  }
  if (!rng_.set_state(state.rng)) {
    return Status::Error("environment state: the destination generator's state is all zeros or holds a non-finite normal");
  }
  poses_ = state.poses;
  destinations_ = state.destinations;
  arrived_ = state.arrived;
  rewards_ = state.rewards;
  arrived_count_ = 0;
  for (uint8_t a : arrived_) arrived_count_ += a;
  step_count_ = state.step_count;
  WriteObservations();
  return OkStatus();
}

void WriteGridState(const GridState& state, ByteWriter& out) {
  out.PutRng(state.rng);
  out.Put<int32_t>(state.step_count);
  out.Put<uint32_t>(static_cast<uint32_t>(state.poses.size()));
  for (size_t i = 0; i < state.poses.size(); ++i) {
    out.Put<int32_t>(state.poses[i].cell.x);
    out.Put<int32_t>(state.poses[i].cell.y);
    out.Put<int32_t>(state.poses[i].heading);
    out.Put<int32_t>(state.destinations[i].x);
    out.Put<int32_t>(state.destinations[i].y);
    out.Put<uint8_t>(state.arrived[i]);
    out.Put<float>(state.rewards[i]);
  }
}

GridState ReadGridState(ByteReader& in, const char* what) {
  GridState state;
  state.rng = in.GetRng(what);
  state.step_count = in.Get<int32_t>(what);
  const uint32_t agents = in.Get<uint32_t>(what);
  constexpr size_t kAgentBytes = 5 * sizeof(int32_t) + sizeof(uint8_t) + sizeof(float);
  if (!in.NeedElements(agents, kAgentBytes, what)) return state;
  for (uint32_t i = 0; i < agents; ++i) {
    Pose pose;
    pose.cell.x = in.Get<int32_t>(what);
    pose.cell.y = in.Get<int32_t>(what);
    pose.heading = in.Get<int32_t>(what);
    Cell destination;
    destination.x = in.Get<int32_t>(what);
    destination.y = in.Get<int32_t>(what);
    state.poses.push_back(pose);
    state.destinations.push_back(destination);
    state.arrived.push_back(in.Get<uint8_t>(what));
    state.rewards.push_back(in.Get<float>(what));
  }
  return state;
}

void GridNavigation::Save(ByteWriter& out) const { WriteGridState(state(), out); }

Status GridNavigation::Load(ByteReader& in) {
  const GridState loaded = ReadGridState(in, "a grid environment");
  IMBUE_RETURN_IF_ERROR(in.status());
  return RestoreState(loaded);
}

void GridNavigation::Step(std::span<const int> actions) {
  if (actions.size() != static_cast<size_t>(config_.num_agents)) {
    throw std::invalid_argument(fmt::format("grid: Step takes one action per agent ({}), got {}",
                                            config_.num_agents, actions.size()));
  }
  for (size_t i = 0; i < actions.size(); ++i) {
    if (actions[i] < 0 || actions[i] >= kNumActions) {
      throw std::out_of_range(fmt::format("grid: agent {}'s action {} is not in 0..{}", i, actions[i],
                                          kNumActions - 1));
    }
  }
  const int n = config_.num_agents;
  float* observations = observations_.data();
  switch (config_.observation) {
    case ObservationMode::kDisplacement:
      arrived_count_ += StepGridAgents<ObservationMode::kDisplacement>(
          config_, n, actions.data(), poses_.data(), destinations_.data(), arrived_.data(), rewards_.data(), observations);
      break;
    case ObservationMode::kHeading:
      arrived_count_ += StepGridAgents<ObservationMode::kHeading>(
          config_, n, actions.data(), poses_.data(), destinations_.data(), arrived_.data(), rewards_.data(), observations);
      break;
    case ObservationMode::kFull:
      arrived_count_ += StepGridAgents<ObservationMode::kFull>(
          config_, n, actions.data(), poses_.data(), destinations_.data(), arrived_.data(), rewards_.data(), observations);
      break;
  }
  ++step_count_;
}

void GridNavigation::WriteObservations() {
  WriteGridObservations(config_.observation, config_.num_agents, poses_.data(), destinations_.data(),
                        observations_.data());
}

std::string RenderAscii(const GridNavigation& env) {
  static constexpr char kArrows[kNumHeadings] = {'^', '>', 'v', '<'};
  const GridConfig& config = env.config();
  std::string out;
  const std::string border = "+" + std::string(config.width * 4, '-') + "+\n";
  out += border;
  for (int y = config.height - 1; y >= 0; --y) {
    out += '|';
    for (int x = 0; x < config.width; ++x) {
      std::string cell = "  . ";
      for (int i = 0; i < env.num_agents(); ++i) {
        if (env.destination(i) == Cell{x, y}) cell = fmt::format(" [{}]", i);
      }
      for (int i = 0; i < env.num_agents(); ++i) {
        const Pose& pose = env.pose(i);
        if (pose.cell == Cell{x, y}) {
          const char mark = env.terminated()[i] ? '*' : kArrows[pose.heading];
          cell = fmt::format(" {}{} ", mark, i);
        }
      }
      out += cell;
    }
    out += fmt::format("| {}\n", y);
  }
  out += border;
  out += " ";
  for (int x = 0; x < config.width; ++x) out += fmt::format("  {} ", x);
  out += fmt::format("   step {}\n", env.step_count());
  return out;
}

}  // namespace imbue
