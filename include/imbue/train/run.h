#pragma once
// A training run on disk. The run directory holds:
//   config.toml    the resolved config (reads back to the same run)
//   metrics.csv    one row per iteration (see MetricsHeader)
//   checkpoint.bin everything needed to continue (io/checkpoint.h), written
//                  every train.checkpoint_interval iterations and at the end
//   summary.json   what the run was and what it reached, once it is complete
//
// A run stopped at any moment (SIGKILL included) continues with
// ResumeRunDirectory from its last checkpoint and ends bit-identical to the
// same run never interrupted, but for the timing columns.

#include <csignal>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "imbue/algo/maddpg.h"
#include "imbue/config/config.h"
#include "imbue/train/trainer.h"

namespace imbue {

struct TrainOptions {
  bool progress = true;     // A live progress line on stderr.
  bool overwrite = false;   // Replace an existing run directory's files.
  // Polled after every iteration: once it holds a signal number, the run writes
  // a checkpoint and stops (TrainOutcome::stop_signal). A signal handler sets it.
  const volatile std::sig_atomic_t* stop_signal = nullptr;
};

// How a run that did not fail ended.
struct TrainOutcome {
  int stop_signal = 0;        // Nonzero when stopped early by TrainOptions::stop_signal.
  int64_t iteration = 0;      // Iterations completed (and checkpointed).
  int64_t resumed_from = 0;   // The checkpoint's iteration a resume started from.
  bool already_complete = false;  // A resume found nothing left to do.
};

// The CSV header of metrics.csv for n agents.
std::string MetricsHeader(int num_agents);
std::string MetricsRow(const IterationMetrics& metrics);

// Trains config into run_dir. Returns false with *error on failure; a config
// problem is caught before anything is written.
bool TrainToDirectory(const RunConfig& config, const std::string& run_dir, const TrainOptions& options,
                      std::string* error, TrainOutcome* outcome = nullptr);

// Continues the run in run_dir from its checkpoint with the config it was
// trained with (config.toml must still match it), or from the start if it was
// stopped before its first checkpoint. Nothing is written when the checkpoint
// or config is wrong: *error names the file and the problem.
bool ResumeRunDirectory(const std::string& run_dir, const TrainOptions& options, std::string* error,
                        TrainOutcome* outcome = nullptr);

// A trained run read back: its config and its model.
struct LoadedRun {
  RunConfig config;
  std::unique_ptr<Maddpg> maddpg;
};
std::optional<LoadedRun> LoadRunDirectory(const std::string& run_dir, std::string* error);

}  // namespace imbue
