// Kernel benchmarks: environment steps, actor inference, critic and actor
// updates of both presets, replay sampling, and the bare matrix product of the
// update's shapes as the in-run ceiling. Each reports items/s or FLOP/s.
//
//   build/bench/imbue_benchmarks --benchmark_repetitions=5 --benchmark_report_aggregates_only=true

#include <benchmark/benchmark.h>

#include <memory>
#include <optional>
#include <span>
#include <string>

#include <Eigen/Core>
#include <fmt/format.h>

#include "imbue/algo/losses.h"
#include "imbue/algo/maddpg.h"
#include "imbue/config/config.h"
#include "imbue/env/grid/grid_navigation.h"
#include "imbue/env/vector_env.h"
#include "imbue/env/spread/spread.h"
#include "imbue/nn/matmul.h"
#include "imbue/nn/mlp.h"
#include "imbue/replay/replay_buffer.h"
#include "imbue/train/flops.h"

namespace imbue {
namespace {

constexpr int kBatch = 256;

// The compute settings of one benchmark: the matrix kernel its argument picks
// (0 Eigen's, 1 the blocked one, 2 the bf16 one on every product, 3 the bf16
// one on forward and input-gradient products only) with `threads` Eigen
// threads, applied with nn::ScopedCompute; nullopt, and the benchmark
// skipped, where the build lacks the kernel.
std::optional<nn::ComputeSettings> ComputeFor(benchmark::State& state, int64_t choice, int threads) {
  if (choice == 1 && !nn::BlockedMatmulAvailable()) {
    state.SkipWithError("this build has no blocked kernel (it needs AVX-512 and IMBUE_NATIVE=ON)");
    return std::nullopt;
  }
  if (choice >= 2 && !nn::Bf16MatmulAvailable()) {
    state.SkipWithError("this build has no bf16 kernel (it needs AVX512-BF16 and IMBUE_NATIVE=ON)");
    return std::nullopt;
  }
  if (choice >= 2) {
    const nn::ProductRoles roles = choice == 2 ? nn::kAllProductRoles
                                               : static_cast<nn::ProductRoles>(nn::ProductRole::kForward) |
                                                     static_cast<nn::ProductRoles>(nn::ProductRole::kInputGradient);
    return nn::ComputeSettings{nn::MatmulKernel::kBf16, threads, roles};
  }
  return nn::ComputeSettings{choice == 1 ? nn::MatmulKernel::kBlocked : nn::MatmulKernel::kEigen, threads};
}

const char* KernelLabel(int64_t choice) {
  static const char* const kLabels[] = {"eigen", "blocked", "bf16", "bf16 fwd+dx"};
  return kLabels[choice];
}

// Agent-steps per second on the 6x6 grid; episodes reset as they end.
void BM_EnvironmentStep(benchmark::State& state) {
  GridConfig config;
  config.num_agents = static_cast<int>(state.range(0));
  config.observation = ObservationMode::kFull;
  GridNavigation env(config);
  Rng rng(1);
  std::vector<int> actions(4096 * config.num_agents);
  for (int& a : actions) a = static_cast<int>(rng.UniformInt(kNumActions));
  size_t cursor = 0;
  for (auto _ : state) {
    env.Step(std::span<const int>(actions.data() + cursor, static_cast<size_t>(config.num_agents)));
    cursor = (cursor + config.num_agents) % actions.size();
    if (env.done()) env.ResetNext();
    benchmark::DoNotOptimize(env.observations().data());
  }
  state.SetItemsProcessed(state.iterations() * config.num_agents);
}
BENCHMARK(BM_EnvironmentStep)->Arg(1)->Arg(2)->Arg(8);

// The grid without its own batch: VectorEnv steps K GridNavigations one by
// one (the generic batch, env/env_batch.h), as every kind without one does.
class GenericGridDefinition final : public EnvDefinition {
 public:
  explicit GenericGridDefinition(std::shared_ptr<const EnvDefinition> grid) : grid_(std::move(grid)) {}
  std::string_view kind() const override { return grid_->kind(); }
  const EnvSpec& spec() const override { return grid_->spec(); }
  std::string ToToml() const override { return grid_->ToToml(); }
  std::unique_ptr<MultiAgentEnv> Make() const override { return grid_->Make(); }

 private:
  std::shared_ptr<const EnvDefinition> grid_;
};

// The same grid as K copies stepped by one VectorEnv::Step (what Python's
// batched interface calls once per step): args {agents, K}, agent-steps/s.
// BM_VectorEnvStep runs the grid's own batch, BM_VectorEnvStepGeneric the
// generic one.
void VectorEnvStep(benchmark::State& state, bool generic) {
  const int agents = static_cast<int>(state.range(0));
  const int copies = static_cast<int>(state.range(1));
  std::string table = "kind = \"grid\"\nobservation = \"full\"\n";
  const auto definition = ParseEnvTable(table, "bench", agents);
  if (!definition.ok()) {
    state.SkipWithError(definition.message().c_str());
    return;
  }
  const GenericGridDefinition fallback(*definition);
  VectorEnv envs(generic ? static_cast<const EnvDefinition&>(fallback) : **definition, copies);
  Rng rng(1);
  std::vector<int> actions(static_cast<size_t>(16) * copies * agents);
  for (int& a : actions) a = static_cast<int>(rng.UniformInt(kNumActions));
  const size_t per_step = static_cast<size_t>(copies) * agents;
  size_t cursor = 0;
  for (auto _ : state) {
    envs.Step(std::span<const int>(actions.data() + cursor, per_step));
    cursor = (cursor + per_step) % actions.size();
    benchmark::DoNotOptimize(envs.observations().data());
  }
  state.SetItemsProcessed(state.iterations() * copies * agents);
}
void BM_VectorEnvStep(benchmark::State& state) { VectorEnvStep(state, false); }
void BM_VectorEnvStepGeneric(benchmark::State& state) { VectorEnvStep(state, true); }
BENCHMARK(BM_VectorEnvStep)->ArgsProduct({{1, 2}, {1, 64, 256, 1024}});
BENCHMARK(BM_VectorEnvStepGeneric)->ArgsProduct({{1, 2}, {1, 64, 256, 1024}});

// Agent-steps per second of simple_spread (N agents and landmarks), through
// the interface the trainer uses; episodes reset every 25 steps.
void BM_SpreadStep(benchmark::State& state) {
  SpreadConfig config;
  config.num_agents = static_cast<int>(state.range(0));
  std::unique_ptr<MultiAgentEnv> env = std::make_unique<SpreadEnv>(config);
  Rng rng(1);
  std::vector<int> actions(4096 * config.num_agents);
  for (int& a : actions) a = static_cast<int>(rng.UniformInt(spread::kNumMoves));
  size_t cursor = 0;
  for (auto _ : state) {
    env->Step(std::span<const int>(actions.data() + cursor, static_cast<size_t>(config.num_agents)));
    cursor = (cursor + config.num_agents) % actions.size();
    if (env->done()) env->ResetNext();
    benchmark::DoNotOptimize(env->observations().data());
  }
  state.SetItemsProcessed(state.iterations() * config.num_agents);
}
BENCHMARK(BM_SpreadStep)->Arg(3)->Arg(6);

// Actor forward without cache at batch 1 (rollouts) and 256 (updates): args {batch, width}.
void BM_ActorInference(benchmark::State& state) {
  const int batch = static_cast<int>(state.range(0));
  const int width = static_cast<int>(state.range(1));
  Rng rng(1);
  nn::Mlp actor({8, width, 2, kNumActions, nn::OutputActivation::kSoftmax}, rng);
  Eigen::MatrixXf x = Eigen::MatrixXf::Random(8, batch), y, a, b;
  for (auto _ : state) {
    actor.Infer(x, y, a, b);
    benchmark::DoNotOptimize(y.data());
  }
  state.SetItemsProcessed(state.iterations() * batch);
  state.counters["FLOP/s"] = benchmark::Counter(
      static_cast<double>(ForwardFlops(actor.shape(), batch)) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ActorInference)->Args({1, 200})->Args({256, 200})->Args({1, 700})->Args({256, 700});

// One rollout step of an actor: args {width, kernel}, kernel 0 = the fp32
// matrix-vector path, 1 = the bf16 "act" role's packed copy (packed once,
// outside the loop, as a rollout packs once per update).
void BM_ActorStep(benchmark::State& state) {
  const int width = static_cast<int>(state.range(0));
  const bool bf16 = state.range(1) == 1;
  if (bf16 && !nn::Bf16MatmulAvailable()) {
    state.SkipWithError("this build has no bf16 kernel");
    return;
  }
  Rng rng(1);
  const nn::Mlp actor({40, width, 2, kNumActions, nn::OutputActivation::kSoftmax}, rng);
  const Eigen::MatrixXf x = Eigen::MatrixXf::Random(40, 1);
  Eigen::MatrixXf y, a, b;
  nn::Bf16Weights packed;
  if (bf16) actor.PackBf16(&packed);
  for (auto _ : state) {
    if (bf16) {
      actor.InferBf16(packed, x, y, a, b);
    } else {
      actor.Infer(x, y, a, b);
    }
    benchmark::DoNotOptimize(y.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ActorStep)->ArgsProduct({{200, 700}, {0, 1}});

// One critic step (TD loss forward/backward + Adam): args {agents, width}.
void BM_CriticUpdate(benchmark::State& state) {
  const int agents = static_cast<int>(state.range(0));
  const int width = static_cast<int>(state.range(1));
  Rng rng(1);
  const nn::MlpShape shape{agents * (8 + kNumActions), width, 2, 1, nn::OutputActivation::kIdentity};
  nn::Mlp critic(shape, rng);
  nn::Adam adam({1e-3}, critic.num_parameters());
  Eigen::MatrixXf x = Eigen::MatrixXf::Random(shape.input, kBatch), y = Eigen::MatrixXf::Random(1, kBatch);
  LossScratch<float> scratch;
  for (auto _ : state) {
    critic.ZeroGradients();
    benchmark::DoNotOptimize(CriticTdLoss(critic, x, y, scratch));
    adam.Step(critic.parameters(), critic.gradients());
  }
  state.counters["FLOP/s"] = benchmark::Counter(
      static_cast<double>(ForwardFlops(shape, kBatch) + BackwardFlops(shape, kBatch, true, false)) *
          state.iterations(),
      benchmark::Counter::kIsRate);
}
BENCHMARK(BM_CriticUpdate)->Args({1, 200})->Args({2, 700});

// One actor step through the critic (input-only backward) + Adam: args {agents, width}.
void BM_ActorUpdate(benchmark::State& state) {
  const int agents = static_cast<int>(state.range(0));
  const int width = static_cast<int>(state.range(1));
  Rng rng(1);
  const nn::MlpShape actor_shape{8, width, 2, kNumActions, nn::OutputActivation::kSoftmax};
  const nn::MlpShape critic_shape{agents * (8 + kNumActions), width, 2, 1, nn::OutputActivation::kIdentity};
  nn::Mlp actor(actor_shape, rng), critic(critic_shape, rng);
  nn::Adam adam({1e-3}, actor.num_parameters());
  Eigen::MatrixXf obs = Eigen::MatrixXf::Random(8, kBatch);
  Eigen::MatrixXf critic_input = Eigen::MatrixXf::Random(critic_shape.input, kBatch);
  Eigen::VectorXf prior(3);
  prior << 0.0f, 0.6f, 0.4f;
  LossScratch<float> scratch;
  for (auto _ : state) {
    actor.ZeroGradients();
    benchmark::DoNotOptimize(ActorLoss(actor, critic, obs, critic_input, agents * 8, RegularizerKind::kPerStateKl,
                                       prior, 2.0f, 1e-3f, scratch));
    adam.Step(actor.parameters(), actor.gradients());
  }
  const int64_t flops = ForwardFlops(actor_shape, kBatch) + BackwardFlops(actor_shape, kBatch, true, false) +
                        ForwardFlops(critic_shape, kBatch) + BackwardFlops(critic_shape, kBatch, false, true);
  state.counters["FLOP/s"] =
      benchmark::Counter(static_cast<double>(flops) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ActorUpdate)->Args({1, 200})->Args({2, 700});

// A whole MADDPG update (every agent's critic, actor and target steps): args {agents, width}.
void BM_MaddpgUpdate(benchmark::State& state) {
  const int agents = static_cast<int>(state.range(0));
  const int width = static_cast<int>(state.range(1));
  // Third argument: 0 one thread, 1 two agent threads, 2 the batch split over two threads.
  const int threading = static_cast<int>(state.range(2));
  // Fourth: the matrix kernel, 0 Eigen's products, 1 the blocked kernel. One
  // thread means one; the team's threads run whole products, none of Eigen's
  // inside them. The model applies its compute settings around every update,
  // on the calling thread and the team's.
  const std::optional<nn::ComputeSettings> compute = ComputeFor(state, state.range(3), 1);
  if (!compute) return;
  const nn::ScopedCompute scoped_compute(*compute);
  MaddpgConfig config;
  config.hidden_width = width;
  config.regularizer = RegularizerKind::kPerStateKl;
  config.compute = *compute;
  if (threading == 1) config.agent_threads = 2;
  if (threading == 2) config.batch_threads = 2;
  state.SetLabel(std::string(threading == 0 ? "1 thread" : threading == 1 ? "2 agent threads" : "2 batch threads") +
                 ", " + KernelLabel(state.range(3)));
  std::vector<AgentSpec> specs(agents, AgentSpec{{0.0, 0.6, 0.4}, 2.0});
  Maddpg maddpg(config, specs, 8, kNumActions, 1);
  ReplayBuffer replay(2048, agents, 8, kNumActions);
  Rng rng(2);
  Eigen::MatrixXf obs(8, agents), actions(kNumActions, agents);
  std::vector<float> rewards(agents, -1.0f);
  std::vector<uint8_t> arrived(agents, 0);
  for (int t = 0; t < 2048; ++t) {
    obs.setRandom();
    actions.setRandom();
    replay.Add(obs, actions, rewards.data(), obs, arrived.data());
  }
  ReplayBatch batch;
  replay.Sample(kBatch, rng, &batch);
  std::vector<AgentUpdateStats> stats;
  for (auto _ : state) maddpg.Update(batch, stats);
  state.counters["FLOP/s"] = benchmark::Counter(
      static_cast<double>(MaddpgUpdateFlops(maddpg, kBatch)) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_MaddpgUpdate)
    ->Args({1, 200, 0, 0})
    ->Args({1, 200, 0, 1})
    ->Args({1, 200, 2, 0})
    ->Args({1, 200, 2, 1})
    ->Args({2, 700, 0, 0})
    ->Args({2, 700, 0, 1})
    ->Args({2, 700, 1, 0})
    ->Args({2, 700, 1, 1})
    ->Args({2, 700, 2, 1})
    ->Args({1, 200, 0, 2})
    ->Args({1, 200, 0, 3})
    ->Args({1, 200, 2, 2})
    ->Args({2, 700, 0, 2})
    ->Args({2, 700, 0, 3})
    ->Args({2, 700, 1, 2})
    ->Args({2, 700, 2, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Sampling a batch of 256 joint transitions.
void BM_ReplaySample(benchmark::State& state) {
  const int agents = static_cast<int>(state.range(0));
  ReplayBuffer replay(2048, agents, 8, kNumActions);
  Eigen::MatrixXf obs = Eigen::MatrixXf::Random(8, agents), actions = Eigen::MatrixXf::Random(3, agents);
  std::vector<float> rewards(agents, -1.0f);
  std::vector<uint8_t> arrived(agents, 0);
  for (int t = 0; t < 2048; ++t) replay.Add(obs, actions, rewards.data(), obs, arrived.data());
  Rng rng(3);
  ReplayBatch batch;
  for (auto _ : state) {
    replay.Sample(kBatch, rng, &batch);
    benchmark::DoNotOptimize(batch.observations.data());
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_ReplaySample)->Arg(1)->Arg(2);

// The ceiling: the update's dominant product, W [w, w] x X [w, 256], with each
// matrix kernel (second argument: 0 Eigen's, 1 the blocked one, 2 bf16), and the two
// other products a backward pass runs (third: 0 W X, 1 W^T dY, 2 dY X^T into
// a [w, w] gradient).
void BM_MatrixProduct(benchmark::State& state) {
  const int width = static_cast<int>(state.range(0));
  // Eigen's products keep the thread count they had (OpenMP's default unless
  // OMP_NUM_THREADS says otherwise), as before the settings were per thread.
  const std::optional<nn::ComputeSettings> compute = ComputeFor(state, state.range(1), Eigen::nbThreads());
  if (!compute) return;
  const nn::ScopedCompute scoped_compute(*compute);
  const int form = static_cast<int>(state.range(2));
  Eigen::MatrixXf w = Eigen::MatrixXf::Random(width, width), x = Eigen::MatrixXf::Random(width, kBatch);
  Eigen::MatrixXf y(width, kBatch), gradient = Eigen::MatrixXf::Zero(width, width);
  static const char* const kForms[] = {"W X", "W^T dY", "dY X^T"};
  state.SetLabel(fmt::format("{}, {}", kForms[form], KernelLabel(state.range(1))));
  for (auto _ : state) {
    if (form == 0) nn::Multiply(w, nn::Op::kPlain, x, nn::Op::kPlain, y, false, nn::ProductRole::kForward);
    if (form == 1) nn::Multiply(w, nn::Op::kTransposed, x, nn::Op::kPlain, y, false, nn::ProductRole::kInputGradient);
    if (form == 2) {
      nn::Multiply(y, nn::Op::kPlain, x, nn::Op::kTransposed, gradient, true, nn::ProductRole::kWeightGradient);
    }
    benchmark::DoNotOptimize(y.data());
    benchmark::DoNotOptimize(gradient.data());
  }
  state.counters["FLOP/s"] = benchmark::Counter(2.0 * width * width * kBatch * state.iterations(),
                                                benchmark::Counter::kIsRate);
}
BENCHMARK(BM_MatrixProduct)->ArgsProduct({{200, 700}, {0, 1, 2}, {0, 1, 2}});

}  // namespace
}  // namespace imbue

BENCHMARK_MAIN();
