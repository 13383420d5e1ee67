// The spread environment's evaluation hooks. MPE defines no success, so the
// figures are the ones its benchmark reports: collisions and how far the
// landmarks are left from their nearest agents.

#include <algorithm>

#include <fmt/format.h>

#include "imbue/env/spread/spread_config.h"

namespace imbue {
namespace {

// A landmark counts as occupied when an agent is within this distance of it
// (PettingZoo's simple_spread benchmark_data uses the same threshold).
constexpr double kOccupiedDistance = 0.1;

nlohmann::json Pair(const Vec2& v) { return nlohmann::json::array({v.x, v.y}); }

class SpreadAnalyzer final : public EpisodeAnalyzer {
 public:
  explicit SpreadAnalyzer(const SpreadConfig& config) : config_(config), agents_(config.num_agents) {}

  void BeginEpisode(const MultiAgentEnv& env) override {
    const auto& spread = dynamic_cast<const SpreadEnv&>(env);
    landmarks_.assign(spread.landmarks().begin(), spread.landmarks().end());
    for (int i = 0; i < config_.num_agents; ++i) {
      AgentEpisode& agent = agents_[i];
      agent.initial_position = spread.position(i);
      agent.initial_velocity = spread.velocity(i);
      agent.positions = nlohmann::json::array();
      agent.velocities = nlohmann::json::array();
      agent.rewards = nlohmann::json::array();
      agent.collisions = 0;
    }
  }

  void AfterStep(const MultiAgentEnv& env, std::span<const int>) override {
    const auto& spread = dynamic_cast<const SpreadEnv&>(env);
    for (int i = 0; i < config_.num_agents; ++i) {
      AgentEpisode& agent = agents_[i];
      agent.positions.push_back(Pair(spread.position(i)));
      agent.velocities.push_back(Pair(spread.velocity(i)));
      agent.rewards.push_back(spread.reward_values()[i]);
      agent.collisions += SpreadCollisions(spread.positions(), i);
    }
  }

  void EndEpisode(const MultiAgentEnv& env, nlohmann::json& trajectory) override {
    const auto& spread = dynamic_cast<const SpreadEnv&>(env);
    nlohmann::json landmarks = nlohmann::json::array();
    for (const Vec2& l : landmarks_) landmarks.push_back(Pair(l));
    trajectory["landmarks"] = std::move(landmarks);
    // Episode-level: from each landmark to its nearest agent at the end.
    double distance_sum = 0;
    int occupied = 0;
    for (const Vec2& l : spread.landmarks()) {
      double nearest = SpreadDistance(spread.position(0), l);
      for (int i = 1; i < config_.num_agents; ++i) nearest = std::min(nearest, SpreadDistance(spread.position(i), l));
      distance_sum += nearest;
      occupied += nearest < kOccupiedDistance;
    }
    const double mean_distance = distance_sum / config_.num_agents;
    trajectory["final_landmark_distance"] = mean_distance;
    trajectory["final_occupied_landmarks"] = occupied;
    ++episodes_;
    final_distance_sum_ += mean_distance;
    occupied_sum_ += occupied;
    for (int i = 0; i < config_.num_agents; ++i) {
      AgentEpisode& agent = agents_[i];
      nlohmann::json& out = trajectory["agents"][i];
      out["initial_position"] = Pair(agent.initial_position);
      out["initial_velocity"] = Pair(agent.initial_velocity);
      out["positions"] = std::move(agent.positions);
      out["velocities"] = std::move(agent.velocities);
      out["rewards"] = std::move(agent.rewards);
      out["collisions"] = agent.collisions;
      agent.total_collisions += agent.collisions;
    }
  }

  nlohmann::json AgentSummary(int agent) const override {
    const double episodes = std::max<int64_t>(episodes_, 1);
    return {{"collisions", agents_[agent].total_collisions},
            {"collisions_per_episode", episodes_ > 0 ? agents_[agent].total_collisions / episodes : 0.0},
            {"mean_final_landmark_distance", episodes_ > 0 ? final_distance_sum_ / episodes : 0.0},
            {"mean_final_occupied_landmarks", episodes_ > 0 ? occupied_sum_ / episodes : 0.0}};
  }

  std::string FormatAgentSummary(int agent) const override {
    const nlohmann::json s = AgentSummary(agent);
    std::string out;
    out += fmt::format("  collisions per episode  : {:.3f} (agent-steps overlapping another agent)\n",
                       s["collisions_per_episode"].get<double>());
    out += fmt::format("  final landmark distance : {:.3f} mean to the nearest agent, {:.2f} of {} occupied "
                       "(all agents)\n",
                       s["mean_final_landmark_distance"].get<double>(), s["mean_final_occupied_landmarks"].get<double>(),
                       config_.num_agents);
    return out;
  }

  std::string Render(const MultiAgentEnv& env) const override {
    return RenderSpreadText(dynamic_cast<const SpreadEnv&>(env));
  }

 private:
  struct AgentEpisode {
    Vec2 initial_position, initial_velocity;
    nlohmann::json positions, velocities, rewards;  // After every step.
    int64_t collisions = 0;                          // This episode: other agents overlapped, summed over steps.
    int64_t total_collisions = 0;                    // Over every episode so far.
  };

  SpreadConfig config_;
  std::vector<Vec2> landmarks_;
  std::vector<AgentEpisode> agents_;
  int64_t episodes_ = 0;
  double final_distance_sum_ = 0;
  double occupied_sum_ = 0;
};

}  // namespace

std::unique_ptr<EpisodeAnalyzer> MakeSpreadAnalyzer(const SpreadConfig& config) {
  return std::make_unique<SpreadAnalyzer>(config);
}

}  // namespace imbue
