// `imbue bench`: seconds per iteration of presets, or the time until they are characterized.
#include "cli.h"
#include "commands.h"

#include <cstdio>
#include <iostream>

#include "imbue/train/bench.h"

namespace imbue::cli {

CLI::App* AddBenchCommand(CLI::App& app, BenchArgs* args) {
  CLI::App* bench = app.add_subcommand(
      "bench", "Train presets for a fixed number of iterations and report seconds per iteration (rollout,\n"
               "update), environment steps/s and the update's GFLOP/s beside a bare matrix product's.");
  bench->add_option("configs", args->configs, "Configs to benchmark, e.g. configs/paper-single.toml")
      ->required();
  AddIntegerOption(bench, "--iterations", &args->iterations, 1, 1000000, "Timed iterations");
  AddIntegerOption(bench, "--warmup", &args->warmup, 0, 1000000, "Untimed iterations first");
  bench->add_option("--set", args->sets, "Override a key in every config, e.g. --set train.threads=2")
      ->take_all();
  CLI::Option* time_to_characterized = bench->add_flag(
      "--time-to-characterized", args->time_to_characterized,
      "Instead: train each config whole with train.stop_when = \"characterized\" for --seeds seeds and report\n"
      "the seconds and iterations until its agents were characterized (median, range, how many were)");
  AddIntegerOption(bench, "--seeds", &args->seeds, 1, 1000,
                   "Seeds per config for --time-to-characterized (the config's seed, +1, ...)")
      ->needs(time_to_characterized);
  return bench;
}

// `imbue bench --time-to-characterized`: whole runs with the stopping rule
// forced on, seed by seed, each reported as it ends.
namespace {

int RunTimeToCharacterized(const BenchArgs& args) {
  std::vector<imbue::RunConfig> configs;
  for (const std::string& path : args.configs) {
    std::vector<std::string> sets = args.sets;
    // Forced on; the config's own thresholds, if it gives any, stay.
    sets.insert(sets.begin(), "train.stop_when=\"characterized\"");
    const imbue::StatusOr<imbue::RunConfig> config = LoadWithOverrides(path, sets);
    if (!config.ok()) return Fail(config.message());
    configs.push_back(*config);
  }
  std::vector<imbue::TimeToCharacterized> results;
  std::cout << imbue::CharacterizedRunHeader() << std::flush;
  for (const imbue::RunConfig& config : configs) {
    const imbue::StatusOr<imbue::TimeToCharacterized> measured = imbue::BenchmarkTimeToCharacterized(
        config, args.seeds,
        [&](const imbue::CharacterizedRun& run) { std::cout << imbue::FormatCharacterizedRun(config.name, run) << std::flush; });
    if (!measured.ok()) return Fail(measured.message());
    results.push_back(*measured);
  }
  std::cout << imbue::FormatTimeToCharacterized(results);
  return 0;
}

}  // namespace

int RunBenchCommand(const BenchArgs& args) {
  if (args.time_to_characterized) return RunTimeToCharacterized(args);
  std::vector<imbue::RunConfig> configs;
  for (const std::string& path : args.configs) {
    const imbue::StatusOr<imbue::RunConfig> config = LoadWithOverrides(path, args.sets);
    if (!config.ok()) return Fail(config.message());
    configs.push_back(*config);
  }
  std::vector<imbue::TrainingBenchmark> results;
  for (const imbue::RunConfig& config : configs) {
    std::fprintf(stderr,
                 "benchmarking %s: %d + %d iterations, the %s kernel, %d Eigen thread(s), %d agent thread(s), %d batch "
                 "thread(s)\n",
                 config.name.c_str(), args.warmup, args.iterations,
                 imbue::ResolvedMatmulName(config.train), config.train.threads,
                 config.algo.agent_threads, config.algo.batch_threads);
    results.push_back(imbue::BenchmarkTraining(config, args.iterations, args.warmup));
  }
  std::cout << imbue::FormatTrainingBenchmarks(results);
  return 0;
}


}  // namespace imbue::cli
