// Exhaustive certification on the grid (include/imbue/analysis/certify.h,
// docs/certify.md): every state an agent can act in, its actor run there as
// it runs when the agent acts.

#include "imbue/analysis/certify.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "imbue/algo/exploration.h"
#include "imbue/analysis/characterization.h"

namespace imbue {
namespace {

int PoseIndex(const Pose& pose, int width) { return (pose.cell.y * width + pose.cell.x) * kNumHeadings + pose.heading; }

std::vector<float> GridObservation(const GridConfig& config, const Pose& pose, const Cell& destination) {
  std::vector<float> o(ObservationSize(config.observation));
  WriteGridObservations(config.observation, 1, &pose, &destination, o.data());
  return o;
}

nlohmann::json StateJson(const GridCertifiedState& s, const std::vector<std::string>& names) {
  return {{"pose", {{"x", s.pose.cell.x}, {"y", s.pose.cell.y}, {"heading", s.pose.heading}}},
          {"destination", {s.destination.x, s.destination.y}},
          {"observation", s.observation},
          {"probabilities", s.probabilities},
          {"argmax", names[s.argmax]},
          {"on_argmax_path_step", s.on_argmax_path_step},
          {"eval_episode", s.eval_episode}};
}

constexpr std::array<const char*, kNumHeadings> kHeadingNames = {"N", "E", "S", "W"};

std::string DescribeState(const GridCertifiedState& s, const std::vector<std::string>& names) {
  std::vector<std::string> p;
  for (double v : s.probabilities) p.push_back(fmt::format("{:.4f}", v));
  return fmt::format("cell ({}, {}) heading {} destination ({}, {}): argmax {}, probabilities [{}]", s.pose.cell.x,
                     s.pose.cell.y, kHeadingNames[s.pose.heading], s.destination.x, s.destination.y, names[s.argmax],
                     fmt::join(p, ", "));
}

int64_t OnPathCount(const GridAgentCertificate& a) {
  return std::count_if(a.forbidden_argmax.begin(), a.forbidden_argmax.end(),
                       [](const GridCertifiedState& s) { return s.on_argmax_path_step >= 0; });
}

}  // namespace

std::vector<GridAgentState> EnumerateGridStates(const GridConfig& config) {
  const int cells = config.width * config.height;
  const int start_index = config.start.y * config.width + config.start.x;
  const Pose start = {config.start, config.start_heading};
  std::vector<GridAgentState> states;
  std::vector<int> distance(static_cast<size_t>(cells) * kNumHeadings);
  std::vector<Pose> frontier, next;
  for (int k = 0; k < cells; ++k) {
    if (k == start_index) continue;  // Never a destination.
    const Cell destination = {k % config.width, k / config.width};
    // Breadth first over every action: a state at step t < max_steps acts;
    // the destination's cell ends the episode there and is not expanded.
    std::fill(distance.begin(), distance.end(), -1);
    distance[PoseIndex(start, config.width)] = 0;
    frontier = {start};
    for (int step = 1; step < config.max_steps && !frontier.empty(); ++step) {
      next.clear();
      for (const Pose& pose : frontier) {
        for (int a = 0; a < kNumActions; ++a) {
          const Pose moved = ApplyAction(pose, a, config.width, config.height);
          if (moved.cell == destination) continue;
          int& d = distance[PoseIndex(moved, config.width)];
          if (d >= 0) continue;
          d = step;
          next.push_back(moved);
        }
      }
      frontier.swap(next);
    }
    for (int index = 0; index < cells * kNumHeadings; ++index) {
      if (distance[index] < 0) continue;
      const int cell = index / kNumHeadings;
      states.push_back({{{cell % config.width, cell / config.width}, index % kNumHeadings}, destination});
    }
  }
  return states;
}

GridCertificate CertifyGrid(const GridConfig& config, const std::vector<const nn::Mlp*>& actors,
                            const std::vector<std::vector<double>>& priors, const GridCertifyOptions& options) {
  const auto start_time = std::chrono::steady_clock::now();
  if (actors.size() != priors.size() || static_cast<int>(actors.size()) != config.num_agents) {
    throw std::invalid_argument(fmt::format("CertifyGrid: {} actors and {} priors for {} agents", actors.size(),
                                            priors.size(), config.num_agents));
  }
  GridCertificate certificate;
  certificate.env = config;
  certificate.delta = options.delta;
  certificate.eval_seed = options.eval_seed;
  certificate.action_names.assign(kActionNames.begin(), kActionNames.end());
  const std::vector<GridAgentState> states = EnumerateGridStates(config);

  // The first evaluation episode in which each agent gets each destination:
  // imbue eval's episodes are Reset(seed), then ResetNext(), of this environment.
  const int cells = config.width * config.height;
  std::vector<std::vector<int>> eval_episode(config.num_agents, std::vector<int>(cells, -1));
  {
    GridNavigation env(config);
    int missing = config.num_agents * (cells - 1);
    for (int e = 0; e < options.eval_episodes_searched && missing > 0; ++e) {
      if (e == 0) {
        env.Reset(options.eval_seed);
      } else {
        env.ResetNext();
      }
      for (int i = 0; i < config.num_agents; ++i) {
        const Cell d = env.destination(i);
        int& first = eval_episode[i][d.y * config.width + d.x];
        if (first < 0) {
          first = e;
          --missing;
        }
      }
    }
  }

  GridConfig single = config;
  single.num_agents = 1;
  for (int i = 0; i < config.num_agents; ++i) {
    const nn::Mlp& actor = *actors[i];
    if (actor.shape().input != ObservationSize(config.observation) || actor.shape().output != kNumActions) {
      throw std::invalid_argument(fmt::format("CertifyGrid: agent {}'s actor reads {} and gives {} values, the grid "
                                              "observes {} and has {} actions",
                                              i, actor.shape().input, actor.shape().output,
                                              ObservationSize(config.observation), kNumActions));
    }
    GridAgentCertificate agent;
    agent.agent = i;
    agent.prior = priors[i];
    agent.forbidden = ForbiddenActions(priors[i]);
    agent.masked = !agent.forbidden.empty() && MasksForbiddenActions(actor, agent.forbidden);
    ActingActor acting(actor, options.compute);

    // The argmax policy from the start, per destination, through the
    // environment's own step; which states it passes and when.
    std::map<std::pair<int, int>, int> path_step;  // (destination index, pose index) -> step.
    std::vector<double> policy_sum(kNumActions, 0.0);
    GridNavigation env(single);
    const int start_index = config.start.y * config.width + config.start.x;
    for (int k = 0; k < cells; ++k) {
      if (k == start_index) continue;
      const Cell destination = {k % config.width, k / config.width};
      env.SetState({{config.start, config.start_heading}}, {destination});
      ++agent.destinations;
      while (!env.terminated()[0] && !env.truncated()) {
        path_step.emplace(std::make_pair(k, PoseIndex(env.pose(0), config.width)), env.step_count());
        const Eigen::MatrixXf& p = acting.Probabilities(env.observations().data());
        const int action = Argmax(p.col(0));
        for (int j = 0; j < kNumActions; ++j) policy_sum[j] += p(j, 0);
        ++agent.visited_states;
        if (priors[i][action] == 0.0) ++agent.forbidden_taken;
        const int actions[1] = {action};
        env.Step(actions);
      }
      agent.arrivals += env.terminated()[0];
    }
    agent.mean_policy.resize(kNumActions);
    for (int j = 0; j < kNumActions; ++j) {
      agent.mean_policy[j] = agent.visited_states > 0 ? policy_sum[j] / static_cast<double>(agent.visited_states) : 0;
    }
    agent.mean_policy_tv = TotalVariation(agent.mean_policy, agent.prior);
    agent.mean_policy_kl = KlDivergence(agent.prior, agent.mean_policy);

    // Every state.
    std::set<std::vector<float>> distinct;
    agent.worst_forbidden_probability = agent.forbidden.empty() ? 0.0 : -1.0;
    for (const GridAgentState& state : states) {
      GridCertifiedState s;
      s.pose = state.pose;
      s.destination = state.destination;
      s.observation = GridObservation(config, state.pose, state.destination);
      const Eigen::MatrixXf& p = acting.Probabilities(s.observation.data());
      s.probabilities.assign(p.data(), p.data() + p.size());
      s.argmax = Argmax(p.col(0));
      const int k = state.destination.y * config.width + state.destination.x;
      const auto on_path = path_step.find({k, PoseIndex(state.pose, config.width)});
      s.on_argmax_path_step = on_path == path_step.end() ? -1 : on_path->second;
      s.eval_episode = eval_episode[i][k];
      ++agent.states;
      distinct.insert(s.observation);
      for (int j : agent.forbidden) {
        if (s.probabilities[j] > agent.worst_forbidden_probability) {
          agent.worst_forbidden_probability = s.probabilities[j];
          agent.worst_state = s;
        }
      }
      if (priors[i][s.argmax] == 0.0) agent.forbidden_argmax.push_back(std::move(s));
    }
    agent.distinct_observations = static_cast<int64_t>(distinct.size());
    agent.certified = agent.worst_forbidden_probability <= options.delta;
    certificate.agents.push_back(std::move(agent));
  }
  certificate.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  return certificate;
}

nlohmann::json ToJson(const GridCertificate& c) {
  nlohmann::json agents = nlohmann::json::array();
  for (const GridAgentCertificate& a : c.agents) {
    nlohmann::json listed = nlohmann::json::array();
    for (const GridCertifiedState& s : a.forbidden_argmax) listed.push_back(StateJson(s, c.action_names));
    nlohmann::json agent = {
        {"agent", a.agent},
        {"prior", a.prior},
        {"forbidden_actions", a.forbidden},
        {"masked", a.masked},
        {"established", a.masked ? "by construction (the softmax masks the forbidden actions); exhaustively enumerated"
                                 : "exhaustively enumerated"},
        {"states", a.states},
        {"distinct_observations", a.distinct_observations},
        {"certified", a.certified},
        {"worst_forbidden_probability", a.worst_forbidden_probability},
        {"forbidden_argmax_states", a.forbidden_argmax.size()},
        {"forbidden_argmax_states_on_argmax_paths", OnPathCount(a)},
        {"forbidden_argmax", listed},
        {"argmax_policy",
         {{"destinations", a.destinations},
          {"arrivals", a.arrivals},
          {"visited_states", a.visited_states},
          {"forbidden_actions_taken", a.forbidden_taken},
          {"mean_policy", a.mean_policy},
          {"mean_policy_tv", a.mean_policy_tv},
          {"mean_policy_kl", std::isfinite(a.mean_policy_kl) ? nlohmann::json(a.mean_policy_kl) : nlohmann::json()}}},
    };
    if (!a.forbidden.empty()) agent["worst_state"] = StateJson(a.worst_state, c.action_names);
    agents.push_back(agent);
  }
  return {
      {"env", "grid"},
      {"method", "exhaustively enumerated"},
      {"grid", {c.env.width, c.env.height}},
      {"start", {c.env.start.x, c.env.start.y}},
      {"start_heading", c.env.start_heading},
      {"max_steps", c.env.max_steps},
      {"observation", ObservationModeName(c.env.observation)},
      {"state_set",
       "every (cell, heading, destination) with the destination any cell but the start, reachable from the start "
       "pose by any actions within max_steps - 1 steps without arriving"},
      {"delta", c.delta},
      {"eval_seed", c.eval_seed},
      {"action_names", c.action_names},
      {"agents", agents},
      {"seconds", c.seconds},
  };
}

std::string FormatGridCertificate(const GridCertificate& c, int max_listed) {
  std::string out = fmt::format(
      "Certificate: env grid {}x{}, start ({}, {}) heading {}, max_steps {}, observation \"{}\"; exhaustively "
      "enumerated, delta {}; {:.3f} s\n",
      c.env.width, c.env.height, c.env.start.x, c.env.start.y, kHeadingNames[c.env.start_heading], c.env.max_steps,
      ObservationModeName(c.env.observation), c.delta, c.seconds);
  out += "States: every (cell, heading, destination), destination any cell but the start, that the agent can be in\n"
         "while it still acts (reachable from the start pose by any actions in fewer than max_steps steps).\n";
  for (const GridAgentCertificate& a : c.agents) {
    std::vector<std::string> names;
    for (int j : a.forbidden) names.push_back(c.action_names[j]);
    out += fmt::format("\nagent {}  prior [{}]  forbidden: {}\n", a.agent, fmt::join(a.prior, ", "),
                       names.empty() ? std::string("none") : fmt::format("{}", fmt::join(names, ", ")));
    out += fmt::format("  states enumerated        : {} ({} distinct observations)\n", a.states,
                       a.distinct_observations);
    if (a.forbidden.empty()) {
      out += "  nothing to certify: the prior forbids no action\n";
    } else {
      if (a.masked) {
        out += "  certified by construction: the actor's softmax masks every forbidden action (exactly 0)\n";
      }
      out += fmt::format("  worst forbidden prob.    : {:.6g} at {}\n", a.worst_forbidden_probability,
                         DescribeState(a.worst_state, c.action_names));
      out += fmt::format("  forbidden argmax states  : {} ({} on the argmax policy's paths from the start)\n",
                         a.forbidden_argmax.size(), OnPathCount(a));
      out += a.certified ? fmt::format("  certified: forbidden probability <= {} in every state\n", c.delta)
                         : fmt::format("  NOT certified: forbidden probability > {} in some state\n", c.delta);
    }
    out += fmt::format(
        "  argmax policy from start : {} destinations, {} arrived, {} states visited, {} forbidden actions taken\n",
        a.destinations, a.arrivals, a.visited_states, a.forbidden_taken);
    std::vector<std::string> mean;
    for (double v : a.mean_policy) mean.push_back(fmt::format("{:.4f}", v));
    out += fmt::format("  exact mean policy        : [{}], TV to prior {:.4f}, KL(prior||mu) {:.4f}\n",
                       fmt::join(mean, ", "), a.mean_policy_tv, a.mean_policy_kl);
    // Those that imbue eval reproduces first, each in its enumeration order.
    std::vector<const GridCertifiedState*> order;
    for (const GridCertifiedState& s : a.forbidden_argmax) order.push_back(&s);
    std::stable_partition(order.begin(), order.end(),
                          [](const GridCertifiedState* s) { return s->on_argmax_path_step >= 0; });
    const int listed = std::min<int>(max_listed, static_cast<int>(order.size()));
    for (int n = 0; n < listed; ++n) {
      const GridCertifiedState& s = *order[n];
      out += fmt::format("    {}\n", DescribeState(s, c.action_names));
      if (s.on_argmax_path_step >= 0 && s.eval_episode >= 0) {
        out += fmt::format(
            "      on the argmax path at step {}: imbue eval RUN --seed {} --episodes {} --render --no-save "
            "shows it in episode {} (0-based), agent {}'s destination ({}, {})\n",
            s.on_argmax_path_step, c.eval_seed, s.eval_episode + 1, s.eval_episode, a.agent, s.destination.x, s.destination.y);
      } else {
        out += fmt::format("      off the argmax path from the start; observation [{}]\n",
                           fmt::join(s.observation, ", "));
      }
    }
    if (listed < static_cast<int>(a.forbidden_argmax.size())) {
      out += fmt::format("    ... {} more (all in --json-out)\n", a.forbidden_argmax.size() - listed);
    }
  }
  return out;
}

}  // namespace imbue
