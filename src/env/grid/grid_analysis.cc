#include "imbue/env/grid/grid_analysis.h"

#include <algorithm>

#include <fmt/format.h>

namespace imbue {

GridAnalyzer::GridAnalyzer(const GridConfig& config, const AnalysisContext& context)
    : config_(config), totals_(config.num_agents), episode_(config.num_agents) {
  for (const std::vector<double>& prior : context.priors) allowed_.push_back(AllowedByPrior(prior));
}

void GridAnalyzer::BeginEpisode(const MultiAgentEnv& env) {
  const auto& grid = dynamic_cast<const GridNavigation&>(env);
  for (int i = 0; i < config_.num_agents; ++i) {
    AgentEpisode& agent = episode_[i];
    agent.start = grid.pose(i);
    agent.destination = grid.destination(i);
    agent.optimum = ShortestPathLength(agent.start, agent.destination, config_.width, config_.height, allowed_[i]);
    agent.poses.clear();
    agent.arrival_step = -1;
  }
}

void GridAnalyzer::AfterStep(const MultiAgentEnv& env, std::span<const int>) {
  const auto& grid = dynamic_cast<const GridNavigation&>(env);
  for (int i = 0; i < config_.num_agents; ++i) {
    AgentEpisode& agent = episode_[i];
    agent.poses.push_back(grid.pose(i));
    if (agent.arrival_step < 0 && grid.terminated()[i]) agent.arrival_step = grid.step_count();
  }
}

void GridAnalyzer::EndEpisode(const MultiAgentEnv&, nlohmann::json& trajectory) {
  trajectory["grid"] = {config_.width, config_.height};
  for (int i = 0; i < config_.num_agents; ++i) {
    const AgentEpisode& agent = episode_[i];
    AgentTotals& totals = totals_[i];
    ++totals.episodes;
    nlohmann::json positions = nlohmann::json::array();
    nlohmann::json headings = nlohmann::json::array();
    for (const Pose& pose : agent.poses) {
      positions.push_back({pose.cell.x, pose.cell.y});
      headings.push_back(pose.heading);
    }
    nlohmann::json& out = trajectory["agents"][i];
    out["start"] = {agent.start.cell.x, agent.start.cell.y};
    out["start_heading"] = agent.start.heading;
    out["destination"] = {agent.destination.x, agent.destination.y};
    out["positions"] = std::move(positions);
    out["headings"] = std::move(headings);
    out["arrived"] = agent.arrival_step >= 0;

    if (!agent.optimum) ++totals.unreachable_episodes;
    if (agent.arrival_step < 0) continue;
    ++totals.arrivals;
    totals.step_sum += agent.arrival_step;
    if (agent.optimum) {
      if (agent.arrival_step == *agent.optimum) ++totals.optimal_episodes;
      totals.ratio_sum += static_cast<double>(agent.arrival_step) / std::max(1, *agent.optimum);
    }
  }
}

nlohmann::json GridAnalyzer::AgentSummary(int agent) const {
  const AgentTotals& t = totals_[agent];
  return {{"arrivals", t.arrivals},
          {"mean_steps", t.arrivals > 0 ? t.step_sum / t.arrivals : 0.0},
          {"optimal_episodes", t.optimal_episodes},
          {kOptimalFractionKey, t.episodes > 0 ? static_cast<double>(t.optimal_episodes) / t.episodes : 0.0},
          {"mean_optimality_ratio", t.arrivals > 0 ? t.ratio_sum / t.arrivals : 0.0},
          {"unreachable_episodes", t.unreachable_episodes}};
}

std::string GridAnalyzer::FormatAgentSummary(int agent) const {
  const nlohmann::json s = AgentSummary(agent);
  std::string out;
  out += fmt::format("  mean steps (arrivals)   : {:.2f}\n", s["mean_steps"].get<double>());
  out += fmt::format("  at constrained optimum  : {:.1f}% of episodes\n", 100.0 * s[kOptimalFractionKey].get<double>());
  out += fmt::format("  steps / optimum (mean)  : {:.3f}\n", s["mean_optimality_ratio"].get<double>());
  if (totals_[agent].unreachable_episodes > 0) {
    out += fmt::format("  unreachable destinations: {}\n", totals_[agent].unreachable_episodes);
  }
  return out;
}

std::string GridAnalyzer::Render(const MultiAgentEnv& env) const {
  return RenderAscii(dynamic_cast<const GridNavigation&>(env));
}

}  // namespace imbue
