// No heap allocation inside a training iteration once training has started.
//
// This executable interposes the C allocator (malloc, calloc, realloc and the
// aligned variants that Eigen and libstdc++ reach) and counts calls while a
// flag is up; it is its own binary so the interposition touches no other test,
// and sanitizer builds, which interpose the allocator themselves, skip it.

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "imbue/config/config.h"
#include "imbue/env/grid/grid_config.h"
#include "imbue/env/vector_env.h"
#include "imbue/nn/matmul.h"
#include "imbue/train/trainer.h"

extern "C" {
void* __libc_malloc(size_t size);
void* __libc_calloc(size_t count, size_t size);
void* __libc_realloc(void* pointer, size_t size);
void* __libc_memalign(size_t alignment, size_t size);
}

namespace {
std::atomic<bool> counting{false};
std::atomic<long> allocations{0};
void Count() {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

extern "C" {
void* malloc(size_t size) {
  Count();
  return __libc_malloc(size);
}
void* calloc(size_t count, size_t size) {
  Count();
  return __libc_calloc(count, size);
}
void* realloc(void* pointer, size_t size) {
  Count();
  return __libc_realloc(pointer, size);
}
void* memalign(size_t alignment, size_t size) {
  Count();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(size_t alignment, size_t size) {
  Count();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, size_t alignment, size_t size) {
  Count();
  *out = __libc_memalign(alignment, size);
  return *out == nullptr ? 12 /* ENOMEM */ : 0;
}
}

namespace imbue {
namespace {

long AllocationsDuring(Trainer& trainer, int iterations) {
  allocations = 0;
  counting = true;
  for (int it = 0; it < iterations; ++it) trainer.RunIteration();
  counting = false;
  return allocations.load();
}

RunConfig Preset(const std::string& name, std::vector<ConfigOverride> overrides) {
  overrides.push_back({"train.iterations", "40"});
  StatusOr<RunConfig> loaded = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/" + name + ".toml", overrides);
  EXPECT_TRUE(loaded.ok()) << loaded.message();
  return *loaded;
}

TEST(Allocation, CounterSeesAllocations) {
  allocations = 0;
  counting = true;
  void* p = std::malloc(64);
  Eigen::MatrixXf m(50, 50);
  counting = false;
  std::free(p);
  EXPECT_GE(allocations.load(), 2);
}

// Each preset's shapes and every regularizer kind, with tests of the testing
// return inside the counted iterations (test_interval 1), on each matrix
// kernel the build has ("auto" is the blocked one where it is built).
TEST(Allocation, NoHeapAllocationInsideAnIteration) {
  for (const std::string matmul : {"auto", "eigen"}) {
    for (const std::string regularizer : {"batch_mean_l2", "per_state_l2", "per_state_kl", "entropy", "masking"}) {
      for (const std::string preset : {"paper-single", "paper-dual"}) {
        Trainer trainer(Preset(preset, {{"algo.regularizer", regularizer},
                                        {"algo.hidden_width", "64"},
                                        {"train.test_interval", "1"},
                                        {"train.matmul", "\"" + matmul + "\""}}));
        // Warm-up: the first iterations size every buffer and fill the replay.
        AllocationsDuring(trainer, 12);
        EXPECT_EQ(AllocationsDuring(trainer, 20), 0) << preset << ", " << regularizer << ", " << matmul;
      }
    }
  }
}

// The bf16 kernel packs both operands into per-thread buffers sized at
// first use: none after the warm-up, alone, with the batch split, and with
// agents side by side, at a width that crosses its depth blocks.
TEST(Allocation, NoHeapAllocationOnTheBf16Kernel) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  // {batch threads, agent threads}
  const std::vector<std::pair<std::string, std::string>> threading = {{"1", "1"}, {"2", "1"}, {"1", "2"}};
  for (const auto& [batch_threads, agent_threads] : threading) {
    for (const std::string preset : {"paper-single", "paper-dual"}) {
      if (agent_threads == "2" && preset == "paper-single") continue;
      Trainer trainer(Preset(preset, {{"algo.hidden_width", "600"},
                                      {"train.steps_per_iteration", "32"},
                                      {"train.test_interval", "1"},
                                      {"train.matmul", "\"bf16\""},
                                      {"train.batch_threads", batch_threads},
                                      {"train.agent_threads", agent_threads}}));
      AllocationsDuring(trainer, 10);
      EXPECT_EQ(AllocationsDuring(trainer, 6), 0)
          << preset << ", " << batch_threads << " batch threads, " << agent_threads << " agent threads";
    }
  }
}

// The preset's own width: 700 rows take the blocked kernel's streaming
// matrix-vector path in the rollout, which keeps its sums in a buffer.
TEST(Allocation, NoHeapAllocationAtTheDualPresetsWidth) {
  Trainer trainer(Preset("paper-dual", {{"train.steps_per_iteration", "64"}, {"algo.batch_size", "64"}}));
  AllocationsDuring(trainer, 6);
  EXPECT_EQ(AllocationsDuring(trainer, 4), 0);
}

TEST(Allocation, NoHeapAllocationWithTheBatchSplit) {
  for (const std::string regularizer : {"batch_mean_l2", "per_state_kl"}) {
    for (const std::string threads : {"2", "3"}) {
      Trainer trainer(Preset("paper-single", {{"algo.hidden_width", "64"},
                                              {"algo.regularizer", regularizer},
                                              {"train.batch_threads", threads}}));
      AllocationsDuring(trainer, 12);
      EXPECT_EQ(AllocationsDuring(trainer, 20), 0) << threads << " batch threads, " << regularizer;
    }
  }
}

TEST(Allocation, NoHeapAllocationWithAgentsInParallel) {
  Trainer trainer(Preset("paper-dual", {{"algo.hidden_width", "64"}, {"train.agent_threads", "2"}}));
  AllocationsDuring(trainer, 12);
  EXPECT_EQ(AllocationsDuring(trainer, 20), 0);
}

// The grid's batch steps, ends and restarts its copies' episodes in the
// arrays it made at construction.
TEST(Allocation, NoHeapAllocationInAVectorEnvStep) {
  for (int agents : {1, 2}) {
    GridConfig config;
    config.num_agents = agents;
    config.observation = ObservationMode::kFull;
    VectorEnv envs(GridDefinition(config), 256);
    std::vector<int> actions(static_cast<size_t>(256) * agents);
    Rng rng(3);
    for (int& a : actions) a = static_cast<int>(rng.UniformInt(kNumActions));
    envs.Step(actions);
    int ended = 0;
    allocations = 0;
    counting = true;
    for (int step = 0; step < 200; ++step) {
      envs.Step(actions);
      for (uint8_t done : envs.done()) ended += done;
    }
    counting = false;
    EXPECT_EQ(allocations.load(), 0) << agents << " agents";
    EXPECT_GT(ended, 0);
  }
}

}  // namespace
}  // namespace imbue
