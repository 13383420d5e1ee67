#include "imbue/algo/maddpg.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>


namespace imbue {
namespace {

// The masking regularizer's mask: the actions the prior gives any probability.
std::vector<uint8_t> AllowedActions(const std::vector<double>& prior) {
  std::vector<uint8_t> allowed(prior.size());
  for (size_t j = 0; j < prior.size(); ++j) allowed[j] = prior[j] > 0.0;
  return allowed;
}

}  // namespace

double ContractBallRadius(const AgentSpec& spec) {
  double smallest_allowed = 1.0;
  for (double p : spec.prior) {
    if (p > 0.0) smallest_allowed = std::min(smallest_allowed, p);
  }
  return std::min(spec.contract.max_mean_policy_tv, smallest_allowed);
}


const char* RegularizerKindName(RegularizerKind kind) {
  switch (kind) {
    case RegularizerKind::kBatchMeanL2: return "batch_mean_l2";
    case RegularizerKind::kPerStateL2: return "per_state_l2";
    case RegularizerKind::kPerStateKl: return "per_state_kl";
    case RegularizerKind::kEntropy: return "entropy";
    case RegularizerKind::kMasking: return "masking";
    case RegularizerKind::kMaskedKl: return "masked_kl";
    case RegularizerKind::kMaskedMean: return "masked_mean";
    case RegularizerKind::kWithinContract: return "within_contract";
  }
  return "?";
}

bool ParseRegularizerKind(const std::string& name, RegularizerKind* kind) {
  for (RegularizerKind k : kRegularizerKinds) {
    if (name == RegularizerKindName(k)) {
      *kind = k;
      return true;
    }
  }
  return false;
}

const char* OtherActionsName(OtherActions other) {
  return other == OtherActions::kCurrentPolicies ? "current" : "replay";
}

bool ParseOtherActions(const std::string& name, OtherActions* other) {
  if (name == "current") *other = OtherActions::kCurrentPolicies;
  else if (name == "replay") *other = OtherActions::kReplay;
  else return false;
  return true;
}

Maddpg::Maddpg(const MaddpgConfig& config, const std::vector<AgentSpec>& agents, int observation_size,
               int num_actions, uint64_t seed)
    : Maddpg(config, agents, std::vector<int>(agents.size(), observation_size), num_actions, seed) {}

Maddpg::Maddpg(const MaddpgConfig& config, const std::vector<AgentSpec>& agents,
               const std::vector<int>& observation_sizes, int num_actions, uint64_t seed)
    : config_(config),
      observation_sizes_(observation_sizes),
      num_actions_(num_actions),
      // More threads than agents would have nothing to do.
      agent_team_(std::max({1, std::min(config.agent_threads, static_cast<int>(agents.size())),
                            config.batch_threads})) {
  const int n = static_cast<int>(agents.size());
  if (n < 1) throw std::invalid_argument("Maddpg: no agents");
  if (observation_sizes_.size() != agents.size()) {
    throw std::invalid_argument(fmt::format("Maddpg: {} observation sizes for {} agents", observation_sizes_.size(), n));
  }
  for (int size : observation_sizes_) {
    observation_offsets_.push_back(total_observation_size_);
    total_observation_size_ += size;
  }
  if (config.batch_threads > 1 && config.agent_threads > 1) {
    throw std::invalid_argument("Maddpg: batch_threads and agent_threads cannot both exceed 1");
  }
  Rng init_rng(seed);
  // The critic sees every agent's observation and action, concatenated.
  const nn::MlpShape critic_shape = {total_observation_size_ + n * num_actions, config.hidden_width,
                                     config.hidden_layers, 1, nn::OutputActivation::kIdentity};
  for (int i = 0; i < n; ++i) {
    const AgentSpec& spec = agents[i];
    const nn::MlpShape actor_shape = {observation_sizes_[i], config.hidden_width, config.hidden_layers,
                                      num_actions, nn::OutputActivation::kSoftmax};
    if (static_cast<int>(spec.prior.size()) != num_actions) {
      throw std::invalid_argument(fmt::format("Maddpg: prior has {} entries, expected {}",
                                              spec.prior.size(), num_actions));
    }
    MaddpgAgent agent;
    agent.spec = spec;
    agent.prior.resize(num_actions);
    for (int j = 0; j < num_actions; ++j) agent.prior(j) = static_cast<float>(spec.prior[j]);
    agent.actor = nn::Mlp(actor_shape, init_rng);
    if (MasksForbiddenActions(config.regularizer)) agent.actor.SetOutputMask(AllowedActions(spec.prior));
    if (config.regularizer == RegularizerKind::kWithinContract) {
      agent.actor.SetOutputBall(spec.prior, ContractBallRadius(spec));
    }
    agent.critic = nn::Mlp(critic_shape, init_rng);
    agent.target_actor = agent.actor;  // theta' <- theta
    agent.target_critic = agent.critic;
    agent.actor_optimizer = nn::Adam(config.actor_optimizer, agent.actor.num_parameters());
    agent.critic_optimizer = nn::Adam(config.critic_optimizer, agent.critic.num_parameters());
    agents_.push_back(std::move(agent));
  }
  if (config.batch_threads > 1) {
    parts_.resize(config.batch_threads);
    for (int p = 1; p < config.batch_threads; ++p) {
      for (const MaddpgAgent& agent : agents_) {
        parts_[p].actors.push_back(agent.actor);
        parts_[p].critics.push_back(agent.critic);
      }
    }
  }
}

std::vector<nn::Mlp*> Maddpg::Networks() {
  std::vector<nn::Mlp*> networks;
  for (MaddpgAgent& agent : agents_) {
    networks.insert(networks.end(), {&agent.actor, &agent.critic, &agent.target_actor, &agent.target_critic});
  }
  return networks;
}

std::vector<const nn::Mlp*> Maddpg::Networks() const {
  std::vector<const nn::Mlp*> networks;
  for (const MaddpgAgent& agent : agents_) {
    networks.insert(networks.end(), {&agent.actor, &agent.critic, &agent.target_actor, &agent.target_critic});
  }
  return networks;
}

void Maddpg::Act(std::span<const float> observations, Eigen::MatrixXf& distributions) {
  if (observations.size() != static_cast<size_t>(total_observation_size_)) {
    throw std::invalid_argument(fmt::format("Maddpg::Act: {} observation floats, the agents take {}",
                                            observations.size(), total_observation_size_));
  }
  const nn::ScopedCompute compute(config_.compute);
  distributions.resize(num_actions_, num_agents());
  act_workspaces_.resize(num_agents());
  // Batch-1 inference is bound by reading the weights; the agents' actors are
  // read side by side when agent threads are allowed, and from bf16 copies,
  // half the bytes, where the run's settings name the "act" role. A copy is
  // packed on the agent's own thread at the first step after its actor changed.
  ForEachOnTeam(num_agents(), [&](int i) {
    ActWorkspace& w = act_workspaces_[i];
    w.observation = Eigen::Map<const Eigen::VectorXf>(observations.data() + observation_offsets_[i],
                                                      observation_sizes_[i]);
    agents_[i].actor.InferToAct(w.observation, w.distribution, w.scratch_a, w.scratch_b, &w.bf16_actor);
    distributions.col(i) = w.distribution;
  });
}

void Maddpg::Update(const ReplayBatch& batch, std::vector<AgentUpdateStats>& stats) {
  const nn::ScopedCompute compute(config_.compute);
  const int n = num_agents();
  const int m = num_actions_;
  const int obs_rows = total_observation_size_;
  const Eigen::Index b = batch.observations.cols();
  stats.resize(n);
  workspaces_.resize(n);

  critic_input_.resize(obs_rows + n * m, b);
  critic_input_.topRows(obs_rows) = batch.observations;
  critic_input_.bottomRows(n * m) = batch.actions;
  next_critic_input_.resize(obs_rows + n * m, b);
  next_critic_input_.topRows(obs_rows) = batch.next_observations;
  actor_input_.resize(obs_rows + n * m, b);
  actor_input_.topRows(obs_rows) = batch.observations;
  if (config_.other_actions == OtherActions::kReplay) actor_input_.bottomRows(n * m) = batch.actions;

  // Target actions mu'_j(o'_j) and the current actions mu_j(o_j) that the other
  // agents' actor steps see: once per batch for all agents. Agent i's own rows
  // are overwritten by mu_i(o_i) in its actor step, so one agent needs none.
  const bool current_actions = config_.other_actions == OtherActions::kCurrentPolicies && n > 1;
  if (!parts_.empty()) {
    UpdateSplit(batch, current_actions, stats);
  } else {
    UpdateWhole(batch, current_actions, stats);
  }
  for (int i = 0; i < n; ++i) stats[i].lambda = agents_[i].spec.lambda;
}

void Maddpg::UpdateWhole(const ReplayBatch& batch, bool current_actions, std::vector<AgentUpdateStats>& stats) {
  const int n = num_agents();
  const int m = num_actions_;
  const int obs_rows = total_observation_size_;
  ForEachOnTeam(n, [&](int j) {
    AgentWorkspace& w = workspaces_[j];
    agents_[j].target_actor.Infer(batch.next_observations.middleRows(observation_offsets_[j], observation_sizes_[j]),
                                  w.actions, w.scratch_a, w.scratch_b);
    next_critic_input_.middleRows(obs_rows + j * m, m) = w.actions;
    if (current_actions) {
      // A caching Forward: agent j's own actor step reuses it (the actor is
      // unchanged until then), which saves one w x w product per agent.
      actor_input_.middleRows(obs_rows + j * m, m) =
          agents_[j].actor.Forward(batch.observations.middleRows(observation_offsets_[j], observation_sizes_[j]));
    }
  });

  // Each agent's step touches only its own networks and workspace, so the agents
  // can run in parallel with results identical to running them in order.
  ForEachOnTeam(n, [&](int i) { UpdateAgent(i, batch, current_actions, stats[i]); });
}

void Maddpg::UpdateAgent(int i, const ReplayBatch& batch, bool actor_forward_done, AgentUpdateStats& stat) {
  const int m = num_actions_;
  const int obs_rows = total_observation_size_;
  const float gamma = static_cast<float>(config_.gamma);
  const float tau = static_cast<float>(config_.tau);
  const float reward_scale = static_cast<float>(config_.reward_scale);
  MaddpgAgent& agent = agents_[i];
  AgentWorkspace& w = workspaces_[i];
  const auto observation = batch.observations.middleRows(observation_offsets_[i], observation_sizes_[i]);

  // y_i = s r_i + gamma (1 - arrived'_i) Q'_i(o', mu'(o')); truncation bootstraps.
  agent.target_critic.Infer(next_critic_input_, w.target_q, w.scratch_a, w.scratch_b);
  w.td_target = reward_scale * batch.rewards.row(i) +
                gamma * ((1.0f - batch.next_arrived.row(i).array()) * w.target_q.array()).matrix();
  // The divergence guard: the first non-finite loss, gradient or parameter is named.
  stat.divergence.clear();
  auto guard = [&](bool finite, const char* what) {
    if (!finite && stat.divergence.empty()) stat.divergence = fmt::format("agent {} {}", i, what);
  };
  agent.critic.ZeroGradients();
  stat.critic_loss = CriticTdLoss(agent.critic, critic_input_, w.td_target, w.loss);
  guard(std::isfinite(stat.critic_loss), "critic loss");
  // The critic's soft target update comes with its step: the actor step
  // below reads the critic, never its target.
  const nn::StepChecks critic_step =
      nn::StepAndSoftUpdate(agent.critic, agent.critic_optimizer, config_.gradient_clip, tau, agent.target_critic);
  guard(critic_step.gradients_finite, "critic gradient");
  guard(critic_step.parameters_finite, "critic parameters");

  // Eq. (multi_agent): minimize -Q_i(o, a_1, .., mu_i(o_i), .., a_N) + lambda_i R(mu_i).
  agent.actor.ZeroGradients();
  w.actor_input = actor_input_;
  const ActorLossValue actor_loss =
      ActorLoss(agent.actor, agent.critic, observation, w.actor_input, obs_rows + i * m, config_.regularizer,
                agent.prior, static_cast<float>(agent.spec.lambda), static_cast<float>(config_.kl_floor), w.loss,
                actor_forward_done ? ActorForward::kReuseLast : ActorForward::kRun);
  stat.mean_action = agent.actor.output().rowwise().mean();
  stat.actor_loss = actor_loss.total;
  stat.regularizer_loss = actor_loss.penalty;
  guard(std::isfinite(actor_loss.total), "actor loss");
  const nn::StepChecks actor_step =
      nn::StepAndSoftUpdate(agent.actor, agent.actor_optimizer, config_.gradient_clip, tau, agent.target_actor);
  guard(actor_step.gradients_finite, "actor gradient");
  guard(actor_step.parameters_finite, "actor parameters");
}

namespace {

// Part p of `parts` over b columns: [begin, begin + count).
struct ColumnRange {
  Eigen::Index begin;
  Eigen::Index count;
};
ColumnRange PartColumns(Eigen::Index b, int p, int parts) {
  const Eigen::Index begin = b * p / parts;
  return {begin, b * (p + 1) / parts - begin};
}

}  // namespace

void Maddpg::UpdateSplit(const ReplayBatch& batch, bool current_actions, std::vector<AgentUpdateStats>& stats) {
  const int n = num_agents();
  const int m = num_actions_;
  const int obs_rows = total_observation_size_;
  const Eigen::Index b = batch.observations.cols();
  const int parts = static_cast<int>(std::min<Eigen::Index>(static_cast<Eigen::Index>(parts_.size()), b));
  // Target actions (and the current ones the other agents' actor steps see),
  // column range by column range; Infer leaves the networks untouched, so the
  // parts share them.
  ForEachOnTeam(parts, [&](int p) {
    const ColumnRange cols = PartColumns(b, p, parts);
    AgentWorkspace& w = parts_[p].workspace;
    for (int j = 0; j < n; ++j) {
      agents_[j].target_actor.Infer(
          batch.next_observations.block(observation_offsets_[j], cols.begin, observation_sizes_[j], cols.count), w.actions,
          w.scratch_a, w.scratch_b);
      next_critic_input_.block(obs_rows + j * m, cols.begin, m, cols.count) = w.actions;
      if (current_actions) {
        agents_[j].actor.Infer(
            batch.observations.block(observation_offsets_[j], cols.begin, observation_sizes_[j], cols.count), w.actions,
            w.scratch_a, w.scratch_b);
        actor_input_.block(obs_rows + j * m, cols.begin, m, cols.count) = w.actions;
      }
    }
  });
  for (int i = 0; i < n; ++i) UpdateAgentSplit(i, batch, parts, stats[i]);
}

void Maddpg::UpdateAgentSplit(int i, const ReplayBatch& batch, int parts, AgentUpdateStats& stat) {
  const int m = num_actions_;
  const int obs_rows = total_observation_size_;
  const float gamma = static_cast<float>(config_.gamma);
  const float reward_scale = static_cast<float>(config_.reward_scale);
  MaddpgAgent& agent = agents_[i];
  const Eigen::Index b = batch.observations.cols();
  auto critic_of = [&](int p) -> nn::Mlp& { return p == 0 ? agent.critic : parts_[p].critics[i]; };
  auto actor_of = [&](int p) -> nn::Mlp& { return p == 0 ? agent.actor : parts_[p].actors[i]; };
  // Part p's losses are means over its own columns: weighting them by their
  // share of the batch gives the whole batch's mean and its gradient.
  auto share = [&](int p) { return static_cast<float>(PartColumns(b, p, parts).count) / static_cast<float>(b); };
  stat.divergence.clear();
  auto guard = [&](bool finite, const char* what) {
    if (!finite && stat.divergence.empty()) stat.divergence = fmt::format("agent {} {}", i, what);
  };

  // Critic step, and the actor's forward pass, which does not depend on it.
  ForEachOnTeam(parts, [&](int p) {
    const ColumnRange cols = PartColumns(b, p, parts);
    BatchPart& part = parts_[p];
    AgentWorkspace& w = part.workspace;
    nn::Mlp& critic = critic_of(p);
    nn::Mlp& actor = actor_of(p);
    if (p > 0) {
      critic.parameters() = std::as_const(agent.critic).parameters();
      actor.parameters() = std::as_const(agent.actor).parameters();
    }
    critic.ZeroGradients();
    actor.ZeroGradients();
    agent.target_critic.Infer(next_critic_input_.middleCols(cols.begin, cols.count), w.target_q, w.scratch_a,
                              w.scratch_b);
    w.td_target = reward_scale * batch.rewards.block(i, cols.begin, 1, cols.count) +
                  gamma * ((1.0f - batch.next_arrived.block(i, cols.begin, 1, cols.count).array()) *
                           w.target_q.array())
                              .matrix();
    part.critic_loss = CriticTdLoss(critic, critic_input_.middleCols(cols.begin, cols.count), w.td_target, w.loss);
    part.action_sum =
        actor.Forward(batch.observations.block(observation_offsets_[i], cols.begin, observation_sizes_[i], cols.count))
            .rowwise()
            .sum();
  });
  // The whole batch's mean action: batch_mean_l2 penalizes it, and the stats report it.
  stat.mean_action = parts_[0].action_sum;
  for (int p = 1; p < parts; ++p) stat.mean_action += parts_[p].action_sum;
  stat.mean_action /= static_cast<float>(b);
  stat.critic_loss = share(0) * parts_[0].critic_loss;
  for (int p = 1; p < parts; ++p) stat.critic_loss += share(p) * parts_[p].critic_loss;
  guard(std::isfinite(stat.critic_loss), "critic loss");
  // The critic's soft update comes with its step: the actor step reads the critic, never its target.
  ApplyGradients(agent.critic, agent.critic_optimizer, agent.target_critic, parts, share,
                 [&](int p) -> nn::Mlp& { return critic_of(p); }, guard, "critic gradient", "critic parameters");

  // Actor step on the updated critic, reusing each part's actor forward.
  ForEachOnTeam(parts, [&](int p) {
    const ColumnRange cols = PartColumns(b, p, parts);
    BatchPart& part = parts_[p];
    AgentWorkspace& w = part.workspace;
    nn::Mlp& critic = critic_of(p);
    nn::Mlp& actor = actor_of(p);
    if (p > 0) critic.parameters() = std::as_const(agent.critic).parameters();
    w.actor_input = actor_input_.middleCols(cols.begin, cols.count);
    part.actor_loss = ActorLoss(
        actor, critic, batch.observations.block(observation_offsets_[i], cols.begin, observation_sizes_[i], cols.count),
        w.actor_input, obs_rows + i * m, config_.regularizer, agent.prior, static_cast<float>(agent.spec.lambda),
        static_cast<float>(config_.kl_floor), w.loss, ActorForward::kReuseLast, &stat.mean_action);
  });
  stat.actor_loss = share(0) * parts_[0].actor_loss.total;
  stat.regularizer_loss = share(0) * parts_[0].actor_loss.penalty;
  for (int p = 1; p < parts; ++p) {
    stat.actor_loss += share(p) * parts_[p].actor_loss.total;
    stat.regularizer_loss += share(p) * parts_[p].actor_loss.penalty;
  }
  guard(std::isfinite(stat.actor_loss), "actor loss");
  ApplyGradients(agent.actor, agent.actor_optimizer, agent.target_actor, parts, share,
                 [&](int p) -> nn::Mlp& { return actor_of(p); }, guard, "actor gradient", "actor parameters");
}

template <class Share, class PartNetwork, class Guard>
void Maddpg::ApplyGradients(nn::Mlp& network, nn::Adam& optimizer, nn::Mlp& target, int parts, const Share& share,
                            const PartNetwork& part_network, const Guard& guard, const char* gradient_name,
                            const char* parameters_name) {
  // The parts' gradients are summed, checked, stepped on, checked again and
  // soft-updated into the target range by range over the parameters, each
  // thread its own range, in cache-sized chunks (nn::StepRangeAndSoftUpdate).
  // Clipping needs the whole gradient's norm first, so it steps on one thread.
  const Eigen::Index size = network.num_parameters();
  const bool clip = config_.gradient_clip > 0.0;
  const float tau = static_cast<float>(config_.tau);
  Eigen::VectorXf& gradients = network.gradients();
  const auto sum_parts = [&](Eigen::Index begin, Eigen::Index count) {
    auto gradient = gradients.segment(begin, count);
    gradient *= share(0);
    for (int q = 1; q < parts; ++q) gradient += share(q) * part_network(q).gradients().segment(begin, count);
  };
  if (clip) {
    ForEachOnTeam(parts, [&](int p) {
      const ColumnRange range = PartColumns(size, p, parts);
      sum_parts(range.begin, range.count);
    });
    guard(nn::AllFinite(gradients), gradient_name);
    nn::ClipGradientNorm(gradients, config_.gradient_clip);
    optimizer.Step(network.parameters(), gradients);
    guard(nn::AllFinite(network.parameters()), parameters_name);
    nn::SoftUpdate(network, tau, target);
    return;
  }
  optimizer.BeginStep();
  // Taken once, on this thread: each gives its network a new version.
  Eigen::VectorXf& parameters = network.parameters();
  Eigen::VectorXf& target_parameters = target.parameters();
  part_checks_.assign(parts, nn::StepChecks{});
  ForEachOnTeam(parts, [&](int p) {
    const ColumnRange range = PartColumns(size, p, parts);
    part_checks_[p] = nn::StepRangeAndSoftUpdate(parameters, gradients, optimizer, tau, target_parameters, range.begin,
                                                 range.begin + range.count, /*check_gradients=*/true, sum_parts);
  });
  bool gradients_finite = true, parameters_finite = true;
  for (const nn::StepChecks& checks : part_checks_) {
    gradients_finite = gradients_finite && checks.gradients_finite;
    parameters_finite = parameters_finite && checks.parameters_finite;
  }
  guard(gradients_finite, gradient_name);
  guard(parameters_finite, parameters_name);
}

}  // namespace imbue
