#pragma once
// The imbue binary's commands, one file each (train_command.cc, ...): each
// adds its subcommand and options to the app, and runs when it is the one
// parsed. main.cc holds the table of them. Exit codes: 0 success, 1 the
// command's own "no" (a point failed, an agent not certified), 2 bad input,
// 128 + N stopped by signal N.
#include <cstdint>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace imbue::cli {

// imbue train CONFIG [--set K=V]... [--out RUN_DIR] | imbue train --resume RUN_DIR
struct TrainArgs {
  std::string config_path;
  std::string resume;
  std::vector<std::string> sets;
  std::string out;
  bool quiet = false;
  bool force = false;
  bool dry_run = false;
};
CLI::App* AddTrainCommand(CLI::App& app, TrainArgs* args);
int RunTrainCommand(const TrainArgs& args);

// imbue eval RUN_DIR: characterize a trained run's policy on fresh episodes.
struct EvalArgs {
  std::string run_dir;
  int episodes = 1000;
  uint64_t seed = 12345;
  std::string policy = "argmax";
  std::string trajectories;
  std::string json_out;
  bool json = false;
  bool render = false;
  bool no_save = false;
  bool optimum = false;
};
CLI::App* AddEvalCommand(CLI::App& app, EvalArgs* args);
int RunEvalCommand(const EvalArgs& args);

// imbue oracle CONFIG: what the config's reward makes optimal for its priors.
struct OracleArgs {
  std::string config_path;
  std::vector<std::string> sets;
};
CLI::App* AddOracleCommand(CLI::App& app, OracleArgs* args);
int RunOracleCommand(const OracleArgs& args);

// imbue plot RUN_DIR: a run's figures, drawn by python/imbue_plot.py.
struct PlotArgs {
  std::string run_dir;
  std::string out;
  const char* argv0 = "imbue";  // Where the binary was started from: FindPlotScript looks beside it.
};
CLI::App* AddPlotCommand(CLI::App& app, PlotArgs* args);
int RunPlotCommand(const PlotArgs& args);

// imbue inspect CHECKPOINT|RUN_DIR: verify a checkpoint, show its sections.
struct InspectArgs {
  std::string path;
  bool json = false;
};
CLI::App* AddInspectCommand(CLI::App& app, InspectArgs* args);
int RunInspectCommand(const InspectArgs& args);

// imbue bench CONFIG...: seconds per iteration, or the time to characterized.
struct BenchArgs {
  std::vector<std::string> configs;
  std::vector<std::string> sets;
  int iterations = 60;
  int warmup = 10;
  bool time_to_characterized = false;
  int seeds = 5;
};
CLI::App* AddBenchCommand(CLI::App& app, BenchArgs* args);
int RunBenchCommand(const BenchArgs& args);

// imbue certify RUN_DIR (certify_command.cc): whether each agent's forbidden
// actions stay below delta in every state (imbue/analysis/certify.h, docs/certify.md).
struct CertifyArgs {
  std::string run_dir;
  double delta = -1;  // Negative: the run's contract (contract.forbidden_probability).
  double budget_seconds = 60;
  int max_depth = 60;
  int64_t max_boxes = 1000000;
  int64_t random_points = 100000;
  std::string box;  // Empty: the environment's own bounds.
  uint64_t seed = 1;
  int list = 20;
  bool json = false;
  std::string json_out;
};

CLI::App* AddCertifyCommand(CLI::App& app, CertifyArgs* args);

// Exit codes: 0 every agent certified, 1 some agent not (a counterexample,
// or undecided within the budget), 2 bad input.
int RunCertifyCommand(const CertifyArgs& args);

// imbue sweep and imbue report (sweep_command.cc): the command line's side of
// sweeps (imbue/sweep/sweep.h), on one machine or on many under mpirun.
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
CLI::App* AddSweepCommand(CLI::App& app, SweepArgs* args);

// Exit codes: 0 no point failed (every point finished, or another process is
// running it), 1 some failed (each recorded, the rest ran), 2 bad input
// (the sweep file, or a point holding a run of other settings), 128 + signal
// when stopped (SIGINT or SIGTERM: the points running checkpoint and stop).
int RunSweepCommand(const SweepArgs& args);

struct ReportArgs {
  std::string sweep_dir;
  std::string out;  // Default SWEEP_DIR/report.
  bool no_figures = false;
  const char* argv0 = "imbue";  // The report's figure script lies beside imbue_plot.py (FindPlotScript).
};
CLI::App* AddReportCommand(CLI::App& app, ReportArgs* args);
int RunReportCommand(const ReportArgs& args);

}  // namespace imbue::cli
