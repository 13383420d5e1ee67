// VectorEnv against K independent environments, step by step: the grid's own
// batch (copies side by side, env/grid/grid_batch.h) and the generic batch
// (K environments from Make()) both give exactly what K GridNavigations given
// VectorEnvSeeds' seeds and the same actions give, reset whenever done.

#include "imbue/env/vector_env.h"

#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "imbue/core/rng.h"
#include "imbue/env/grid/grid_config.h"
#include "imbue/env/grid/grid_navigation.h"
#include "imbue/io/coding.h"

namespace imbue {
namespace {

// The grid without its batch: VectorEnv falls back on the generic one.
class GenericGridDefinition final : public EnvDefinition {
 public:
  explicit GenericGridDefinition(const GridConfig& config) : grid_(config) {}
  std::string_view kind() const override { return "grid"; }
  const EnvSpec& spec() const override { return grid_.spec(); }
  std::string ToToml() const override { return grid_.ToToml(); }
  std::unique_ptr<MultiAgentEnv> Make() const override { return grid_.Make(); }

 private:
  GridDefinition grid_;
};

std::string SaveBytes(const MultiAgentEnv& env) {
  ByteWriter out;
  env.Save(out);
  return out.bytes();
}

template <class T>
std::vector<T> Slice(std::span<const T> block, size_t k, size_t width) {
  return std::vector<T>(block.begin() + k * width, block.begin() + (k + 1) * width);
}

template <class T>
std::vector<T> Vec(std::span<const T> s) {
  return std::vector<T>(s.begin(), s.end());
}

struct Ended {
  int arrived = 0;
  int truncated = 0;
};

// Steps venv and K single environments with the same random actions for
// `steps` steps, checking every block and every copy's view after each.
// Adds the episodes that ended to *ended.
void CheckAgainstSingles(VectorEnv& venv, const GridConfig& config, uint64_t seed, int steps, uint64_t action_seed,
                         Ended* ended) {
  const int copies = venv.num_envs();
  const size_t n = static_cast<size_t>(config.num_agents);
  const size_t size = n * static_cast<size_t>(ObservationSize(config.observation));
  std::vector<std::unique_ptr<GridNavigation>> singles;
  const std::vector<uint64_t> seeds = VectorEnvSeeds(seed, copies);
  for (int k = 0; k < copies; ++k) {
    singles.push_back(std::make_unique<GridNavigation>(config));
    singles.back()->Reset(seeds[k]);
  }
  venv.Reset(seed);
  for (int k = 0; k < copies; ++k) {
    EXPECT_EQ(Slice(venv.observations(), k, size), Vec(singles[k]->observations())) << "copy " << k << " at reset";
    EXPECT_EQ(SaveBytes(venv.env(k)), SaveBytes(*singles[k])) << "copy " << k << " at reset";
  }
  Rng rng(action_seed);
  std::vector<int> actions(static_cast<size_t>(copies) * n);
  for (int step = 0; step < steps; ++step) {
    for (int& a : actions) a = static_cast<int>(rng.UniformInt(kNumActions));
    venv.Step(actions);
    for (int k = 0; k < copies; ++k) {
      GridNavigation& env = *singles[k];
      env.Step(std::span<const int>(actions).subspan(k * n, n));
      const std::string where = fmt::format("copy {}, step {}", k, step);
      ASSERT_EQ(Slice(venv.rewards(), k, n), Vec(env.rewards())) << where;
      ASSERT_EQ(Slice(venv.terminated(), k, n), Vec(env.terminated())) << where;
      ASSERT_EQ(venv.truncated()[k], env.truncated() && !env.all_terminated()) << where;
      ASSERT_EQ(venv.done()[k], env.done()) << where;
      if (env.done()) {
        ended->arrived += env.all_terminated();
        ended->truncated += !env.all_terminated();
        ASSERT_EQ(Slice(venv.final_observations(), k, size), Vec(env.observations())) << where;
        env.ResetNext();
      }
      ASSERT_EQ(Slice(venv.observations(), k, size), Vec(env.observations())) << where;
      ASSERT_EQ(venv.episode_steps()[k], env.step_count()) << where;
      // The copy seen as an environment: what the single one shows.
      const MultiAgentEnv& view = venv.env(k);
      ASSERT_EQ(Vec(view.observations()), Vec(env.observations())) << where;
      ASSERT_EQ(Vec(view.rewards()), Vec(env.rewards())) << where;
      ASSERT_EQ(Vec(view.terminated()), Vec(env.terminated())) << where;
      ASSERT_EQ(Vec(view.succeeded()), Vec(env.succeeded())) << where;
      ASSERT_EQ(view.truncated(), env.truncated()) << where;
      ASSERT_EQ(view.step_count(), env.step_count()) << where;
      if (step % 97 == 0) {
        ASSERT_EQ(SaveBytes(view), SaveBytes(env)) << where;
      }
    }
  }
  for (int k = 0; k < copies; ++k) EXPECT_EQ(SaveBytes(venv.env(k)), SaveBytes(*singles[k])) << "copy " << k;
}

struct Grid {
  int width, height, max_steps;
};

// Every observation mode and reward, 1 to 3 agents, on the paper's 6x6 grid
// and on a 3x3 one with a short horizon (many arrivals and truncations).
TEST(VectorEnv, GridBatchEqualsIndependentGridsStepByStep) {
  for (const Grid grid : {Grid{6, 6, 50}, Grid{3, 3, 9}}) {
    for (int agents : {1, 2, 3}) {
      for (ObservationMode mode : {ObservationMode::kDisplacement, ObservationMode::kHeading, ObservationMode::kFull}) {
        for (RewardKind reward : {RewardKind::kDistance, RewardKind::kStep}) {
          GridConfig config;
          config.width = grid.width;
          config.height = grid.height;
          config.start = {grid.width / 2, 0};
          config.max_steps = grid.max_steps;
          config.num_agents = agents;
          config.observation = mode;
          config.reward = reward;
          const std::string what = fmt::format("{}x{}, {} agents, {}, {}", grid.width, grid.height, agents,
                                               ObservationModeName(mode), RewardKindName(reward));
          SCOPED_TRACE(what);
          const GridDefinition fast(config);
          const GenericGridDefinition generic(config);
          VectorEnv fast_envs(fast, 7);
          VectorEnv generic_envs(generic, 7);
          // The grid's batch is the one running; the fallback runs GridNavigations.
          EXPECT_EQ(dynamic_cast<const GridNavigation*>(&fast_envs.env(0)), nullptr);
          EXPECT_NE(dynamic_cast<const GridNavigation*>(&generic_envs.env(0)), nullptr);
          for (VectorEnv* venv : {&fast_envs, &generic_envs}) {
            Ended ended;
            CheckAgainstSingles(*venv, config, 11, 1500, 5, &ended);
            if (HasFatalFailure()) return;
            // Reset again mid-stream: the same seeds start the same copies.
            CheckAgainstSingles(*venv, config, 12, 500, 6, &ended);
            if (HasFatalFailure()) return;
            EXPECT_GE(ended.arrived, 20);
            EXPECT_GE(ended.truncated, 20);
          }
        }
      }
    }
  }
}

TEST(VectorEnv, GridBatchOfOneCopyAndOfManyCopies) {
  GridConfig config;
  config.num_agents = 2;
  config.observation = ObservationMode::kFull;
  const GridDefinition fast(config);
  for (int copies : {1, 1000}) {
    VectorEnv venv(fast, copies);
    Ended ended;
    CheckAgainstSingles(venv, config, 3, copies == 1 ? 3000 : 120, 4, &ended);
    if (HasFatalFailure()) return;
    EXPECT_GT(ended.arrived, 0);
    EXPECT_GT(ended.truncated, 0);
  }
}

// A bad action anywhere leaves every copy as it was, on either batch.
TEST(VectorEnv, BadActionsMoveNoCopy) {
  GridConfig config;
  config.num_agents = 2;
  config.observation = ObservationMode::kHeading;
  const GridDefinition fast(config);
  const GenericGridDefinition generic(config);
  for (const EnvDefinition* definition : {static_cast<const EnvDefinition*>(&fast),
                                          static_cast<const EnvDefinition*>(&generic)}) {
    VectorEnv venv(*definition, 3);
    venv.Reset(2);
    std::vector<int> actions(6, 1);
    venv.Step(actions);
    const std::vector<float> observations = Vec(venv.observations());
    const std::vector<float> rewards = Vec(venv.rewards());
    const std::vector<int> steps = Vec(venv.episode_steps());
    const std::string state = SaveBytes(venv.env(2));
    actions[5] = 7;
    try {
      venv.Step(actions);
      ADD_FAILURE() << "no exception";
    } catch (const std::out_of_range& e) {
      EXPECT_STREQ(e.what(), "vector environment: copy 2's agent 1 has action 7, not in 0..2");
    }
    actions[5] = -1;
    EXPECT_THROW(venv.Step(actions), std::out_of_range);
    try {
      venv.Step(std::span<const int>(actions).first(5));
      ADD_FAILURE() << "no exception";
    } catch (const std::invalid_argument& e) {
      EXPECT_STREQ(e.what(), "vector environment: Step takes 6 actions (3 copies x 2 agents), got 5");
    }
    EXPECT_EQ(Vec(venv.observations()), observations);
    EXPECT_EQ(Vec(venv.rewards()), rewards);
    EXPECT_EQ(Vec(venv.episode_steps()), steps);
    EXPECT_EQ(SaveBytes(venv.env(2)), state);
  }
}

TEST(VectorEnv, ACopysViewRefusesToMove) {
  const GridDefinition fast(GridConfig{});
  VectorEnv venv(fast, 2);
  MultiAgentEnv& view = const_cast<MultiAgentEnv&>(venv.env(1));
  EXPECT_THROW(view.ResetNext(), std::logic_error);
  EXPECT_THROW(view.Reset(1), std::logic_error);
  const int action = 1;
  EXPECT_THROW(view.Step(std::span<const int>(&action, 1)), std::logic_error);
}

}  // namespace
}  // namespace imbue
