#pragma once
// Whole-training benchmarks: a preset trained for a fixed number of
// iterations, timed per phase, beside the bare matrix-product throughput that
// the same build and thread setting reach in the same process.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "imbue/config/config.h"
#include "imbue/core/status.h"

namespace imbue {

struct TrainingBenchmark {
  std::string name;
  int iterations = 0;
  int warmup_iterations = 0;
  // Medians over the timed iterations, in seconds.
  double seconds_per_iteration = 0;
  double rollout_seconds = 0;
  double update_seconds = 0;
  double env_steps_per_second = 0;     // Joint steps collected / rollout time.
  double update_flops_per_iteration = 0;  // Counted from the layer shapes.
  double update_gflops = 0;            // update_flops_per_iteration / update_seconds.
  double ceiling_gflops = 0;           // Bare W [w, w] x X [w, B] product, median.
  int ceiling_threads = 1;             // Eigen threads of that product: all the run may use.
  // Mean seconds per timed iteration: unlike the median it counts the
  // iterations that also run test episodes, which a whole run pays for.
  double mean_seconds_per_iteration = 0;
  double projected_run_seconds = 0;    // mean_seconds_per_iteration x the config's iterations.
  // One full checkpoint (capture, serialize, atomic write with fsync), median of 5.
  double checkpoint_bytes = 0;
  double checkpoint_seconds = 0;
  // What the config's train.checkpoint_interval adds to the run, as a fraction of its training time.
  double checkpoint_overhead = 0;
};

// Trains config for warmup + iterations iterations and measures the timed ones.
TrainingBenchmark BenchmarkTraining(const RunConfig& config, int iterations, int warmup_iterations);

// Median GFLOP/s of y = W x with W [width, width], x [width, batch], over
// repetitions of about 50 ms each, on the current matrix kernel and threads
// threads: Eigen's threads for Eigen's kernel, the batch split over a thread
// team for the blocked one.
double MeasureProductGflops(int width, int batch, int repetitions, int threads = 1);

std::string FormatTrainingBenchmarks(const std::vector<TrainingBenchmark>& results);

// How long until a run's agents are characterized (train.stop_when, train/stopping.h):
// whole runs, into scratch directories, seed by seed.
struct CharacterizedRun {
  uint64_t seed = 0;
  bool characterized = false;  // Within the budget, train.iterations.
  int64_t iterations = 0;      // Run: where the rule stopped it, or the budget.
  double wall_seconds = 0;     // The whole run: directory, training, checks, checkpoints, summary.
  double check_seconds = 0;    // Of which the stopping rule's checks.
};

struct TimeToCharacterized {
  std::string name;
  int budget = 0;  // train.iterations.
  std::vector<CharacterizedRun> runs;
};

// Trains config (whose train.stop_when must be "characterized") once for each
// of the seeds config.seed, config.seed + 1, ..., calling on_run (may be
// empty) after each.
StatusOr<TimeToCharacterized> BenchmarkTimeToCharacterized(
    const RunConfig& config, int seeds, const std::function<void(const CharacterizedRun&)>& on_run = {});

// One row per run, as on_run sees them.
std::string FormatCharacterizedRun(const std::string& name, const CharacterizedRun& run);
std::string CharacterizedRunHeader();
// Per preset: how many seeds were characterized, the median and range of their
// seconds and iterations, and the checks' share of the run time.
std::string FormatTimeToCharacterized(const std::vector<TimeToCharacterized>& results);

}  // namespace imbue
