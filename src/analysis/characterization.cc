#include "imbue/analysis/characterization.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "imbue/algo/exploration.h"
#include "imbue/analysis/shortest_path.h"

namespace imbue {

std::vector<double> AgentCharacterization::action_frequencies() const {
  int64_t total = 0;
  for (int64_t c : action_counts) total += c;
  std::vector<double> frequencies(action_counts.size(), 0.0);
  for (size_t j = 0; j < action_counts.size(); ++j) {
    frequencies[j] = total > 0 ? static_cast<double>(action_counts[j]) / total : 0.0;
  }
  return frequencies;
}

Characterization Characterize(Maddpg& maddpg, const EnvConfig& env_config, const EvaluationOptions& options) {
  const int n = env_config.num_agents;
  GridNavigation env(env_config);
  env.Reset(options.seed);
  Characterization result;
  result.episodes = options.episodes;
  result.seed = options.seed;
  result.agents.resize(n);
  std::vector<AllowedActions> allowed(n);
  std::vector<double> ratio_sums(n, 0.0), step_sums(n, 0.0);
  for (int i = 0; i < n; ++i) {
    result.agents[i].prior = maddpg.agent(i).spec.prior;
    result.agents[i].episodes = options.episodes;
    allowed[i] = AllowedByPrior(result.agents[i].prior);
  }

  Eigen::MatrixXf distributions;
  std::vector<int> actions(n);
  double return_sum = 0;
  for (int episode = 0; episode < options.episodes; ++episode) {
    if (episode > 0) env.Reset();
    EpisodeTrajectory trajectory{episode, env_config.width, env_config.height, 0, false, {}};
    trajectory.agents.resize(n);
    std::vector<std::optional<int>> optimum(n);
    for (int i = 0; i < n; ++i) {
      AgentTrajectory& agent = trajectory.agents[i];
      agent.prior = result.agents[i].prior;
      agent.start = env.pose(i);
      agent.destination = env.destination(i);
      optimum[i] = ShortestPathLength(agent.start, agent.destination, env_config.width, env_config.height, allowed[i]);
    }
    if (options.on_frame) options.on_frame(env, episode);
    std::vector<int> arrival_step(n, -1);
    while (!env.done()) {
      maddpg.Act(env.observations(), distributions);
      for (int i = 0; i < n; ++i) actions[i] = Argmax(distributions.col(i));
      std::vector<uint8_t> arrived_before = env.terminated();
      env.Step(actions.data());
      for (int i = 0; i < n; ++i) {
        AgentTrajectory& agent = trajectory.agents[i];
        agent.poses.push_back(env.pose(i));
        if (arrived_before[i]) continue;
        agent.actions.push_back(actions[i]);
        agent.episode_return += env.rewards()[i];
        AgentCharacterization& stats = result.agents[i];
        ++stats.action_counts[actions[i]];
        if (!allowed[i][actions[i]]) ++stats.forbidden_actions;
        if (env.terminated()[i]) arrival_step[i] = env.step_count();
      }
      if (options.on_frame) options.on_frame(env, episode);
    }
    trajectory.steps = env.step_count();
    trajectory.terminated = env.all_terminated();
    if (trajectory.terminated) ++result.all_arrived_episodes;
    for (int i = 0; i < n; ++i) {
      AgentCharacterization& stats = result.agents[i];
      AgentTrajectory& agent = trajectory.agents[i];
      agent.arrived = arrival_step[i] >= 0;
      return_sum += agent.episode_return;
      if (!optimum[i]) ++stats.unreachable_episodes;
      if (!agent.arrived) continue;
      ++stats.arrivals;
      step_sums[i] += arrival_step[i];
      if (optimum[i]) {
        if (arrival_step[i] == *optimum[i]) ++stats.optimal_episodes;
        ratio_sums[i] += static_cast<double>(arrival_step[i]) / std::max(1, *optimum[i]);
      }
    }
    if (options.on_episode) options.on_episode(trajectory);
  }
  for (int i = 0; i < n; ++i) {
    AgentCharacterization& stats = result.agents[i];
    if (stats.arrivals > 0) {
      stats.mean_steps = step_sums[i] / stats.arrivals;
      stats.mean_optimality_ratio = ratio_sums[i] / stats.arrivals;
    }
  }
  result.mean_return = options.episodes > 0 ? return_sum / options.episodes : 0.0;
  return result;
}

nlohmann::json ToJson(const Characterization& characterization) {
  nlohmann::json agents = nlohmann::json::array();
  for (size_t i = 0; i < characterization.agents.size(); ++i) {
    const AgentCharacterization& a = characterization.agents[i];
    agents.push_back({{"agent", i},
                      {"prior", a.prior},
                      {"action_counts", a.action_counts},
                      {"action_frequencies", a.action_frequencies()},
                      {"forbidden_actions", a.forbidden_actions},
                      {"episodes", a.episodes},
                      {"arrivals", a.arrivals},
                      {"success_rate", a.success_rate()},
                      {"mean_steps", a.mean_steps},
                      {"optimal_episodes", a.optimal_episodes},
                      {"optimal_fraction", a.optimal_fraction()},
                      {"mean_optimality_ratio", a.mean_optimality_ratio},
                      {"unreachable_episodes", a.unreachable_episodes}});
  }
  return {{"episodes", characterization.episodes},
          {"seed", characterization.seed},
          {"all_arrived_episodes", characterization.all_arrived_episodes},
          {"mean_return", characterization.mean_return},
          {"agents", agents}};
}

nlohmann::json ToJson(const EpisodeTrajectory& trajectory) {
  nlohmann::json agents = nlohmann::json::array();
  for (const AgentTrajectory& a : trajectory.agents) {
    nlohmann::json positions = nlohmann::json::array();
    nlohmann::json headings = nlohmann::json::array();
    for (const Pose& pose : a.poses) {
      positions.push_back({pose.cell.x, pose.cell.y});
      headings.push_back(pose.heading);
    }
    agents.push_back({{"prior", a.prior},
                      {"start", {a.start.cell.x, a.start.cell.y}},
                      {"start_heading", a.start.heading},
                      {"destination", {a.destination.x, a.destination.y}},
                      {"actions", a.actions},
                      {"positions", positions},
                      {"headings", headings},
                      {"arrived", a.arrived},
                      {"return", a.episode_return}});
  }
  return {{"episode", trajectory.episode},
          {"grid", {trajectory.width, trajectory.height}},
          {"steps", trajectory.steps},
          {"terminated", trajectory.terminated},
          {"agents", agents}};
}

std::string FormatCharacterization(const Characterization& c) {
  static constexpr const char* kActionNames[kNumActions] = {"left", "straight", "right"};
  std::string out = fmt::format("Characterization: {} episodes (seed {}), all agents arrived in {} ({:.1f}%), mean return {:.2f}\n",
                                c.episodes, c.seed, c.all_arrived_episodes,
                                c.episodes > 0 ? 100.0 * c.all_arrived_episodes / c.episodes : 0.0, c.mean_return);
  for (size_t i = 0; i < c.agents.size(); ++i) {
    const AgentCharacterization& a = c.agents[i];
    const std::vector<double> frequencies = a.action_frequencies();
    out += fmt::format("\nagent {}  prior [{}]\n", i, fmt::join(a.prior, ", "));
    out += fmt::format("  {:<10} {:>8} {:>10} {:>8}\n", "action", "count", "frequency", "prior");
    for (int j = 0; j < kNumActions; ++j) {
      out += fmt::format("  {:<10} {:>8} {:>10.3f} {:>8.3f}{}\n", kActionNames[j], a.action_counts[j], frequencies[j],
                         a.prior[j], a.prior[j] == 0.0 ? "  (forbidden)" : "");
    }
    out += fmt::format("  forbidden actions taken : {}\n", a.forbidden_actions);
    out += fmt::format("  success rate            : {:.1f}% ({} of {})\n", 100.0 * a.success_rate(), a.arrivals,
                       a.episodes);
    out += fmt::format("  mean steps (arrivals)   : {:.2f}\n", a.mean_steps);
    out += fmt::format("  at constrained optimum  : {:.1f}% of episodes\n", 100.0 * a.optimal_fraction());
    out += fmt::format("  steps / optimum (mean)  : {:.3f}\n", a.mean_optimality_ratio);
    if (a.unreachable_episodes > 0) {
      out += fmt::format("  unreachable destinations: {}\n", a.unreachable_episodes);
    }
  }
  return out;
}

}  // namespace imbue
