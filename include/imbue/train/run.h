#pragma once
// A training run on disk. The run directory holds:
//   config.toml    the resolved config (reads back to the same run)
//   metrics.csv    one row per iteration (see MetricsHeader)
//   checkpoint.bin everything needed to continue (train/checkpoint.h), written
//                  every train.checkpoint_interval iterations and at the end
//   summary.json   what the run was and what it reached, once it is complete
//                  (at train.iterations, or where train.stop_when ended it)
//
// A run stopped at any moment (SIGKILL included) continues with
// ResumeRunDirectory from its last checkpoint and ends bit-identical to the
// same run never interrupted, but for the timing columns.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "imbue/algo/maddpg.h"
#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"
#include "imbue/core/status.h"
#include "imbue/train/checkpoint.h"
#include "imbue/train/stopping.h"
#include "imbue/train/trainer.h"

namespace imbue {

// Where a run stands after an iteration, for a caller's progress display.
struct RunProgress {
  int64_t iteration = 0;        // Completed, 1-based.
  int64_t iterations = 0;       // The run's total.
  int64_t session_start_iteration = 0;  // Where this session (a resume) began.
  int64_t session_start_steps = 0;
  double last_test_return = 0;  // NaN before the first test.
  // The stopping rule (train.stop_when): the last check in a few words
  // (stopping.h's BriefStopCheck; empty before the first), whether this
  // iteration ran one and it passed, and whether the run ends here because
  // the rule holds.
  std::string last_check;
  bool checked = false;
  bool check_passed = false;  // This iteration's check, where it ran one.
  bool stops_characterized = false;
};

struct TrainOptions {
  bool overwrite = false;   // Replace an existing run directory's files.
  // Called after every iteration (the library prints nothing): the CLI draws
  // its progress line here and reports its stop signals. Returning false stops
  // the run after this iteration, once a checkpoint is written
  // (TrainOutcome::stopped). May be empty.
  std::function<bool(const IterationMetrics&, const RunProgress&)> on_iteration;
};

// How a run that did not fail ended.
struct TrainOutcome {
  bool stopped = false;       // on_iteration asked to stop before the end.
  // The stopping rule ended the run, complete, at `iteration` (which may be
  // the budget's last): a resume of it trains nothing more.
  bool characterized = false;
  int64_t iteration = 0;      // Iterations completed (and checkpointed).
  int64_t resumed_from = 0;   // The checkpoint's iteration a resume started from.
  bool already_complete = false;  // A resume found nothing left to do.
  std::string checkpoint_path;
  // Set by a resume whose products compute on another kernel than the run's
  // earlier sessions (or whose checkpoint does not say which they used).
  std::string kernel_note;
};

// The CSV header of metrics.csv: per agent, a mean-probability column for
// each of the environment's actions, named after it.
// lambda_columns: each agent's lambda after the iteration, for runs with an
// automatic lambda (HasAutoLambda); other runs' metrics.csv keep their columns.
std::string MetricsHeader(const EnvSpec& spec, bool lambda_columns = false);
std::string MetricsRow(const IterationMetrics& metrics, bool lambda_columns = false);

// Trains config into run_dir. A config problem is caught before anything is
// written.
StatusOr<TrainOutcome> TrainToDirectory(const RunConfig& config, const std::string& run_dir,
                                        const TrainOptions& options = {});

// Continues the run in run_dir from its checkpoint with the config it was
// trained with (config.toml must still match it), or from the start if it was
// stopped before its first checkpoint. Nothing is written when the checkpoint
// or config is wrong: the Status names the file and the problem.
StatusOr<TrainOutcome> ResumeRunDirectory(const std::string& run_dir, const TrainOptions& options = {});

// A trained run read back: its config and its model, which computes with the
// run's own kernel and threads (train.matmul, train.threads). Checked as
// RestoreCheckedTrainer checks it.
struct LoadedRun {
  RunConfig config;
  std::unique_ptr<Maddpg> maddpg;
};
StatusOr<LoadedRun> LoadRunDirectory(const std::string& run_dir);

// Characterizes a run's policy on config's environment and priors: the
// model's (options.policy argmax or sample), or a baseline's (random,
// scripted), which needs no model (maddpg may then be null).
StatusOr<Characterization> EvaluateRun(const RunConfig& config, Maddpg* maddpg,
                                       const EvaluationOptions& options);

// The config a checkpoint's CONF section holds, as LoadRunDirectoryConfig reads
// a config.toml. Errors name checkpoint_path.
StatusOr<RunConfig> CheckpointConfig(const Checkpoint& checkpoint, const std::string& checkpoint_path);

// What every reader of a run checks before it trusts one, the same for resume,
// eval, plot and inspect: the checkpoint was trained with config (read from
// config_path, which the error names when they differ), its whole state fits
// that config (Trainer::RestoreState: networks, optimizer moments, replay,
// generators, environments), and its log fits its trainer. The trainer in that
// state.
StatusOr<std::unique_ptr<Trainer>> RestoreCheckedTrainer(const RunConfig& config, const std::string& config_path,
                                                         const Checkpoint& checkpoint,
                                                         const std::string& checkpoint_path);

// The config a run directory's config.toml describes, read as this binary
// reads it, with the defaults earlier binaries ran with for keys they lacked.
StatusOr<RunConfig> LoadRunDirectoryConfig(const std::string& run_dir);

}  // namespace imbue
