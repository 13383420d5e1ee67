// imbue: train agents whose behaviour follows a prior by design, and measure
// whether it does.
//
//   imbue train CONFIG.toml [--set key=value]... [--out RUN_DIR]
//   imbue train --resume RUN_DIR
//   imbue inspect CHECKPOINT [--json]
//   imbue eval RUN_DIR [--episodes N] [--seed S] [--policy argmax|sample] [--trajectories FILE.jsonl] [--json] [--render]
//                      [--no-save]
//   imbue oracle CONFIG.toml [--set key=value]...
//   imbue plot RUN_DIR [--out DIR]
//   imbue certify RUN_DIR [--delta D] [--budget-seconds S] [--box episode|start|FILE|LO:HI,...] [--json-out FILE]
//   imbue bench CONFIG.toml... [--iterations N] [--set key=value]... [--time-to-characterized [--seeds N]]
//   imbue sweep SWEEP.toml [--out DIR] [--jobs N] [--set key=value]... [--index I] [--list]
//   imbue report SWEEP_DIR [--out DIR]

#include <cstdio>
#include <functional>
#include <new>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "imbue/core/huge_page_heap.h"
#include "cli.h"
#include "commands.h"

int main(int argc, char** argv) {
  using namespace imbue::cli;
  // Before anything large is allocated: the networks' arrays then fault in
  // 2 MB at a time (include/imbue/core/huge_page_heap.h).
  imbue::ReserveHeapOnHugePages(size_t{256} << 20);
  CLI::App app{
      "imbue: multi-agent DDPG whose actors are regularized toward a prior over actions,\n"
      "so that each agent's behaviour is characterized by design (e.g. 'never turn left').\n\n"
      "Quick start:\n"
      "  imbue train configs/paper-single.toml --out runs/single\n"
      "  imbue eval runs/single --trajectories runs/single/trajectories.jsonl"};
  app.require_subcommand(1);

  TrainArgs train;
  EvalArgs eval;
  OracleArgs oracle;
  PlotArgs plot;
  InspectArgs inspect;
  BenchArgs bench;
  CertifyArgs certify;
  SweepArgs sweep;
  ReportArgs report;
  plot.argv0 = report.argv0 = argv[0];
  // Each command: its subcommand, in the order --help lists them, and what
  // runs it. require_subcommand(1) makes exactly one of them the parsed one.
  const std::vector<std::pair<CLI::App*, std::function<int()>>> commands = {
      {AddTrainCommand(app, &train), [&] { return RunTrainCommand(train); }},
      {AddEvalCommand(app, &eval), [&] { return RunEvalCommand(eval); }},
      {AddOracleCommand(app, &oracle), [&] { return RunOracleCommand(oracle); }},
      {AddPlotCommand(app, &plot), [&] { return RunPlotCommand(plot); }},
      {AddInspectCommand(app, &inspect), [&] { return RunInspectCommand(inspect); }},
      {AddBenchCommand(app, &bench), [&] { return RunBenchCommand(bench); }},
      {AddCertifyCommand(app, &certify), [&] { return RunCertifyCommand(certify); }},
      {AddSweepCommand(app, &sweep), [&] { return RunSweepCommand(sweep); }},
      {AddReportCommand(app, &report), [&] { return RunReportCommand(report); }},
  };
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kBadInput;
  }
  // An allocation that fails anywhere (a run directory from a larger machine,
  // a size the estimate did not foresee) ends with a message and exit 2, never
  // an abort. What was saved stays: checkpoints are written atomically.
  try {
    for (const auto& [command, run] : commands) {
      if (command->parsed()) return run();
    }
    return Fail("no command given (imbue --help lists them)");
  } catch (const std::bad_alloc&) {
    return Fail("out of memory: an allocation failed; lower the config's sizes (algo.hidden_width, "
                "replay.capacity, algo.batch_size; 'imbue train CONFIG --dry-run' shows the estimate)");
  } catch (const std::exception& error) {
    return Fail(error.what());
  }
}
