#include "imbue/train/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>

#include <Eigen/Core>
#include <fmt/format.h>

#include "imbue/algo/exploration.h"

namespace imbue {
namespace {


double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

RunSeeds RunSeeds::FromSeed(uint64_t seed) {
  Rng master(seed);
  RunSeeds seeds;
  seeds.init = master.Fork();
  seeds.env = master.Fork();
  seeds.noise = master.Fork();
  seeds.sample = master.Fork();
  seeds.test = master.Fork();
  return seeds;
}

Trainer::Trainer(const RunConfig& config)
    : config_(config),
      env_(config.env),
      test_env_(config.env),
      maddpg_(config.algo, config.agents, ObservationSize(config.env.observation), kNumActions,
              RunSeeds::FromSeed(config.seed).init),
      replay_(config.replay_capacity, config.env.num_agents, ObservationSize(config.env.observation),
              kNumActions),
      episode_returns_(config.env.num_agents, 0.0),
      executed_(config.env.num_agents, 0) {
  const RunSeeds seeds = RunSeeds::FromSeed(config.seed);
  env_.Reset(seeds.env);
  test_env_.Reset(seeds.test);
  noise_rng_.Seed(seeds.noise);
  sample_rng_.Seed(seeds.sample);
  Eigen::setNbThreads(config.train.threads);
  nn::SetMatmulKernel(ResolveMatmulKernel(config.train));
}

const IterationMetrics& Trainer::RunIteration() {
  const int n = config_.env.num_agents;
  IterationMetrics& metrics = metrics_;
  metrics.iteration = ++iteration_;
  metrics.episodes_ended = 0;
  metrics.test_return.reset();
  const double sigma = NoiseScale(config_.explore, iteration_ - 1, config_.train.iterations);

  const auto rollout_start = std::chrono::steady_clock::now();
  double return_sum = 0;
  stored_actions_.resize(kNumActions, n);
  for (int step = 0; step < config_.train.steps_per_iteration; ++step) {
    observations_ = env_.observations();
    maddpg_.Act(observations_, distributions_);
    for (int i = 0; i < n; ++i) {
      executed_[i] = Explore(config_.explore, sigma, distributions_.col(i), noise_rng_, stored_actions_.col(i));
    }
    env_.Step(executed_.data());
    replay_.Add(observations_, stored_actions_, env_.rewards().data(), env_.observations(),
                env_.terminated().data());
    for (int i = 0; i < n; ++i) episode_returns_[i] += env_.rewards()[i];
    ++env_steps_;
    if (env_.done()) {
      double episode_return = 0;
      for (double& r : episode_returns_) {
        episode_return += r;
        r = 0;
      }
      return_sum += episode_return;
      ++metrics.episodes_ended;
      ++episodes_;
      env_.Reset();
    }
  }
  metrics.env_steps = env_steps_;
  metrics.train_return = metrics.episodes_ended > 0 ? return_sum / metrics.episodes_ended
                                                    : std::numeric_limits<double>::quiet_NaN();
  metrics.rollout_seconds = SecondsSince(rollout_start);

  const auto update_start = std::chrono::steady_clock::now();
  metrics.agents.resize(n);
  for (AgentUpdateStats& stats : metrics.agents) {
    stats.critic_loss = stats.actor_loss = stats.regularizer_loss = 0;
    stats.mean_action.setZero(kNumActions);
  }
  int updates = 0;
  metrics.divergence.clear();
  if (replay_.size() >= config_.algo.batch_size) {
    for (int u = 0; u < config_.train.updates_per_iteration && metrics.divergence.empty(); ++u) {
      replay_.Sample(config_.algo.batch_size, sample_rng_, &batch_);
      maddpg_.Update(batch_, update_stats_);
      for (const AgentUpdateStats& stats : update_stats_) {
        if (metrics.divergence.empty() && !stats.divergence.empty()) metrics.divergence = stats.divergence;
      }
      for (int i = 0; i < n; ++i) {
        metrics.agents[i].critic_loss += update_stats_[i].critic_loss;
        metrics.agents[i].actor_loss += update_stats_[i].actor_loss;
        metrics.agents[i].regularizer_loss += update_stats_[i].regularizer_loss;
        metrics.agents[i].mean_action += update_stats_[i].mean_action;
      }
      ++updates;
    }
  }
  if (updates > 0) {
    for (AgentUpdateStats& stats : metrics.agents) {
      stats.critic_loss /= updates;
      stats.actor_loss /= updates;
      stats.regularizer_loss /= updates;
      stats.mean_action /= static_cast<float>(updates);
    }
  }
  metrics.update_seconds = SecondsSince(update_start);

  if (metrics.divergence.empty() && config_.train.test_episodes > 0 &&
      (iteration_ % config_.train.test_interval == 0 || iteration_ == config_.train.iterations)) {
    metrics.test_return = TestReturn(config_.train.test_episodes);
  }
  return metrics;
}

double Trainer::TestReturn(int episodes) {
  double total = 0;
  for (int e = 0; e < episodes; ++e) {
    test_env_.Reset();
    while (!test_env_.done()) {
      maddpg_.Act(test_env_.observations(), distributions_);
      for (int i = 0; i < config_.env.num_agents; ++i) executed_[i] = Argmax(distributions_.col(i));
      test_env_.Step(executed_.data());
      for (float r : test_env_.rewards()) total += r;
    }
  }
  return total / episodes;
}

void Trainer::CaptureState(TrainerState* state) const {
  const std::vector<const nn::Mlp*> networks = maddpg_.Networks();
  state->networks.resize(networks.size());
  for (size_t k = 0; k < networks.size(); ++k) {
    state->networks[k].shape = networks[k]->shape();
    state->networks[k].parameters = networks[k]->parameters();
  }
  state->optimizers.resize(2 * static_cast<size_t>(maddpg_.num_agents()));
  for (int i = 0; i < maddpg_.num_agents(); ++i) {
    const MaddpgAgent& agent = maddpg_.agent(i);
    for (int role = 0; role < 2; ++role) {
      const nn::Adam& adam = role == 0 ? agent.actor_optimizer : agent.critic_optimizer;
      OptimizerState& out = state->optimizers[2 * i + role];
      out.step = adam.step();
      out.first_moment = adam.first_moment();
      out.second_moment = adam.second_moment();
    }
  }
  ReplayState& replay = state->replay;
  replay.capacity = replay_.capacity();
  replay.size = replay_.size();
  replay.next = replay_.next_slot();
  replay.observations = replay_.observations().leftCols(replay.size);
  replay.actions = replay_.actions().leftCols(replay.size);
  replay.rewards = replay_.rewards().leftCols(replay.size);
  replay.next_observations = replay_.next_observations().leftCols(replay.size);
  replay.next_arrived = replay_.next_arrived().leftCols(replay.size);
  state->noise_rng = noise_rng_.state();
  state->sample_rng = sample_rng_.state();
  state->env = env_.state();
  state->test_env = test_env_.state();
  state->iteration = iteration_;
  state->env_steps = env_steps_;
  state->episodes = episodes_;
  state->episode_returns = episode_returns_;
}

bool Trainer::RestoreState(const TrainerState& state, std::string* error) {
  const int n = config_.env.num_agents;
  std::vector<nn::Mlp*> networks = maddpg_.Networks();
  if (!CheckNetworksFit(state.networks, networks, error)) return false;
  if (state.optimizers.size() != 2 * static_cast<size_t>(n)) {
    *error = fmt::format("holds {} optimizers, the config describes {}", state.optimizers.size(), 2 * n);
    return false;
  }
  for (size_t k = 0; k < state.optimizers.size(); ++k) {
    const OptimizerState& adam = state.optimizers[k];
    const Eigen::Index size = networks[4 * (k / 2) + k % 2]->num_parameters();
    const std::string name = NetworkName(4 * (k / 2) + k % 2) + " optimizer";
    if (adam.first_moment.size() != size || adam.second_moment.size() != size) {
      *error = fmt::format("{} holds moments of {} and {} entries, its network has {} parameters", name,
                           adam.first_moment.size(), adam.second_moment.size(), size);
      return false;
    }
    if (adam.step < 0 || !AllFinite(adam.first_moment.data(), size) || !AllFinite(adam.second_moment.data(), size) ||
        (adam.second_moment.array() < 0).any()) {
      *error = fmt::format("{} holds a negative step count, a non-finite moment or a negative second moment", name);
      return false;
    }
    // Adam increments its step on every update: a count beyond what this run can make would overflow.
    const int64_t max_updates = static_cast<int64_t>(config_.train.iterations) * config_.train.updates_per_iteration;
    if (adam.step > max_updates) {
      *error = fmt::format("{} holds a step count of {}, more than the {} updates a run of this config makes", name,
                           adam.step, max_updates);
      return false;
    }
  }
  const ReplayState& replay = state.replay;
  if (replay.capacity != replay_.capacity() || replay.size < 0 || replay.size > replay.capacity || replay.next < 0 ||
      replay.next >= replay.capacity || (replay.size < replay.capacity && replay.next != replay.size)) {
    *error = fmt::format("replay buffer: capacity {}, size {}, next slot {} do not fit replay.capacity = {}",
                         replay.capacity, replay.size, replay.next, replay_.capacity());
    return false;
  }
  auto fits = [&](const Eigen::MatrixXf& m, const Eigen::MatrixXf& like) {
    return m.rows() == like.rows() && m.cols() == replay.size;
  };
  if (!fits(replay.observations, replay_.observations()) || !fits(replay.actions, replay_.actions()) ||
      !fits(replay.rewards, replay_.rewards()) || !fits(replay.next_observations, replay_.next_observations()) ||
      !fits(replay.next_arrived, replay_.next_arrived())) {
    *error = fmt::format("replay buffer: its matrices do not have the config's rows ({} agents) and {} columns", n,
                         replay.size);
    return false;
  }
  for (const Eigen::MatrixXf* m : {&replay.observations, &replay.actions, &replay.rewards, &replay.next_observations,
                                   &replay.next_arrived}) {
    if (!AllFinite(m->data(), m->size())) {
      *error = "replay buffer: holds a non-finite value";
      return false;
    }
  }
  const int64_t capacity = replay_.capacity();
  const int64_t iterations = config_.train.iterations;
  const int64_t steps = config_.train.steps_per_iteration;
  if (state.iteration < 0 || state.iteration > iterations || state.env_steps != state.iteration * steps ||
      state.episodes < 0 || state.episodes > state.env_steps || replay.size != std::min(state.env_steps, capacity) ||
      replay.next != state.env_steps % capacity) {
    *error = fmt::format(
        "counters do not agree with the config: iteration {} (of {}), {} environment steps ({} per iteration), "
        "{} episodes, replay size {} and next slot {}",
        state.iteration, iterations, state.env_steps, steps, state.episodes, replay.size, replay.next);
    return false;
  }
  if (state.episode_returns.size() != static_cast<size_t>(n) ||
      !std::all_of(state.episode_returns.begin(), state.episode_returns.end(), [](double r) { return std::isfinite(r); })) {
    *error = fmt::format("holds {} running episode returns (need {} finite values)", state.episode_returns.size(), n);
    return false;
  }
  GridNavigation env = env_, test_env = test_env_;
  std::string env_error;
  if (!env.RestoreState(state.env, &env_error)) {
    *error = "training " + env_error;
    return false;
  }
  if (!test_env.RestoreState(state.test_env, &env_error)) {
    *error = "testing " + env_error;
    return false;
  }
  Rng noise = noise_rng_, sample = sample_rng_;
  if (!noise.set_state(state.noise_rng) || !sample.set_state(state.sample_rng)) {
    *error = "an exploration or sampling generator's state is all zeros or holds a non-finite pending normal";
    return false;
  }

  // Everything checked: apply.
  for (size_t k = 0; k < networks.size(); ++k) networks[k]->parameters() = state.networks[k].parameters;
  for (int i = 0; i < n; ++i) {
    MaddpgAgent& agent = maddpg_.agent(i);
    for (int role = 0; role < 2; ++role) {
      nn::Adam& adam = role == 0 ? agent.actor_optimizer : agent.critic_optimizer;
      const OptimizerState& in = state.optimizers[2 * i + role];
      adam.first_moment() = in.first_moment;
      adam.second_moment() = in.second_moment;
      adam.set_step(in.step);
    }
  }
  replay_.observations().leftCols(replay.size) = replay.observations;
  replay_.actions().leftCols(replay.size) = replay.actions;
  replay_.rewards().leftCols(replay.size) = replay.rewards;
  replay_.next_observations().leftCols(replay.size) = replay.next_observations;
  replay_.next_arrived().leftCols(replay.size) = replay.next_arrived;
  replay_.RestorePosition(replay.size, replay.next);
  env_ = env;
  test_env_ = test_env;
  noise_rng_ = noise;
  sample_rng_ = sample;
  iteration_ = static_cast<int>(state.iteration);
  env_steps_ = state.env_steps;
  episodes_ = state.episodes;
  episode_returns_ = state.episode_returns;
  return true;
}

}  // namespace imbue
