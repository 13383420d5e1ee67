// `imbue train`: a config trained into a run directory, or a run resumed.
#include "cli.h"
#include "commands.h"

#include <cstdio>
#include <iostream>

#include "imbue/train/memory.h"

namespace imbue::cli {

CLI::App* AddTrainCommand(CLI::App& app, TrainArgs* args) {
  CLI::App* train = app.add_subcommand("train", "Train agents from a TOML config into a run directory.");
  train->add_option("config", args->config_path, "The TOML config, e.g. configs/paper-single.toml");
  train->add_option("--resume", args->resume,
                    "Continue the run in RUN_DIR from its last checkpoint; it ends bit-identical to the run\n"
                    "never interrupted (SIGINT/SIGTERM stop a run cleanly after a checkpoint)");
  train->add_option("--set", args->sets,
                    "Override a config key by its dotted path, e.g. --set train.iterations=100,\n"
                    "--set seed=3, --set env.observation=full, --set agents[0].prior=[0,0.6,0.4]")
      ->take_all();
  train->add_option("--out", args->out, "Run directory (default: runs/NAME-seedSEED)");
  train->add_flag("--quiet,-q", args->quiet, "No progress line");
  train->add_flag("--force", args->force, "Overwrite a run directory that already holds a trained run");
  train->add_flag("--dry-run", args->dry_run, "Validate and print the resolved config; train nothing");
  return train;
}

namespace {

int RunResume(const TrainArgs& args) {
  if (!args.config_path.empty() || !args.sets.empty() || !args.out.empty() || args.force || args.dry_run) {
    return Fail("--resume RUN_DIR continues a run with the config it was trained with: it takes no CONFIG, "
                "--set, --out, --force or --dry-run");
  }
  InstallStopHandlers();
  const imbue::StatusOr<imbue::TrainOutcome> resumed =
      imbue::ResumeRunDirectory(args.resume, CliTrainOptions(args.quiet, false));
  if (!resumed.ok()) return Fail(resumed.message());
  const imbue::TrainOutcome& outcome = *resumed;
  if (!outcome.kernel_note.empty()) std::fprintf(stderr, "note: %s\n", outcome.kernel_note.c_str());
  if (outcome.stopped) {
    const imbue::StatusOr<imbue::RunConfig> config = imbue::LoadRunDirectoryConfig(args.resume);
    ReportStop(outcome, config.ok() ? config->train.iterations : 0);
    std::fprintf(stderr, "continue it with: imbue train --resume %s\n", args.resume.c_str());
  } else if (outcome.already_complete) {
    std::fprintf(stderr, "%s: already complete (%s%lld iterations): nothing to resume\n", args.resume.c_str(),
                 outcome.characterized ? "stopped characterized after " : "", static_cast<long long>(outcome.iteration));
  } else if (outcome.characterized) {
    std::fprintf(stderr, "resumed %s from iteration %lld: stopped characterized at iteration %lld\n",
                 args.resume.c_str(), static_cast<long long>(outcome.resumed_from),
                 static_cast<long long>(outcome.iteration));
  } else {
    std::fprintf(stderr, "resumed %s from iteration %lld and completed it\n", args.resume.c_str(),
                 static_cast<long long>(outcome.resumed_from));
  }
  return ExitCodeFor(outcome);
}

}  // namespace

int RunTrainCommand(const TrainArgs& args) {
  if (!args.resume.empty()) return RunResume(args);
  if (args.config_path.empty()) return Fail("train needs a CONFIG.toml, or --resume RUN_DIR");
  const imbue::StatusOr<imbue::RunConfig> loaded = LoadWithOverrides(args.config_path, args.sets);
  if (!loaded.ok()) return Fail(loaded.message());
  const imbue::RunConfig& config = *loaded;
  if (args.dry_run) {
    std::cout << imbue::RunConfigToToml(config);
    // Beside the config, not in it: stdout stays a config that trains.
    std::cerr << imbue::DescribeMemory(imbue::EstimateTrainingMemory(config));
  }
  const imbue::Status fits = imbue::CheckMemoryFits(config).Prefixed(args.config_path);
  if (!fits.ok()) return Fail(fits.message());
  if (args.dry_run) return 0;
  const std::string run_dir = args.out.empty() ? fmt::format("runs/{}-seed{}", config.name, config.seed) : args.out;
  InstallStopHandlers();
  const imbue::StatusOr<imbue::TrainOutcome> trained =
      imbue::TrainToDirectory(config, run_dir, CliTrainOptions(args.quiet, args.force));
  if (!trained.ok()) return Fail(trained.message());
  const imbue::TrainOutcome& outcome = *trained;
  if (outcome.characterized) {
    std::fprintf(stderr, "stopped characterized at iteration %lld of %d (train.stop_when): outputs in %s "
                 "(config.toml, metrics.csv, checkpoint.bin, summary.json)\n",
                 static_cast<long long>(outcome.iteration), config.train.iterations, run_dir.c_str());
  } else if (!outcome.stopped) {
    if (config.train.stop.when == imbue::StopWhen::kCharacterized) {
      std::fprintf(stderr, "not characterized within %d iterations (train.stop_when; see summary.json's stop)\n",
                   config.train.iterations);
    }
    std::fprintf(stderr, "trained %s: outputs in %s (config.toml, metrics.csv, checkpoint.bin, summary.json)\n",
                 config.name.c_str(), run_dir.c_str());
  } else {
    ReportStop(outcome, config.train.iterations);
    std::fprintf(stderr, "continue it with: imbue train --resume %s\n", run_dir.c_str());
  }
  return ExitCodeFor(outcome);
}


}  // namespace imbue::cli
