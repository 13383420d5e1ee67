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
  seeds.stop = master.Fork();
  seeds.contract = master.Fork();
  return seeds;
}

std::unique_ptr<Maddpg> MakeModel(const RunConfig& config) {
  const EnvSpec& spec = config.env_spec();
  return std::make_unique<Maddpg>(ModelConfig(config), config.agents, spec.observation_sizes, spec.num_actions,
                                  RunSeeds::FromSeed(config.seed).init);
}

Trainer::Trainer(const RunConfig& config)
    : config_(config),
      env_(config.env->Make()),
      test_env_(config.env->Make()),
      maddpg_(MakeModel(config)),
      replay_(config.replay_capacity, config.num_agents(), config.env_spec().total_observation_size(),
              config.env_spec().num_actions, ReplayBuffer::kTotalObservationSize),
      episode_returns_(config.num_agents(), 0.0),
      observations_(config.env_spec().total_observation_size()),
      executed_(config.num_agents(), 0) {
  const RunSeeds seeds = RunSeeds::FromSeed(config.seed);
  env_->Reset(seeds.env);
  test_env_->Reset(seeds.test);
  noise_rng_.Seed(seeds.noise);
  sample_rng_.Seed(seeds.sample);
  auto_lambda_ = HasAutoLambda(config);
  if (auto_lambda_) {
    // Every agent's contract names the same policy: the [contract] table's.
    contract_options_.episodes = config.algo.dual.episodes;
    contract_options_.seed = seeds.contract;
    contract_options_.policy =
        config.contract.policy == ContractPolicy::kSample ? PolicyMode::kSample : PolicyMode::kArgmax;
    contract_options_.gamma = config.algo.gamma;
    // The training distribution: the episodes `imbue eval` measures stay unseen.
    contract_options_.training_distribution = true;
    contract_options_.environment_figures = false;
  }
}

void Trainer::StepAutoLambdas() {
  if (!contract_env_) contract_env_ = MakeEvaluationEnv(*config_.env, contract_options_);
  const Characterization measured = Characterize(*maddpg_, *config_.env, *contract_env_, contract_options_);
  for (int i = 0; i < config_.num_agents(); ++i) {
    AgentSpec& spec = maddpg_->agent(i).spec;
    if (!spec.auto_lambda) continue;
    const ContractMeasure measure = MeasureContract(measured, i);
    spec.lambda = DualLambdaStep(spec.lambda, ContractViolation(measure, spec.contract, config_.algo.dual.target_fraction),
                                 config_.algo.dual);
  }
}

const IterationMetrics& Trainer::RunIteration() {
  const int n = config_.num_agents();
  const int num_actions = spec().num_actions;
  MultiAgentEnv& env = *env_;
  IterationMetrics& metrics = metrics_;
  metrics.iteration = ++iteration_;
  metrics.episodes_ended = 0;
  metrics.test_return.reset();
  const double sigma = NoiseScale(config_.explore, iteration_ - 1, config_.train.iterations);
  const bool simplex = spec().action_kind == ActionKind::kSimplex;

  const auto rollout_start = std::chrono::steady_clock::now();
  double return_sum = 0;
  stored_actions_.resize(num_actions, n);
  metrics.divergence.clear();
  metrics.divergence_in_exploration = false;
  for (int step = 0; step < config_.train.steps_per_iteration; ++step) {
    // The environment overwrites its observations in Step; the replay needs both.
    const std::span<const float> observed = env.observations();
    std::copy(observed.begin(), observed.end(), observations_.begin());
    maddpg_->Act(observations_, distributions_);
    for (int i = 0; i < n; ++i) {
      const std::vector<uint8_t>& mask = maddpg_->agent(i).actor.output_mask();
      executed_[i] = Explore(config_.explore, sigma, distributions_.col(i), noise_rng_, stored_actions_.col(i),
                             mask.empty() ? nullptr : mask.data());
      // A NaN here would poison the replay buffer, and every checkpoint after it.
      if (!stored_actions_.col(i).allFinite() && metrics.divergence.empty()) {
        metrics.divergence = fmt::format("agent {} exploration's action ({} exploration)", i,
                                         ExplorationKindName(config_.explore.kind));
        metrics.divergence_in_exploration = true;
      }
    }
    if (!metrics.divergence.empty()) break;
    if (simplex) {
      // The weights explored are the weights executed and the action stored.
      env.StepAllocations(FloatsOf(stored_actions_));
    } else {
      env.Step(executed_);
    }
    replay_.Add(observations_, stored_actions_, env.rewards(), env.observations(), env.terminated());
    for (int i = 0; i < n; ++i) episode_returns_[i] += env.rewards()[i];
    ++env_steps_;
    if (env.done()) {
      double episode_return = 0;
      for (double& r : episode_returns_) {
        episode_return += r;
        r = 0;
      }
      return_sum += episode_return;
      ++metrics.episodes_ended;
      ++episodes_;
      env.ResetNext();
    }
  }
  metrics.env_steps = env_steps_;
  metrics.train_return = metrics.episodes_ended > 0 ? return_sum / metrics.episodes_ended
                                                    : std::numeric_limits<double>::quiet_NaN();
  metrics.rollout_seconds = SecondsSince(rollout_start);

  const auto update_start = std::chrono::steady_clock::now();
  metrics.agents.resize(n);
  for (int i = 0; i < n; ++i) {
    AgentUpdateStats& stats = metrics.agents[i];
    stats.critic_loss = stats.actor_loss = stats.regularizer_loss = 0;
    stats.mean_action.setZero(num_actions);
    stats.lambda = maddpg_->agent(i).spec.lambda;
  }
  int updates = 0;
  if (replay_.size() >= config_.algo.batch_size) {
    for (int u = 0; u < config_.train.updates_per_iteration && metrics.divergence.empty(); ++u) {
      replay_.Sample(config_.algo.batch_size, sample_rng_, &batch_);
      maddpg_->Update(batch_, update_stats_);
      for (const AgentUpdateStats& stats : update_stats_) {
        if (metrics.divergence.empty() && !stats.divergence.empty()) metrics.divergence = stats.divergence;
      }
      for (int i = 0; i < n; ++i) {
        metrics.agents[i].critic_loss += update_stats_[i].critic_loss;
        metrics.agents[i].actor_loss += update_stats_[i].actor_loss;
        metrics.agents[i].regularizer_loss += update_stats_[i].regularizer_loss;
        metrics.agents[i].mean_action += update_stats_[i].mean_action;
        metrics.agents[i].lambda = update_stats_[i].lambda;  // The iteration's last.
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
  if (auto_lambda_ && updates > 0 && metrics.divergence.empty() && iteration_ % config_.algo.dual.interval == 0) {
    StepAutoLambdas();
  }
  metrics.update_seconds = SecondsSince(update_start);

  if (metrics.divergence.empty() && config_.train.test_episodes > 0 &&
      (iteration_ % config_.train.test_interval == 0 || iteration_ == config_.train.iterations)) {
    metrics.test_return = TestReturn(config_.train.test_episodes);
  }
  return metrics;
}

double Trainer::TestReturn(int episodes) {
  MultiAgentEnv& env = *test_env_;
  const bool simplex = spec().action_kind == ActionKind::kSimplex;
  double total = 0;
  for (int e = 0; e < episodes; ++e) {
    env.ResetNext();
    while (!env.done()) {
      maddpg_->Act(env.observations(), distributions_);
      if (simplex) {
        // The deterministic policy's weights are the actor's distribution itself.
        env.StepAllocations(FloatsOf(distributions_));
      } else {
        for (int i = 0; i < config_.num_agents(); ++i) executed_[i] = Argmax(distributions_.col(i));
        env.Step(executed_);
      }
      for (float r : env.rewards()) total += r;
    }
  }
  return total / episodes;
}

TrainerStateView Trainer::ViewState() const {
  const Maddpg& maddpg = *maddpg_;
  TrainerStateView view;
  for (const nn::Mlp* network : maddpg.Networks()) view.networks.push_back({network->shape(), FloatsOf(network->parameters())});
  for (int i = 0; i < maddpg.num_agents(); ++i) {
    const MaddpgAgent& agent = maddpg.agent(i);
    for (const nn::Adam* adam : {&agent.actor_optimizer, &agent.critic_optimizer}) {
      view.optimizers.push_back({adam->step(), FloatsOf(adam->first_moment()), FloatsOf(adam->second_moment())});
    }
  }
  // The filled columns [0, size) of a column-major matrix are its first size * rows floats.
  const int size = replay_.size();
  auto filled = [size](const Eigen::MatrixXf& m) { return MatrixView{m.data(), m.rows(), size}; };
  view.replay = {replay_.capacity(),
                 size,
                 replay_.next_slot(),
                 filled(replay_.observations()),
                 filled(replay_.actions()),
                 filled(replay_.rewards()),
                 filled(replay_.next_observations()),
                 filled(replay_.next_arrived())};
  view.noise_rng = noise_rng_.state();
  view.sample_rng = sample_rng_.state();
  ByteWriter environments;
  env_->Save(environments);
  test_env_->Save(environments);
  view.env_kind = config_.env->kind();
  view.environments = std::move(environments.bytes());
  view.iteration = iteration_;
  view.env_steps = env_steps_;
  view.episodes = episodes_;
  view.episode_returns = episode_returns_;
  for (int i = 0; i < maddpg_->num_agents(); ++i) view.lambdas.push_back(maddpg_->agent(i).spec.lambda);
  return view;
}

void Trainer::CaptureState(TrainerState* state) const {
  const TrainerStateView view = ViewState();
  state->networks.resize(view.networks.size());
  for (size_t k = 0; k < view.networks.size(); ++k) {
    state->networks[k].shape = view.networks[k].shape;
    state->networks[k].parameters = VectorOf(view.networks[k].parameters);
  }
  state->optimizers.clear();
  for (const OptimizerStateView& adam : view.optimizers) {
    state->optimizers.push_back({adam.step, VectorOf(adam.first_moment), VectorOf(adam.second_moment)});
  }
  ReplayState& replay = state->replay;
  replay.capacity = view.replay.capacity;
  replay.size = view.replay.size;
  replay.next = view.replay.next;
  const std::array<Eigen::MatrixXf*, 5> into = {&replay.observations, &replay.actions, &replay.rewards,
                                                &replay.next_observations, &replay.next_arrived};
  const std::array<MatrixView, 5> from = view.replay.matrices();
  for (size_t k = 0; k < into.size(); ++k) {
    *into[k] = Eigen::Map<const Eigen::MatrixXf>(from[k].data, from[k].rows, from[k].cols);
  }
  state->noise_rng = view.noise_rng;
  state->sample_rng = view.sample_rng;
  state->env_kind = std::string(view.env_kind);
  state->environments = view.environments;
  state->environments_offset = 0;
  state->iteration = view.iteration;
  state->env_steps = view.env_steps;
  state->episodes = view.episodes;
  state->episode_returns.assign(view.episode_returns.begin(), view.episode_returns.end());
  state->lambdas = view.lambdas;
}

StatusOr<Trainer::CheckedParts> Trainer::CheckedState(const TrainerStateView& state, bool make_environments) const {
  const int n = config_.num_agents();
  const std::vector<nn::Mlp*> networks = maddpg_->Networks();
  const ReplayStateView& replay = state.replay;
  IMBUE_RETURN_IF_ERROR(CheckNetworksFit(state.networks, networks));
  if (state.optimizers.size() != 2 * static_cast<size_t>(n)) {
    return Status::Error(fmt::format("holds {} optimizers, the config describes {}", state.optimizers.size(), 2 * n));
  }
  for (size_t k = 0; k < state.optimizers.size(); ++k) {
    const OptimizerStateView& adam = state.optimizers[k];
    const auto size = static_cast<size_t>(networks[4 * (k / 2) + k % 2]->num_parameters());
    const std::string name = NetworkName(4 * (k / 2) + k % 2) + " optimizer";
    if (adam.first_moment.size() != size || adam.second_moment.size() != size) {
      return Status::Error(fmt::format("{} holds moments of {} and {} entries, its network has {} parameters", name,
                           adam.first_moment.size(), adam.second_moment.size(), size));
    }
    const auto count = static_cast<Eigen::Index>(size);
    if (adam.step < 0 || !AllFinite(adam.first_moment.data(), count) || !AllFinite(adam.second_moment.data(), count) ||
        std::any_of(adam.second_moment.begin(), adam.second_moment.end(), [](float v) { return v < 0; })) {
      return Status::Error(fmt::format("{} holds a negative step count, a non-finite moment or a negative second moment", name));
    }
    // Adam increments its step on every update: a count beyond what this run can make would overflow.
    const int64_t max_updates = static_cast<int64_t>(config_.train.iterations) * config_.train.updates_per_iteration;
    if (adam.step > max_updates) {
      return Status::Error(fmt::format("{} holds a step count of {}, more than the {} updates a run of this config makes", name,
                           adam.step, max_updates));
    }
  }
  if (replay.capacity != replay_.capacity() || replay.size < 0 || replay.size > replay.capacity || replay.next < 0 ||
      replay.next >= replay.capacity || (replay.size < replay.capacity && replay.next != replay.size)) {
    return Status::Error(fmt::format("replay buffer: capacity {}, size {}, next slot {} do not fit replay.capacity = {}",
                         replay.capacity, replay.size, replay.next, replay_.capacity()));
  }
  auto fits = [&](const MatrixView& m, const Eigen::MatrixXf& like) {
    return m.rows == like.rows() && m.cols == replay.size;
  };
  if (!fits(replay.observations, replay_.observations()) || !fits(replay.actions, replay_.actions()) ||
      !fits(replay.rewards, replay_.rewards()) || !fits(replay.next_observations, replay_.next_observations()) ||
      !fits(replay.next_arrived, replay_.next_arrived())) {
    return Status::Error(fmt::format("replay buffer: its matrices do not have the config's rows ({} agents) and {} columns", n,
                         replay.size));
  }
  for (const MatrixView& m : replay.matrices()) {
    if (!AllFinite(m.data, m.size())) {
      return Status::Error("replay buffer: holds a non-finite value");
    }
  }
  const int64_t capacity = replay_.capacity();
  const int64_t iterations = config_.train.iterations;
  const int64_t steps = config_.train.steps_per_iteration;
  if (state.iteration < 0 || state.iteration > iterations || state.env_steps != state.iteration * steps ||
      state.episodes < 0 || state.episodes > state.env_steps || replay.size != std::min(state.env_steps, capacity) ||
      replay.next != state.env_steps % capacity) {
    return Status::Error(fmt::format(
        "counters do not agree with the config: iteration {} (of {}), {} environment steps ({} per iteration), "
        "{} episodes, replay size {} and next slot {}",
        state.iteration, iterations, state.env_steps, steps, state.episodes, replay.size, replay.next));
  }
  if (state.episode_returns.size() != static_cast<size_t>(n) ||
      !std::all_of(state.episode_returns.begin(), state.episode_returns.end(), [](double r) { return std::isfinite(r); })) {
    return Status::Error(fmt::format("holds {} running episode returns (need {} finite values)", state.episode_returns.size(), n));
  }
  if (!state.lambdas.empty()) {
    // A fixed lambda is the config's; an automatic one within its bounds.
    bool fits = state.lambdas.size() == static_cast<size_t>(n);
    for (int i = 0; fits && i < n; ++i) {
      const AgentSpec& spec = config_.agents[i];
      const double lambda = state.lambdas[i];
      fits = spec.auto_lambda ? (lambda >= config_.algo.dual.min && lambda <= config_.algo.dual.max)
                              : lambda == spec.lambda;
    }
    if (!fits) {
      return Status::Error(fmt::format("holds {} agents' lambdas that do not fit the config's {} agents (a fixed lambda "
                                       "must be the config's, an automatic one within algo.lambda_min and _max)",
                                       state.lambdas.size(), n));
    }
  }
  const std::string kind(config_.env->kind());
  if (state.env_kind != kind) {
    return Status::Error(fmt::format("holds the state of a \"{}\" environment, the config trains on \"{}\"",
                                     state.env_kind, kind));
  }
  CheckedParts parts{nullptr, nullptr, noise_rng_, sample_rng_};
  if (make_environments) {
    // Loaded into fresh environments, so that a failure leaves the trainer's own untouched.
    parts.env = config_.env->Make();
    parts.test_env = config_.env->Make();
    ByteReader environments(state.environments, state.environments_offset, "section ENVS");
    IMBUE_RETURN_IF_ERROR(parts.env->Load(environments).Prefixed("training environment"));
    IMBUE_RETURN_IF_ERROR(parts.test_env->Load(environments).Prefixed("testing environment"));
    IMBUE_RETURN_IF_ERROR(environments.Finish().Prefixed("environments"));
  }
  if (!parts.noise.set_state(state.noise_rng) || !parts.sample.set_state(state.sample_rng)) {
    return Status::Error("an exploration or sampling generator's state is all zeros or holds a non-finite pending normal");
  }
  return parts;
}

Status Trainer::CheckState(const TrainerStateView& state) const {
  return CheckedState(state, /*make_environments=*/false).status();
}

Status Trainer::RestoreState(const TrainerState& state) {
  StatusOr<CheckedParts> checked = CheckedState(ViewOf(state), /*make_environments=*/true);
  if (!checked.ok()) return checked.status();
  const int n = config_.num_agents();
  std::vector<nn::Mlp*> networks = maddpg_->Networks();
  const ReplayState& replay = state.replay;
  // Everything checked: apply.
  for (size_t k = 0; k < networks.size(); ++k) networks[k]->parameters() = state.networks[k].parameters;
  for (int i = 0; i < n; ++i) {
    MaddpgAgent& agent = maddpg_->agent(i);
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
  env_ = std::move(checked->env);
  test_env_ = std::move(checked->test_env);
  noise_rng_ = checked->noise;
  sample_rng_ = checked->sample;
  iteration_ = static_cast<int>(state.iteration);
  env_steps_ = state.env_steps;
  episodes_ = state.episodes;
  episode_returns_ = state.episode_returns;
  for (size_t i = 0; i < state.lambdas.size(); ++i) maddpg_->agent(static_cast<int>(i)).spec.lambda = state.lambdas[i];
  return OkStatus();
}

}  // namespace imbue
