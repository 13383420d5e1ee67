// `imbue plot`: a run's figures, drawn by python/imbue_plot.py with Debian's matplotlib.
#include "cli.h"
#include "commands.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

namespace imbue::cli {

CLI::App* AddPlotCommand(CLI::App& app, PlotArgs* args) {
  CLI::App* plot = app.add_subcommand(
      "plot", "Draw a run's figures (trajectories, returns, characterization) as PNG and SVG.\n"
              "Needs RUN_DIR/metrics.csv, and for all but the returns figure what 'imbue eval RUN_DIR'\n"
              "records there: RUN_DIR/trajectories.jsonl and RUN_DIR/evaluation.json. Runs $IMBUE_PLOT_SCRIPT if set,\n"
              "else the imbue_plot.py installed beside the binary or in the source tree it was built from.");
  plot->add_option("run_dir", args->run_dir, "A run directory")->required();
  plot->add_option("--out", args->out, "Where the figures go (default RUN_DIR/figures)");
  return plot;
}

// The figures are drawn by python/imbue_plot.py with Debian's matplotlib: this
// finds it (FindPlotScript) and runs it.
int RunPlotCommand(const PlotArgs& args) {
  namespace fs = std::filesystem;
  // The figures describe a run: one whose config.toml or checkpoint.bin the
  // checks of resume and eval refuse is not drawn. (A directory with neither
  // is left to the script, which names the files it lacks.)
  const fs::path dir(args.run_dir);
  if (fs::exists(dir / "config.toml") || fs::exists(dir / "checkpoint.bin")) {
    const imbue::StatusOr<imbue::LoadedRun> run = imbue::LoadRunDirectory(args.run_dir);
    if (!run.ok()) return Fail(run.message());
  }
  std::string error;
  std::string script = FindPlotScript(args.argv0, &error);
  if (script.empty()) return Fail(error);
  std::vector<std::string> command = {"/usr/bin/python3", script, args.run_dir};
  if (!args.out.empty()) command.insert(command.end(), {"--out", args.out});
  std::vector<char*> argv;
  for (std::string& part : command) argv.push_back(part.data());
  argv.push_back(nullptr);
  ::execv(argv[0], argv.data());
  return Fail(fmt::format("cannot run /usr/bin/python3 (install python3-matplotlib): {}", std::strerror(errno)));
}


}  // namespace imbue::cli
