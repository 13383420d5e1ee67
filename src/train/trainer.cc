#include "imbue/train/trainer.h"

#include <chrono>
#include <cmath>
#include <limits>

#include <Eigen/Core>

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

}  // namespace imbue
