#pragma once
// `imbue sweep` and `imbue report`: the command line's side of sweeps
// (imbue/sweep/sweep.h), on one machine or on many under mpirun.
#include <functional>
#include <string>
#include <vector>

namespace imbue::cli {

struct SweepArgs {
  std::string sweep_path;
  std::string out;
  std::vector<std::string> sets;
  int jobs = 1;
  bool oversubscribe = false;
  bool list = false;
  int index = -1;  // --index: run this point only (a Slurm array task's).
  bool quiet = false;
  // --rerun-changed: a point holding a run of other settings than the sweep's
  // is trained again from its start instead of refusing the sweep.
  bool rerun_changed = false;
};

// Exit codes: 0 no point failed (every point finished, or another process is
// running it), 1 some failed (each recorded, the rest ran), 2 bad input
// (the sweep file, or a point holding a run of other settings), 128 + signal
// when stopped.
int RunSweepCommand(const SweepArgs& args, const std::function<bool()>& should_stop);

struct ReportArgs {
  std::string sweep_dir;
  std::string out;  // Default SWEEP_DIR/report.
  bool no_figures = false;
};

// plot_script: python/imbue_plot.py as `imbue plot` finds it; the report's
// figure script lies beside it.
int RunReportCommand(const ReportArgs& args, const std::string& plot_script);

}  // namespace imbue::cli
