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

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cinttypes>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <filesystem>

#include "imbue/analysis/characterization.h"
#include "imbue/core/huge_page_heap.h"
#include "imbue/config/config.h"
#include "imbue/train/checkpoint.h"
#include "imbue/io/files.h"
#include "imbue/train/bench.h"
#include "imbue/train/memory.h"
#include "imbue/train/run.h"
#include "certify_command.h"
#include "progress.h"
#include "sweep_command.h"

namespace {

constexpr int kBadInput = 2;

int Fail(const std::string& message) {
  std::fprintf(stderr, "imbue: error: %s\n", message.c_str());
  return kBadInput;
}

struct TrainArgs {
  std::string config_path;
  std::string resume;
  std::vector<std::string> sets;
  std::string out;
  bool quiet = false;
  bool force = false;
  bool dry_run = false;
};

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

// An integer option parsed strictly: decimal digits only (a leading '-' where
// the type is signed), the whole text, within [min, max]. CLI11's own
// conversion wraps "-1" to 2^64-1 for an unsigned target, clamps values past
// its range and takes "1e3"; any of those would run something other than what
// was asked. A bad value throws CLI11's ValidationError naming the option,
// which main turns into exit code 2.
template <typename T>
CLI::Option* AddIntegerOption(CLI::App* app, const std::string& name, T* target, T min, T max,
                              const std::string& description) {
  auto parse = [name, target, min, max](const std::string& text) {
    T value{};
    const char* end = text.data() + text.size();
    const std::from_chars_result parsed = std::from_chars(text.data(), end, value);
    if (parsed.ec == std::errc() && parsed.ptr == end && value >= min && value <= max) {
      *target = value;
      return;
    }
    const std::string range = fmt::format("an integer from {} to {}", min, max);
    if (parsed.ec == std::errc::result_out_of_range || (parsed.ec == std::errc() && parsed.ptr == end)) {
      throw CLI::ValidationError(name, fmt::format("{} is out of range: expected {}", text, range));
    }
    throw CLI::ValidationError(name, fmt::format("\"{}\" is not an integer: expected {}", text, range));
  };
  return app->add_option_function<std::string>(name, parse, description)
      ->default_str(std::to_string(*target))
      ->type_name(std::is_signed_v<T> ? "INT" : "UINT");
}

// Loads CONFIG with its --set overrides.
imbue::StatusOr<imbue::RunConfig> LoadWithOverrides(const std::string& path, const std::vector<std::string>& sets) {
  std::vector<imbue::ConfigOverride> overrides;
  for (const std::string& text : sets) {
    imbue::StatusOr<imbue::ConfigOverride> parsed = imbue::ParseOverride(text);
    if (!parsed.ok()) return parsed.status();
    overrides.push_back(*parsed);
  }
  return imbue::LoadRunConfig(path, overrides);
}

// Set by SIGINT/SIGTERM; the training loop checkpoints and stops when it sees it.
volatile std::sig_atomic_t g_stop_signal = 0;

const char* SignalName(int signal) {
  switch (signal) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    default: return "a signal";
  }
}

// The CLI's side of a run: the progress line, and a stop once a signal arrived.
imbue::TrainOptions CliTrainOptions(bool quiet, bool overwrite) {
  imbue::TrainOptions options;
  options.overwrite = overwrite;
  auto progress = std::make_shared<imbue::cli::ProgressLine>(!quiet);
  options.on_iteration = [progress](const imbue::IterationMetrics& m, const imbue::RunProgress& p) {
    progress->Update(m, p);
    return g_stop_signal == 0;
  };
  return options;
}

// After a run the signal stopped: say where its checkpoint is.
void ReportStop(const imbue::TrainOutcome& outcome, int64_t iterations) {
  std::fprintf(stderr, "\nimbue: %s after iteration %lld of %lld: checkpoint written to %s\n",
               SignalName(g_stop_signal), static_cast<long long>(outcome.iteration),
               static_cast<long long>(iterations), outcome.checkpoint_path.c_str());
}

extern "C" void OnStopSignal(int signal) { g_stop_signal = signal; }

// SA_RESETHAND: a second Ctrl-C kills at once; the checkpoint on disk is still
// the last complete one, because every write is atomic. SA_RESTART: a signal
// landing inside a checkpoint's write or fsync must not fail that write.
void InstallStopHandlers() {
  struct sigaction action = {};
  action.sa_handler = OnStopSignal;
  action.sa_flags = SA_RESETHAND | SA_RESTART;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

// A clean stop by signal exits as the shell reports a signal death: 128 + its number.
int ExitCodeFor(const imbue::TrainOutcome& outcome) { return outcome.stopped ? 128 + g_stop_signal : 0; }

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

int RunTrain(const TrainArgs& args) {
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

int RunEval(const EvalArgs& args) {
  imbue::PolicyMode policy;
  if (!imbue::ParsePolicyMode(args.policy, &policy)) {
    return Fail(fmt::format("--policy: expected \"argmax\", \"sample\", \"random\" or \"scripted\", got \"{}\"",
                            args.policy));
  }
  const bool baseline = policy == imbue::PolicyMode::kRandom || policy == imbue::PolicyMode::kScripted;
  // A baseline needs no model: a config file will do instead of a run directory.
  std::optional<imbue::RunConfig> baseline_config;
  imbue::StatusOr<imbue::LoadedRun> run = imbue::Status::Error("no run");
  if (baseline && std::filesystem::is_regular_file(args.run_dir)) {
    imbue::StatusOr<imbue::RunConfig> config = imbue::LoadRunConfig(args.run_dir);
    if (!config.ok()) return Fail(config.message());
    baseline_config = *config;
  } else {
    run = imbue::LoadRunDirectory(args.run_dir);
    if (!run.ok()) return Fail(run.message());
  }
  const imbue::RunConfig& config = baseline_config ? *baseline_config : run->config;
  // A model's evaluation is the run's: recorded in its directory, where
  // `imbue plot` reads it, unless told otherwise. A baseline's is not.
  const bool save = !args.no_save && !baseline;
  const std::filesystem::path run_dir(args.run_dir);
  const std::string trajectories_path =
      !args.trajectories.empty() ? args.trajectories : save ? (run_dir / "trajectories.jsonl").string() : "";
  const std::string json_out = !args.json_out.empty() ? args.json_out : save ? (run_dir / "evaluation.json").string() : "";

  // An output must never destroy the run it reads: its checkpoint, config,
  // metrics, summary or lock (issue 33). evaluation.json and
  // trajectories.jsonl are what eval writes there.
  if (!baseline) {
    for (const auto& [option, path] : {std::pair{"--trajectories", trajectories_path}, std::pair{"--json-out", json_out}}) {
      if (path.empty() || path == "-") continue;
      std::error_code error;
      const std::filesystem::path target = std::filesystem::weakly_canonical(path, error);
      for (const char* own : {"checkpoint.bin", "config.toml", "metrics.csv", "summary.json", "lock"}) {
        std::error_code own_error;
        const std::filesystem::path file = std::filesystem::weakly_canonical(run_dir / own, own_error);
        if (!error && !own_error && target == file) {
          return Fail(fmt::format("{} {}: is the run's own {}; eval would overwrite what it evaluates (write to "
                                  "another file)",
                                  option, path, own));
        }
      }
    }
  }
  std::ofstream trajectories;
  if (!trajectories_path.empty()) {
    trajectories.open(trajectories_path == "-" ? "/dev/stdout" : trajectories_path, std::ios::trunc);
    if (!trajectories) return Fail(fmt::format("{}: cannot open for writing", trajectories_path));
  }
  imbue::EvaluationOptions options;
  options.episodes = args.episodes;
  options.seed = args.seed;
  options.policy = policy;
  options.gamma = config.algo.gamma;
  options.costly_baselines = args.optimum;
  if (trajectories.is_open()) {
    options.on_episode = [&](const nlohmann::json& t) { trajectories << t.dump() << "\n"; };
  }
  if (args.render) {
    options.on_frame = [](const std::string& frame, int episode) {
      std::fprintf(stderr, "episode %d\n%s\n", episode, frame.c_str());
    };
  }
  const imbue::StatusOr<imbue::Characterization> measured =
      imbue::EvaluateRun(config, run.ok() ? run->maddpg.get() : nullptr, options);
  if (!measured.ok()) return Fail(measured.message());
  const imbue::Characterization& result = *measured;
  if (trajectories.is_open()) {
    trajectories.flush();
    if (!trajectories) return Fail(fmt::format("{}: write failed", trajectories_path));
  }
  if (!json_out.empty()) {
    const imbue::Status written = imbue::WriteOutputFile(json_out, imbue::ToJson(result).dump(2) + "\n");
    if (!written.ok()) return Fail(written.message());
  }
  if (args.json) {
    std::cout << imbue::ToJson(result).dump(2) << "\n";
  } else {
    std::cout << imbue::FormatCharacterization(result);
  }
  return 0;
}

struct OracleArgs {
  std::string config_path;
  std::vector<std::string> sets;
};

// What the config's reward makes optimal, as the environment's oracle says.
int RunOracle(const OracleArgs& args) {
  const imbue::StatusOr<imbue::RunConfig> config = LoadWithOverrides(args.config_path, args.sets);
  if (!config.ok()) return Fail(config.message());
  imbue::AnalysisContext context;
  context.gamma = config->algo.gamma;
  for (const imbue::AgentSpec& agent : config->agents) {
    context.priors.push_back(agent.prior);
    context.mean_policy_tolerances.push_back(agent.contract.max_mean_policy_tv);
  }
  const imbue::StatusOr<std::string> report = config->env->OracleReport(context);
  if (!report.ok()) return Fail(report.message());
  std::cout << *report;
  return 0;
}

struct BenchArgs {
  std::vector<std::string> configs;
  std::vector<std::string> sets;
  int iterations = 60;
  int warmup = 10;
  bool time_to_characterized = false;
  int seeds = 5;
};

// `imbue bench --time-to-characterized`: whole runs with the stopping rule
// forced on, seed by seed, each reported as it ends.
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

int RunBench(const BenchArgs& args) {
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

struct InspectArgs {
  std::string path;
  bool json = false;
};

// What a checkpoint holds: its sections with their digests (equal digests mean
// equal contents, which is how resumed runs are compared) and its counters.
int RunInspect(const InspectArgs& args) {
  namespace fs = std::filesystem;
  const bool run_dir = fs::is_directory(args.path);
  const std::string path = run_dir ? (fs::path(args.path) / "checkpoint.bin").string() : args.path;
  imbue::Checkpoint checkpoint;
  const imbue::Status loaded = imbue::LoadCheckpoint(path, &checkpoint);
  if (!loaded.ok()) return Fail(loaded.message());
  // Checked as resume and eval check it: against the run's config.toml where
  // there is one, against its own CONF section where the file stands alone.
  const std::string config_path = run_dir ? (fs::path(args.path) / "config.toml").string() : path + " (CONF)";
  const imbue::StatusOr<imbue::RunConfig> config =
      run_dir ? imbue::LoadRunDirectoryConfig(args.path) : imbue::CheckpointConfig(checkpoint, path);
  if (!config.ok()) return Fail(config.message());
  const auto restored = imbue::RestoreCheckedTrainer(*config, config_path, checkpoint, path);
  if (!restored.ok()) return Fail(restored.message());
  const imbue::TrainerState& t = checkpoint.trainer;
  nlohmann::json sections = nlohmann::json::array();
  for (const imbue::CheckpointSection& s : checkpoint.sections) {
    sections.push_back({{"tag", s.tag}, {"offset", s.offset}, {"bytes", s.length},
                        {"digest", fmt::format("{:016x}", s.digest)}});
  }
  const nlohmann::json report = {
      {"file", path},
      {"format_version", checkpoint.format_version},
      {"env", t.env_kind},
      {"iteration", t.iteration},
      {"env_steps", t.env_steps},
      {"episodes", t.episodes},
      {"sessions", checkpoint.log.sessions},
      // The kernel its sessions computed on ("mixed" where they differed; empty before format 5).
      {"matmul_kernel", checkpoint.log.matmul_kernel},
      {"networks", t.networks.size()},
      {"replay_size", t.replay.size},
      {"sections", sections},
  };
  if (args.json) {
    std::cout << report.dump(2) << "\n";
    return 0;
  }
  std::cout << fmt::format("{}: imbue checkpoint, format version {}, environment \"{}\"\n", path,
                           checkpoint.format_version, t.env_kind);
  std::cout << fmt::format("  iteration {}, {} environment steps, {} episodes, {} session(s), {}\n", t.iteration,
                           t.env_steps, t.episodes, checkpoint.log.sessions,
                           checkpoint.log.matmul_kernel.empty() ? std::string("kernel not recorded")
                                                                : "products on " + checkpoint.log.matmul_kernel);
  std::cout << fmt::format("  {} networks, {} optimizers, {} transitions in the replay buffer\n", t.networks.size(),
                           t.optimizers.size(), t.replay.size);
  std::cout << "  section      offset        bytes  digest\n";
  for (const imbue::CheckpointSection& s : checkpoint.sections) {
    std::cout << fmt::format("  {:<7} {:>11} {:>12}  {:016x}\n", s.tag, s.offset, s.length, s.digest);
  }
  return 0;
}

struct PlotArgs {
  std::string run_dir;
  std::string out;
};

#ifndef IMBUE_INSTALLED_PLOT_SCRIPT  // Relative to the installed binary's directory (cmake/install.cmake).
#define IMBUE_INSTALLED_PLOT_SCRIPT "../share/imbue/python/imbue_plot.py"
#endif

// Where python/imbue_plot.py is, in this order: $IMBUE_PLOT_SCRIPT; installed
// beside the binary (PREFIX/bin/imbue, PREFIX/share/imbue/python/); a build
// directory inside the source tree (SRC/BUILD/imbue, SRC/python/); the source
// tree this binary was built from (IMBUE_SOURCE_DIR, for any build directory).
// Empty when none exists, with *error naming every place looked at.
std::string FindPlotScript(const char* argv0, std::string* error) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (const char* from_env = std::getenv("IMBUE_PLOT_SCRIPT"); from_env && *from_env) {
    if (fs::is_regular_file(from_env, ec)) return from_env;
    *error = fmt::format("IMBUE_PLOT_SCRIPT is set to {}, which is not a file", from_env);
    return {};
  }
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (ec) exe = fs::absolute(argv0, ec);
  const fs::path bin = exe.parent_path();
  std::vector<std::string> candidates;
  for (const fs::path& candidate : {bin / IMBUE_INSTALLED_PLOT_SCRIPT, bin / ".." / "python" / "imbue_plot.py",
#ifdef IMBUE_SOURCE_DIR
                                    fs::path(IMBUE_SOURCE_DIR) / "python" / "imbue_plot.py"
#endif
       }) {
    const std::string normal = candidate.lexically_normal().string();
    if (std::find(candidates.begin(), candidates.end(), normal) != candidates.end()) continue;
    if (fs::is_regular_file(normal, ec)) return normal;
    candidates.push_back(normal);
  }
  *error = fmt::format("cannot find imbue_plot.py; looked at $IMBUE_PLOT_SCRIPT (not set), {}; "
                       "set IMBUE_PLOT_SCRIPT to its path",
                       fmt::join(candidates, ", "));
  return {};
}

// The figures are drawn by python/imbue_plot.py with Debian's matplotlib: this
// finds it (FindPlotScript) and runs it.
int RunPlot(const PlotArgs& args, const char* argv0) {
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
  std::string script = FindPlotScript(argv0, &error);
  if (script.empty()) return Fail(error);
  std::vector<std::string> command = {"/usr/bin/python3", script, args.run_dir};
  if (!args.out.empty()) command.insert(command.end(), {"--out", args.out});
  std::vector<char*> argv;
  for (std::string& part : command) argv.push_back(part.data());
  argv.push_back(nullptr);
  ::execv(argv[0], argv.data());
  return Fail(fmt::format("cannot run /usr/bin/python3 (install python3-matplotlib): {}", std::strerror(errno)));
}

}  // namespace

int main(int argc, char** argv) {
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

  TrainArgs train_args;
  CLI::App* train = app.add_subcommand("train", "Train agents from a TOML config into a run directory.");
  train->add_option("config", train_args.config_path, "The TOML config, e.g. configs/paper-single.toml");
  train->add_option("--resume", train_args.resume,
                    "Continue the run in RUN_DIR from its last checkpoint; it ends bit-identical to the run\n"
                    "never interrupted (SIGINT/SIGTERM stop a run cleanly after a checkpoint)");
  train->add_option("--set", train_args.sets,
                    "Override a config key by its dotted path, e.g. --set train.iterations=100,\n"
                    "--set seed=3, --set env.observation=full, --set agents[0].prior=[0,0.6,0.4]")
      ->take_all();
  train->add_option("--out", train_args.out, "Run directory (default: runs/NAME-seedSEED)");
  train->add_flag("--quiet,-q", train_args.quiet, "No progress line");
  train->add_flag("--force", train_args.force, "Overwrite a run directory that already holds a trained run");
  train->add_flag("--dry-run", train_args.dry_run, "Validate and print the resolved config; train nothing");

  EvalArgs eval_args;
  CLI::App* eval = app.add_subcommand(
      "eval", "Run a trained run's policy on fresh episodes and characterize it against its priors.");
  eval->add_option("run_dir", eval_args.run_dir,
                   "A run directory written by 'imbue train' (for --policy random or scripted, a config file\n"
                   "will do)")
      ->required();
  AddIntegerOption(eval, "--episodes", &eval_args.episodes, 1, 100000000, "Evaluation episodes");
  AddIntegerOption<uint64_t>(eval, "--seed", &eval_args.seed, 0, UINT64_MAX, "Seed of the evaluation episodes");
  eval->add_option("--policy", eval_args.policy,
                   "argmax (the deterministic policy, default), sample (actions drawn from the policy's\n"
                   "distribution: how a prior that forbids nothing is checked), or a baseline without the\n"
                   "model: random (uniform actions) or scripted (the environment's hand-made policy)");
  eval->add_option("--trajectories", eval_args.trajectories,
                   "Write one JSON object per episode to this file (default RUN_DIR/trajectories.jsonl)");
  eval->add_flag("--json", eval_args.json, "Print the characterization as JSON instead of a table");
  eval->add_option("--json-out", eval_args.json_out,
                   "Also write the characterization as JSON to this file (default RUN_DIR/evaluation.json)");
  eval->add_flag("--no-save", eval_args.no_save,
                 "Write nothing into RUN_DIR (a model's evaluation is otherwise recorded there for 'imbue plot';\n"
                 "a random or scripted baseline's never is)");
  eval->add_flag("--render", eval_args.render, "Print every episode as ASCII frames on stderr");
  eval->add_flag("--optimum", eval_args.optimum,
                 "Also run the baselines that take long to compute (the portfolio's constrained optimum,\n"
                 "solved first: seconds to a minute per customer)");

  OracleArgs oracle_args;
  CLI::App* oracle = app.add_subcommand(
      "oracle", "What a config's reward makes optimal for its priors, where the environment has an oracle\n"
                "(the grid: per destination, the constrained shortest path against the return-optimal one).");
  oracle->add_option("config", oracle_args.config_path, "The TOML config")->required();
  oracle->add_option("--set", oracle_args.sets, "Override a config key, as for train")->take_all();

  PlotArgs plot_args;
  CLI::App* plot = app.add_subcommand(
      "plot", "Draw a run's figures (trajectories, returns, characterization) as PNG and SVG.\n"
              "Needs RUN_DIR/metrics.csv, and for all but the returns figure what 'imbue eval RUN_DIR'\n"
              "records there: RUN_DIR/trajectories.jsonl and RUN_DIR/evaluation.json. Runs $IMBUE_PLOT_SCRIPT if set,\n"
              "else the imbue_plot.py installed beside the binary or in the source tree it was built from.");
  plot->add_option("run_dir", plot_args.run_dir, "A run directory")->required();
  plot->add_option("--out", plot_args.out, "Where the figures go (default RUN_DIR/figures)");

  InspectArgs inspect_args;
  CLI::App* inspect = app.add_subcommand(
      "inspect", "Verify a checkpoint and show what it holds: counters, and each section's size and digest.");
  inspect->add_option("path", inspect_args.path, "A checkpoint file, or a run directory")->required();
  inspect->add_flag("--json", inspect_args.json, "Print as JSON");

  BenchArgs bench_args;
  CLI::App* bench = app.add_subcommand(
      "bench", "Train presets for a fixed number of iterations and report seconds per iteration (rollout,\n"
               "update), environment steps/s and the update's GFLOP/s beside a bare matrix product's.");
  bench->add_option("configs", bench_args.configs, "Configs to benchmark, e.g. configs/paper-single.toml")
      ->required();
  AddIntegerOption(bench, "--iterations", &bench_args.iterations, 1, 1000000, "Timed iterations");
  AddIntegerOption(bench, "--warmup", &bench_args.warmup, 0, 1000000, "Untimed iterations first");
  bench->add_option("--set", bench_args.sets, "Override a key in every config, e.g. --set train.threads=2")
      ->take_all();
  CLI::Option* time_to_characterized = bench->add_flag(
      "--time-to-characterized", bench_args.time_to_characterized,
      "Instead: train each config whole with train.stop_when = \"characterized\" for --seeds seeds and report\n"
      "the seconds and iterations until its agents were characterized (median, range, how many were)");
  AddIntegerOption(bench, "--seeds", &bench_args.seeds, 1, 1000,
                   "Seeds per config for --time-to-characterized (the config's seed, +1, ...)")
      ->needs(time_to_characterized);

  imbue::cli::CertifyArgs certify_args;
  CLI::App* certify = imbue::cli::AddCertifyCommand(app, &certify_args);

  imbue::cli::SweepArgs sweep_args;
  CLI::App* sweep = app.add_subcommand(
      "sweep", "Train and evaluate a base config at every point of a grid of config values (a sweep file:\n"
               "base, [set], [axes], [[zip]], [eval]). Finished points are never run again, interrupted ones\n"
               "resume, failed ones are recorded and retried on the next start. Under mpirun the ranks share\n"
               "the points (rank 0 hands them out).");
  sweep->add_option("sweep", sweep_args.sweep_path, "The sweep file, e.g. configs/sweeps/price-of-character.toml")
      ->required();
  sweep->add_option("--out", sweep_args.out, "The sweep directory (default runs/sweeps/NAME)");
  AddIntegerOption(sweep, "--jobs", &sweep_args.jobs, 1, 1024, "Points run side by side on this machine");
  sweep->add_option("--set", sweep_args.sets, "Override a key in every point, e.g. --set train.iterations=50")
      ->take_all();
  sweep->add_flag("--oversubscribe", sweep_args.oversubscribe,
                  "Allow more busy threads (jobs x threads per run) than cores");
  AddIntegerOption(sweep, "--index", &sweep_args.index, 0, 100000000,
                   "Run only point I (0-based), e.g. --index $SLURM_ARRAY_TASK_ID in a Slurm job array");
  sweep->add_flag("--rerun-changed", sweep_args.rerun_changed,
                  "Train again, from their start, the points whose directories hold a run of other settings\n"
                  "(without it such a point refuses the sweep, naming the first setting that differs)");
  sweep->add_flag("--list", sweep_args.list, "List the points with their state; run nothing");
  sweep->add_flag("--quiet,-q", sweep_args.quiet, "Report only failures and the summary");

  imbue::cli::ReportArgs report_args;
  CLI::App* report = app.add_subcommand(
      "report", "Tables (CSV and Markdown) of a sweep's runs and of its settings over seeds (mean, 95% CI),\n"
                "and its figures: the price of character (return against the distance to the prior, the\n"
                "Pareto front marked) and each measure against lambda per regularizer.");
  report->add_option("sweep_dir", report_args.sweep_dir, "A directory written by 'imbue sweep'")->required();
  report->add_option("--out", report_args.out, "Where the tables and figures go (default SWEEP_DIR/report)");
  report->add_flag("--no-figures", report_args.no_figures, "Tables only");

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
  auto dispatch = [&]() -> int {
    if (train->parsed()) return RunTrain(train_args);
    if (oracle->parsed()) return RunOracle(oracle_args);
    if (plot->parsed()) return RunPlot(plot_args, argv[0]);
    if (bench->parsed()) return RunBench(bench_args);
    if (inspect->parsed()) return RunInspect(inspect_args);
    if (certify->parsed()) return imbue::cli::RunCertifyCommand(certify_args);
    if (sweep->parsed()) {
      InstallStopHandlers();
      const int code = imbue::cli::RunSweepCommand(sweep_args, [] { return g_stop_signal != 0; });
      return g_stop_signal != 0 ? 128 + g_stop_signal : code;
    }
    if (report->parsed()) {
      std::string error;
      const std::string script = FindPlotScript(argv[0], &error);
      if (script.empty() && !report_args.no_figures) return Fail(error);
      return imbue::cli::RunReportCommand(report_args, script);
    }
    return RunEval(eval_args);
  };
  try {
    return dispatch();
  } catch (const std::bad_alloc&) {
    return Fail("out of memory: an allocation failed; lower the config's sizes (algo.hidden_width, "
                "replay.capacity, algo.batch_size; 'imbue train CONFIG --dry-run' shows the estimate)");
  } catch (const std::exception& error) {
    return Fail(error.what());
  }
}
