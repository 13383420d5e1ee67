#pragma once
// What the agents learned, measured: the deterministic policy (argmax mu_i, no
// noise) on fresh episodes, each agent's action frequencies beside its prior,
// its forbidden actions, success and optimality against the constrained BFS.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "imbue/algo/maddpg.h"
#include "imbue/env/grid_navigation.h"

namespace imbue {

struct AgentCharacterization {
  std::vector<double> prior;
  std::vector<int64_t> action_counts = std::vector<int64_t>(kNumActions, 0);
  int64_t forbidden_actions = 0;  // Executed actions whose prior probability is 0.
  int arrivals = 0;
  int episodes = 0;
  double mean_steps = 0;          // Over episodes in which the agent arrived.
  int optimal_episodes = 0;       // Arrived in exactly the constrained-BFS optimum.
  double mean_optimality_ratio = 0;  // steps / constrained optimum, over arrivals.
  int unreachable_episodes = 0;   // Destination unreachable with the allowed actions.

  double success_rate() const { return episodes > 0 ? static_cast<double>(arrivals) / episodes : 0.0; }
  double optimal_fraction() const { return episodes > 0 ? static_cast<double>(optimal_episodes) / episodes : 0.0; }
  std::vector<double> action_frequencies() const;
};

struct Characterization {
  int episodes = 0;
  uint64_t seed = 0;
  int all_arrived_episodes = 0;  // Episodes that terminated: every agent arrived.
  double mean_return = 0;        // Summed over agents, mean over episodes.
  std::vector<AgentCharacterization> agents;
};

// One episode as the trajectories file stores it.
struct AgentTrajectory {
  std::vector<double> prior;
  Pose start;
  Cell destination;
  std::vector<int> actions;     // Executed action indices, while the agent had not arrived.
  std::vector<Pose> poses;      // poses[t]: the state after step t.
  bool arrived = false;
  double episode_return = 0;
};

struct EpisodeTrajectory {
  int episode = 0;
  int width = 0;
  int height = 0;
  int steps = 0;
  bool terminated = false;
  std::vector<AgentTrajectory> agents;
};

struct EvaluationOptions {
  int episodes = 1000;
  uint64_t seed = 12345;
  // Called after every reset and every step, e.g. to render frames; may be empty.
  std::function<void(const GridNavigation&, int episode)> on_frame;
  // Called at the end of every episode; may be empty.
  std::function<void(const EpisodeTrajectory&)> on_episode;
};

Characterization Characterize(Maddpg& maddpg, const EnvConfig& env_config, const EvaluationOptions& options);

nlohmann::json ToJson(const Characterization& characterization);
nlohmann::json ToJson(const EpisodeTrajectory& trajectory);
// A table for the terminal.
std::string FormatCharacterization(const Characterization& characterization);

}  // namespace imbue
