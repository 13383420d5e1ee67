// The divergence guard: a non-finite loss, gradient or parameter stops training
// with a message naming it, and nothing after it is written.

#include <filesystem>
#include <limits>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "imbue/algo/exploration.h"
#include "imbue/config/config.h"
#include "imbue/nn/adam.h"
#include "imbue/train/run.h"
#include "imbue/train/trainer.h"
#include "test_util.h"

namespace imbue {
namespace {

using imbue::testing::TempDir;

RunConfig SingleAgent(std::vector<ConfigOverride> overrides) {
  overrides.push_back({"algo.hidden_width", "16"});
  StatusOr<RunConfig> loaded = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/paper-single.toml", overrides);
  EXPECT_TRUE(loaded.ok()) << loaded.message();
  return *loaded;
}

TEST(DivergenceGuard, NamesTheAgentWhenAParameterTurnsNaN) {
  Trainer trainer(SingleAgent({}));
  for (int it = 0; it < 3; ++it) EXPECT_TRUE(trainer.RunIteration().divergence.empty());
  trainer.maddpg().agent(0).critic.parameters()(0) = std::numeric_limits<float>::quiet_NaN();
  const IterationMetrics& m = trainer.RunIteration();
  EXPECT_NE(m.divergence.find("agent 0 critic"), std::string::npos) << m.divergence;
}

TEST(DivergenceGuard, ADivergingRunStopsNamingIterationAndNetworkAndWritesNoModel) {
  TempDir dir;
  const std::string run_dir = dir / "run";
  TrainOptions options;
  const RunConfig config = SingleAgent({{"algo.actor_lr", "1e3"}, {"algo.critic_lr", "1e3"},
                                        {"algo.hidden_width", "200"}, {"train.iterations", "50"}});
  const StatusOr<TrainOutcome> trained = TrainToDirectory(config, run_dir, options);
  EXPECT_FALSE(trained.ok());
  const std::string error = trained.message();
  EXPECT_NE(error.find("diverged at iteration"), std::string::npos) << error;
  EXPECT_NE(error.find("agent 0"), std::string::npos) << error;
  EXPECT_NE(error.find("checkpoint"), std::string::npos) << error;
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(run_dir) / "checkpoint.bin"));
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(run_dir) / "summary.json"));
}

// A non-finite action from the exploration (a temperature the config check
// would refuse, set behind its back) is a divergence named as the exploration's,
// not the critic's, before it reaches the replay buffer: the checkpoint before
// it stays one the binary loads.
TEST(DivergenceGuard, NamesTheExplorationWhenItsActionsAreNotFinite) {
  RunConfig config = SingleAgent({{"explore.kind", "gumbel"}, {"train.iterations", "4"}});
  config.explore.temperature = 1e-300;
  Trainer trainer(config);
  const IterationMetrics& m = trainer.RunIteration();
  EXPECT_NE(m.divergence.find("agent 0 exploration"), std::string::npos) << m.divergence;
  EXPECT_TRUE(m.divergence_in_exploration);
  TrainerState state;
  trainer.CaptureState(&state);
  EXPECT_EQ(state.replay.size, 0);
  EXPECT_EQ(state.env_steps, 0);

  TempDir dir;
  const StatusOr<TrainOutcome> trained = TrainToDirectory(config, dir / "run", TrainOptions{});
  ASSERT_FALSE(trained.ok());
  EXPECT_NE(trained.message().find("exploration"), std::string::npos) << trained.message();
  EXPECT_NE(trained.message().find("explore.temperature"), std::string::npos) << trained.message();
  EXPECT_EQ(trained.message().find("learning rates"), std::string::npos) << trained.message();
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(dir / "run") / "checkpoint.bin"));
}

TEST(DivergenceGuard, RaisesNoFalseAlarmOnAHealthyClippedRun) {
  const RunConfig config = SingleAgent({{"algo.actor_lr", "1e-3"}, {"algo.critic_lr", "1e-3"},
                                        {"algo.gradient_clip", "1.0"}, {"train.iterations", "20"}});
  Trainer trainer(config);
  for (int it = 0; it < config.train.iterations; ++it) EXPECT_TRUE(trainer.RunIteration().divergence.empty());
}

TEST(GradientClip, CapsTheNormAndLeavesShortGradientsAlone) {
  nn::Vector<double> g(2);
  g << 3.0, 4.0;  // Norm 5.
  nn::ClipGradientNorm(g, 1.0);
  EXPECT_NEAR(g.norm(), 1.0, 1e-12);
  EXPECT_NEAR(g(0) / g(1), 0.75, 1e-12);  // Direction kept.
  nn::Vector<double> h(2);
  h << 0.3, 0.4;
  nn::ClipGradientNorm(h, 1.0);
  EXPECT_EQ(h(0), 0.3);
  nn::ClipGradientNorm(g, 0.0);  // Disabled.
  EXPECT_NEAR(g.norm(), 1.0, 1e-12);
}

// No checkpoint is ever written that the binary then refuses: configs at the
// edges of what the reader accepts (the coldest Gumbel temperature, the
// smallest KL floor, learning rates and reward scales that blow the networks
// up) train with a checkpoint every iteration, and whatever checkpoint each
// leaves, however the run ended, loads for eval and resumes to an end or a
// named divergence, never a refusal to read.
TEST(DivergenceGuard, EveryCheckpointWrittenReadsBack) {
  const std::vector<std::vector<ConfigOverride>> edges = {
      {{"explore.kind", "\"gumbel\""}, {"explore.temperature", fmt::format("{:.17g}", MinGumbelTemperature() * 1.01)}},
      {{"algo.regularizer", "\"per_state_kl\""}, {"algo.kl_floor", "1e-37"}},
      {{"algo.actor_lr", "1e6"}, {"algo.critic_lr", "1e6"}},
      {{"algo.reward_scale", "1e6"}, {"algo.critic_lr", "10"}},
      {{"explore.kind", "\"gaussian\""}, {"explore.sigma_start", "100"}, {"explore.sigma_end", "100"}},
  };
  TempDir dir;
  int index = 0;
  for (std::vector<ConfigOverride> edge : edges) {
    edge.insert(edge.end(), {{"train.iterations", "6"}, {"train.checkpoint_interval", "1"}});
    const RunConfig config = SingleAgent(edge);
    const std::string run_dir = dir / ("run" + std::to_string(index++));
    SCOPED_TRACE(RunConfigToToml(config));
    const StatusOr<TrainOutcome> trained = TrainToDirectory(config, run_dir, TrainOptions{});
    if (!trained.ok()) EXPECT_NE(trained.message().find("diverged"), std::string::npos) << trained.message();
    if (!std::filesystem::exists(std::filesystem::path(run_dir) / "checkpoint.bin")) continue;
    const StatusOr<LoadedRun> loaded = LoadRunDirectory(run_dir);
    EXPECT_TRUE(loaded.ok()) << loaded.message();
    const StatusOr<TrainOutcome> resumed = ResumeRunDirectory(run_dir, TrainOptions{});
    if (!resumed.ok()) EXPECT_NE(resumed.message().find("diverged"), std::string::npos) << resumed.message();
  }
}

}  // namespace
}  // namespace imbue
