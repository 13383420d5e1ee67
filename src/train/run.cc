#include "imbue/train/run.h"

#include <unistd.h>

#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/train/checkpoint.h"
#include "imbue/io/files.h"
#include "imbue/train/memory.h"

namespace imbue {
namespace {

namespace fs = std::filesystem;

std::string Number(double value) {
  if (std::isnan(value)) return "";
  return fmt::format("{:.6g}", value);
}

// The first line where two texts differ, for a config that changed under a run.
std::string FirstDifference(const std::string& a, const std::string& b) {
  std::istringstream in_a(a), in_b(b);
  std::string line_a, line_b;
  for (int line = 1;; ++line) {
    const bool more_a = static_cast<bool>(std::getline(in_a, line_a));
    const bool more_b = static_cast<bool>(std::getline(in_b, line_b));
    if (!more_a && !more_b) return "none";
    if (!more_a || !more_b || line_a != line_b) {
      return fmt::format("line {}: \"{}\" in config.toml, \"{}\" in the checkpoint", line, more_b ? line_b : "",
                         more_a ? line_a : "");
    }
  }
}

// summary.json's account of the stopping rule: whether and where it ended
// the run, why, and the figures of its last check (the passing one).
nlohmann::json StopSummary(const RunConfig& config, const RunLog& log) {
  const StopRule& rule = config.train.stop;
  const bool characterized = log.stopped_at > 0;
  nlohmann::json stop = {
      {"when", StopWhenName(rule.when)},
      {"characterized", characterized},
      {"stopped_early", characterized && log.stopped_at < config.train.iterations},
      {"checks", log.checks},
      {"check_seconds", log.check_seconds},
      {"check_fraction", log.check_seconds / std::max(log.wall_seconds, 1e-12)},
  };
  if (characterized) {
    stop["iteration"] = log.stopped_at;
    stop["wall_seconds"] = log.wall_seconds;
    stop["reason"] = fmt::format("characterized: {} consecutive passing check(s) (train.stop_patience) of the "
                                 "deterministic policy on {} fixed training-distribution episodes",
                                 rule.patience, rule.episodes);
  } else {
    stop["reason"] = fmt::format("not characterized within the budget of {} iterations (train.iterations): the "
                                 "last {} check(s) passed, {} needed",
                                 config.train.iterations, log.passing_checks, rule.patience);
  }
  nlohmann::json last = nlohmann::json::parse(log.last_check, nullptr, /*allow_exceptions=*/false);
  if (!log.last_check.empty() && !last.is_discarded()) stop[characterized ? "check" : "last_check"] = std::move(last);
  return stop;
}

Status WriteSummary(const RunConfig& config, const fs::path& dir, const Trainer& trainer, const RunLog& log) {
  // The final training return: the mean over the last tenth of the run, which the noise still perturbs.
  const std::vector<double>& returns = log.train_returns;
  const size_t tail = std::max<size_t>(1, returns.size() / 10);
  double tail_sum = 0;
  size_t tail_count = 0;
  for (size_t k = returns.size() > tail ? returns.size() - tail : 0; k < returns.size(); ++k) {
    if (!std::isnan(returns[k])) {
      tail_sum += returns[k];
      ++tail_count;
    }
  }
  // A new run and every resume record their kernel before any summary.
  if (log.matmul_kernel.empty()) throw std::logic_error("WriteSummary: the run's log records no kernel");
  // The iterations run: the budget, or fewer where the stopping rule ended the run.
  const int64_t iterations = trainer.iteration();
  nlohmann::json summary = {
      {"name", config.name},
      {"seed", config.seed},
      {"env", config.env->kind()},
      {"agents", config.num_agents()},
      {"action_names", config.env_spec().action_names},
      {"iterations", iterations},
      {"iteration_budget", config.train.iterations},
      {"env_steps", trainer.env_steps()},
      {"episodes", trainer.episodes()},
      {"sessions", log.sessions},
      {"wall_seconds", log.wall_seconds},
      {"rollout_seconds", log.rollout_seconds},
      {"update_seconds", log.update_seconds},
      {"seconds_per_iteration", log.wall_seconds / static_cast<double>(std::max<int64_t>(iterations, 1))},
      // What "auto" or "fastest" became, in every session (or "mixed"): the kernel rounds the products.
      {"matmul_kernel", log.matmul_kernel},
      {"final_train_return", tail_count > 0 ? tail_sum / tail_count : 0.0},
      {"final_test_return", std::isnan(log.last_test_return) ? 0.0 : log.last_test_return},
      {"files", {"config.toml", "metrics.csv", "checkpoint.bin", "summary.json"}},
  };
  if (config.train.stop.when == StopWhen::kCharacterized) summary["stop"] = StopSummary(config, log);
  return WriteFileAtomically((dir / "summary.json").string(), summary.dump(2) + "\n");
}

// Iterates from wherever trainer stands to the end of the run, appending to
// metrics.csv and checkpointing as configured. log holds what earlier sessions
// accumulated and receives this one's.
Status TrainLoop(const RunConfig& config, const fs::path& dir, Trainer& trainer, RunLog& log,
                 const TrainOptions& options, TrainOutcome& outcome) {
  const std::string metrics_path = (dir / "metrics.csv").string();
  const std::string checkpoint_path = (dir / "checkpoint.bin").string();
  outcome.checkpoint_path = checkpoint_path;
  // metrics.csv restarts from what the checkpoint holds: rows written after it are dropped.
  IMBUE_RETURN_IF_ERROR(WriteFileAtomically(metrics_path, log.metrics_csv));
  std::ofstream metrics(metrics_path, std::ios::app);
  if (!metrics) return Status::Error(fmt::format("{}: cannot open for writing", metrics_path));
  const std::string config_toml = RunConfigToToml(config);
  const auto start = std::chrono::steady_clock::now();
  const double earlier_wall_seconds = log.wall_seconds;
  int64_t last_checkpoint = trainer.iteration();
  const bool had_checkpoint = trainer.iteration() > 0;
  auto save_checkpoint = [&]() -> Status {
    metrics.flush();
    log.wall_seconds =
        earlier_wall_seconds + std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    // Written from the trainer's own memory, copying nothing first.
    const CheckpointView checkpoint{config_toml, trainer.ViewState(), log};
    // Never a checkpoint that resume or eval would then refuse: the older one
    // stays, and the run ends saying why.
    const Status readable = trainer.CheckState(checkpoint.trainer);
    if (!readable.ok()) {
      return Status::Error(fmt::format(
          "{}: not written at iteration {}: the training state would not read back ({}); {}", checkpoint_path,
          trainer.iteration(), readable.message(),
          last_checkpoint > 0 || had_checkpoint
              ? fmt::format("the last good checkpoint is iteration {}'s", last_checkpoint)
              : std::string("no earlier checkpoint was written")));
    }
    IMBUE_RETURN_IF_ERROR(SaveCheckpoint(checkpoint_path, checkpoint));
    last_checkpoint = trainer.iteration();
    return OkStatus();
  };

  // One for the session: its checks share one environment.
  StopChecker stop_checker(config);
  RunProgress progress;
  progress.iterations = config.train.iterations;
  progress.session_start_iteration = trainer.iteration();
  progress.session_start_steps = trainer.env_steps();
  while (trainer.iteration() < config.train.iterations) {
    const IterationMetrics& m = trainer.RunIteration();
    if (m.test_return) log.last_test_return = *m.test_return;
    log.rollout_seconds += m.rollout_seconds;
    log.update_seconds += m.update_seconds;
    log.train_returns.push_back(m.train_return);
    const std::string row = MetricsRow(m, HasAutoLambda(config)) + "\n";
    log.metrics_csv += row;
    // Flushed every iteration, so that metrics.csv can be watched while training.
    metrics << row << std::flush;
    if (!m.divergence.empty()) {
      metrics.flush();
      // Nothing is written after this point: checkpoint.bin, if any, stays the last good state.
      const std::string last_good =
          last_checkpoint > 0 || had_checkpoint
              ? fmt::format("the last good checkpoint is {} (iteration {})", checkpoint_path, last_checkpoint)
              : "no checkpoint was written before it (see train.checkpoint_interval)";
      const char* advice = m.divergence_in_exploration
                               ? "Raise explore.temperature (Gumbel) or lower explore.sigma_start (Gaussian)"
                               : "Lower the learning rates or set algo.gradient_clip";
      return Status::Error(fmt::format("training diverged at iteration {}: a NaN or infinity in the {}; {}. {}",
                                       m.iteration, m.divergence, last_good, advice));
    }
    // The stopping rule's check reads the networks only, after the
    // iteration: the run's bits are those of the run without it.
    progress.checked = IsStopCheckIteration(config, m.iteration);
    if (progress.checked) {
      const StopCheck check = stop_checker.Run(trainer.maddpg(), m.iteration);
      ++log.checks;
      log.passing_checks = check.passed ? log.passing_checks + 1 : 0;
      log.check_seconds += check.seconds;
      log.last_check = ToJson(check).dump();
      progress.check_passed = check.passed;
      progress.last_check = BriefStopCheck(check, log.passing_checks, config.train.stop.patience);
      if (log.passing_checks >= config.train.stop.patience) log.stopped_at = m.iteration;
    }
    progress.stops_characterized = log.stopped_at > 0;
    progress.iteration = m.iteration;
    progress.last_test_return = log.last_test_return;
    const bool go_on = !options.on_iteration || options.on_iteration(m, progress);
    // Complete either way: the final checkpoint records the stop, so a resume trains nothing more.
    if (m.iteration == config.train.iterations || log.stopped_at > 0) break;
    const int interval = config.train.checkpoint_interval;
    if (interval > 0 && m.iteration % interval == 0) IMBUE_RETURN_IF_ERROR(save_checkpoint());
    if (!go_on) {
      if (last_checkpoint != m.iteration) IMBUE_RETURN_IF_ERROR(save_checkpoint());
      outcome.stopped = true;
      outcome.iteration = m.iteration;
      return OkStatus();
    }
  }
  if (!metrics.flush()) return Status::Error(fmt::format("{}: write failed", metrics_path));
  IMBUE_RETURN_IF_ERROR(save_checkpoint());
  outcome.iteration = trainer.iteration();
  outcome.characterized = log.stopped_at > 0;
  return WriteSummary(config, dir, trainer, log);
}

// Old temporary files are the torn writes of a killed run: never valid, never
// needed. Called with the directory's lock held, so no live process writes one.
void RemoveTemporaryFiles(const fs::path& dir) {
  RemoveStaleTemporaryFiles(dir.string(), {"checkpoint.bin", "metrics.csv", "summary.json", "config.toml"});
}

}  // namespace

std::string MetricsHeader(const EnvSpec& spec, bool lambda_columns) {
  // Action names become column names: anything but letters, digits and '_' is '_'.
  std::vector<std::string> columns;
  for (const std::string& name : spec.action_names) {
    std::string column;
    for (char c : name) column += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
    columns.push_back(column);
  }
  std::string header = "iteration,env_steps,train_return,test_return,rollout_seconds,update_seconds";
  for (int i = 0; i < spec.num_agents; ++i) {
    header += fmt::format(",agent{0}_critic_loss,agent{0}_actor_loss,agent{0}_regularizer_loss", i);
    for (const std::string& action : columns) header += fmt::format(",agent{}_mean_{}", i, action);
    if (lambda_columns) header += fmt::format(",agent{}_lambda", i);
  }
  return header;
}

std::string MetricsRow(const IterationMetrics& m, bool lambda_columns) {
  std::string row = fmt::format("{},{},{},{},{:.6f},{:.6f}", m.iteration, m.env_steps, Number(m.train_return),
                                m.test_return ? Number(*m.test_return) : "", m.rollout_seconds, m.update_seconds);
  for (const AgentUpdateStats& a : m.agents) {
    row += fmt::format(",{},{},{}", Number(a.critic_loss), Number(a.actor_loss), Number(a.regularizer_loss));
    for (Eigen::Index j = 0; j < a.mean_action.size(); ++j) row += "," + Number(a.mean_action(j));
    if (lambda_columns) row += "," + Number(a.lambda);
  }
  return row;
}

namespace {

// The files a run directory holds besides its config: what a new run into the
// directory replaces, and so what it refuses to replace without --force.
constexpr const char* kRunResultFiles[] = {"checkpoint.bin", "metrics.csv", "summary.json", "evaluation.json",
                                           "trajectories.jsonl"};

Status AlreadyHoldsARun(const std::string& run_dir, const char* file) {
  return Status::Error(fmt::format(
      "{}: already holds a run ({}); continue it with 'imbue train --resume {}', choose another --out, or pass "
      "--force to start over (which deletes that run's files)",
      run_dir, file, run_dir));
}

// TrainToDirectory once the directory exists and this process holds its lock.
StatusOr<TrainOutcome> TrainToLockedDirectory(const RunConfig& config, const std::string& run_dir,
                                              const TrainOptions& options) {
  const fs::path dir(run_dir);
  std::error_code ec;
  const std::string config_toml = RunConfigToToml(config);
  if (!options.overwrite) {
    // Any one result file is a run's: its networks, its log, or an evaluation
    // of it. A config.toml is a run's too unless it is this very config.
    for (const char* name : kRunResultFiles) {
      if (fs::exists(dir / name)) return AlreadyHoldsARun(run_dir, name);
    }
    const fs::path config_path = dir / "config.toml";
    if (fs::exists(config_path)) {
      const StatusOr<std::string> existing = ReadFile(config_path.string(), kMaxConfigBytes);
      if (!existing.ok() || *existing != config_toml) return AlreadyHoldsARun(run_dir, "config.toml");
    }
  }
  RemoveTemporaryFiles(dir);
  // Starting over: the older run's files must not be mistaken for this one's,
  // least of all its evaluation beside the new run's networks.
  for (const char* name : kRunResultFiles) {
    fs::remove(dir / name, ec);
    if (ec) return Status::Error(fmt::format("{}: cannot remove: {}", (dir / name).string(), ec.message()));
  }
  IMBUE_RETURN_IF_ERROR(WriteFileAtomically((dir / "config.toml").string(), config_toml));
  Trainer trainer(config);
  RunLog log;
  log.metrics_csv = MetricsHeader(config.env_spec(), HasAutoLambda(config)) + "\n";
  log.last_test_return = std::nan("");
  log.matmul_kernel = ResolvedMatmulName(config.train);
  TrainOutcome outcome;
  IMBUE_RETURN_IF_ERROR(TrainLoop(config, dir, trainer, log, options, outcome));
  return outcome;
}

}  // namespace

StatusOr<TrainOutcome> TrainToDirectory(const RunConfig& config, const std::string& run_dir,
                                        const TrainOptions& options) {
  // Refused before the directory exists: nothing is written for a run that cannot fit.
  IMBUE_RETURN_IF_ERROR(CheckMemoryFits(config));
  std::error_code ec;
  fs::create_directories(run_dir, ec);
  if (ec) return Status::Error(fmt::format("{}: cannot create run directory: {}", run_dir, ec.message()));
  // Taken before anything is looked at: two processes must not both find the directory free.
  const StatusOr<std::unique_ptr<RunDirectoryLock>> lock = RunDirectoryLock::Acquire(run_dir);
  if (!lock.ok()) return lock.status();
  return TrainToLockedDirectory(config, run_dir, options);
}

namespace {

// Every binary before train.matmul existed ran Eigen's products, so a run
// config that does not name the key resumes with "eigen", which is what it
// ran with, not with today's default "auto".
std::vector<ConfigOverride> DefaultsOfEarlierBinaries(const std::string& toml_text) {
  if (ConfigNamesKey(toml_text, "train.matmul")) return {};
  return {{"train.matmul", "\"eigen\""}};
}

// Writes config_path from the CONF section of the checkpoint, as this binary
// prints it, so that the comparison resume makes of the two holds.
Status RestoreConfigFromCheckpoint(const std::string& checkpoint_path, const std::string& config_path) {
  Checkpoint checkpoint;
  IMBUE_RETURN_IF_ERROR(LoadCheckpoint(checkpoint_path, &checkpoint));
  const StatusOr<RunConfig> trained = CheckpointConfig(checkpoint, checkpoint_path);
  if (!trained.ok()) return trained.status();
  return WriteFileAtomically(config_path, RunConfigToToml(*trained));
}

}  // namespace

StatusOr<RunConfig> LoadRunDirectoryConfig(const std::string& run_dir) {
  const fs::path dir(run_dir);
  const std::string config_path = (dir / "config.toml").string();
  if (!fs::is_directory(dir)) {
    return Status::Error(fmt::format("{}: not a run directory (it does not exist or is not a directory)", run_dir));
  }
  if (!fs::exists(config_path)) {
    return Status::Error(fmt::format("{}: no config.toml: not a run directory written by 'imbue train'", run_dir));
  }
  StatusOr<std::string> text = ReadFile(config_path, kMaxConfigBytes);
  if (!text.ok()) return text.status();
  return ParseRunConfig(*text, config_path, DefaultsOfEarlierBinaries(*text));
}

StatusOr<TrainOutcome> ResumeRunDirectory(const std::string& run_dir, const TrainOptions& options) {
  const fs::path dir(run_dir);
  const std::string config_path = (dir / "config.toml").string();
  const std::string checkpoint_path = (dir / "checkpoint.bin").string();
  if (!fs::is_directory(dir) || (!fs::exists(config_path) && !fs::exists(checkpoint_path))) {
    return Status::Error(fmt::format(
        "{}: nothing to resume: no run directory with a config.toml or a checkpoint.bin (start it with 'imbue "
        "train')",
        run_dir));
  }
  // Held until the resumed run ends: a second resume of the directory is refused.
  const StatusOr<std::unique_ptr<RunDirectoryLock>> lock = RunDirectoryLock::Acquire(run_dir);
  if (!lock.ok()) return lock.status();
  if (!fs::exists(config_path)) {
    // The checkpoint carries the config it was trained with: a deleted
    // config.toml is written back from it, and the run goes on.
    IMBUE_RETURN_IF_ERROR(RestoreConfigFromCheckpoint(checkpoint_path, config_path));
  }
  StatusOr<RunConfig> loaded = LoadRunDirectoryConfig(run_dir);
  if (!loaded.ok()) return loaded.status();
  const RunConfig& config = *loaded;
  IMBUE_RETURN_IF_ERROR(CheckMemoryFits(config));  // This machine may be smaller than the one that started it.
  if (!fs::exists(checkpoint_path)) {
    // Stopped before its first checkpoint: the same run from the start is the same run.
    TrainOptions fresh = options;
    fresh.overwrite = true;
    return TrainToLockedDirectory(config, run_dir, fresh);
  }
  Checkpoint checkpoint;
  IMBUE_RETURN_IF_ERROR(LoadCheckpoint(checkpoint_path, &checkpoint));
  StatusOr<std::unique_ptr<Trainer>> restored = RestoreCheckedTrainer(config, config_path, checkpoint, checkpoint_path);
  if (!restored.ok()) return restored.status();
  Trainer& trainer = **restored;
  // Restored: the parsed copy of the state is not needed for the rest of the run.
  checkpoint.trainer = TrainerState();
  RunLog& log = checkpoint.log;
  TrainOutcome outcome;
  outcome.resumed_from = trainer.iteration();
  outcome.checkpoint_path = checkpoint_path;
  // At its budget, or ended by the stopping rule (which its checkpoint records).
  const bool complete = trainer.iteration() == config.train.iterations || log.stopped_at > 0;
  outcome.characterized = log.stopped_at > 0;
  if (complete && fs::exists(dir / "summary.json")) {
    outcome.already_complete = true;
    outcome.iteration = trainer.iteration();
    return outcome;
  }
  RemoveTemporaryFiles(dir);
  ++log.sessions;
  // The kernel may differ from the earlier sessions' where train.matmul
  // picks by machine: the run goes on, and says so.
  const std::string kernel = ResolvedMatmulName(config.train);
  if (log.matmul_kernel.empty()) {
    outcome.kernel_note = fmt::format(
        "{} (format {}) does not record which kernel its earlier sessions computed on; this one computes on {}",
        checkpoint_path, checkpoint.format_version, kernel);
    log.matmul_kernel = kernel;
  } else if (log.matmul_kernel != kernel) {
    outcome.kernel_note = fmt::format(
        "{}'s earlier sessions computed on {}; this one computes on {} (train.matmul = \"{}\" picks by machine), "
        "so the run will not repeat an uninterrupted one bit for bit",
        dir.string(), log.matmul_kernel == kMixedMatmulKernels ? "several kernels" : "the " + log.matmul_kernel + " kernel",
        kernel, MatmulChoiceName(config.train.matmul));
    log.matmul_kernel = kMixedMatmulKernels;
  }
  if (complete) {
    // Killed between the final checkpoint and the summary.
    outcome.iteration = trainer.iteration();
    IMBUE_RETURN_IF_ERROR(WriteFileAtomically((dir / "metrics.csv").string(), log.metrics_csv));
    IMBUE_RETURN_IF_ERROR(WriteSummary(config, dir, trainer, log));
    return outcome;
  }
  IMBUE_RETURN_IF_ERROR(TrainLoop(config, dir, trainer, log, options, outcome));
  return outcome;
}

StatusOr<RunConfig> CheckpointConfig(const Checkpoint& checkpoint, const std::string& checkpoint_path) {
  return ParseRunConfig(checkpoint.config_toml, checkpoint_path + " (CONF)",
                        DefaultsOfEarlierBinaries(checkpoint.config_toml));
}

namespace {

// Both configs compared as this binary prints them.
Status CheckTrainedWith(const RunConfig& config, const std::string& config_path, const Checkpoint& checkpoint,
                        const std::string& checkpoint_path) {
  // Both sides as this binary prints them: a checkpoint written before a key
  // existed holds that key's default, which is what the run used, or for
  // train.matmul the earlier binaries' Eigen products.
  const StatusOr<RunConfig> trained = CheckpointConfig(checkpoint, checkpoint_path);
  if (!trained.ok()) return trained.status();
  const std::string trained_toml = RunConfigToToml(*trained);
  const std::string config_toml = RunConfigToToml(config);
  if (trained_toml != config_toml) {
    return Status::Error(fmt::format(
        "{}: not the config {} was trained with (first difference: {}); restore it, or start a new run", config_path,
        checkpoint_path, FirstDifference(trained_toml, config_toml)));
  }
  return OkStatus();
}

// The stopping rule's record against the config and the iteration: exactly
// the checks the rule has run by then, a stop only where it passed as often as
// the patience asks and only at the iteration the trainer stands at (the rule
// ends the run there), and no pass count at which the run would have stopped.
Status CheckStopRecord(const RunConfig& config, const RunLog& log, int64_t iteration) {
  const StopRule& rule = config.train.stop;
  int64_t checks = 0;
  if (rule.when == StopWhen::kCharacterized) {
    checks = iteration / rule.interval + (iteration == config.train.iterations && iteration % rule.interval != 0);
  }
  const bool stopped = log.stopped_at != 0;
  const bool consistent =
      log.checks == checks && log.passing_checks >= 0 && log.passing_checks <= log.checks &&
      (!stopped || log.stopped_at == iteration) && stopped == (checks > 0 && log.passing_checks >= rule.patience) &&
      std::isfinite(log.check_seconds) && log.check_seconds >= 0 && (log.checks > 0) == !log.last_check.empty();
  if (!consistent) {
    return Status::Error(fmt::format(
        "its log's stopping-rule record ({} checks, the last {} passing, stopped at iteration {}) does not fit "
        "its trainer at iteration {} and its config (train.stop_when = \"{}\", {} checks by then)",
        log.checks, log.passing_checks, log.stopped_at, iteration, StopWhenName(rule.when), checks));
  }
  return OkStatus();
}

}  // namespace

StatusOr<std::unique_ptr<Trainer>> RestoreCheckedTrainer(const RunConfig& config, const std::string& config_path,
                                                         const Checkpoint& checkpoint,
                                                         const std::string& checkpoint_path) {
  IMBUE_RETURN_IF_ERROR(CheckTrainedWith(config, config_path, checkpoint, checkpoint_path));
  auto trainer = std::make_unique<Trainer>(config);
  IMBUE_RETURN_IF_ERROR(trainer->RestoreState(checkpoint.trainer).Prefixed(checkpoint_path));
  const RunLog& log = checkpoint.log;
  constexpr int64_t kMaxSessions = int64_t{1} << 40;  // Resumes are counted; far beyond any real run's.
  if (log.train_returns.size() != static_cast<size_t>(trainer->iteration()) || log.sessions < 1 ||
      log.sessions > kMaxSessions) {
    return Status::Error(fmt::format("{}: its log holds {} iterations' returns and {} sessions, its trainer {} "
                                     "iterations",
                                     checkpoint_path, log.train_returns.size(), log.sessions, trainer->iteration()));
  }
  IMBUE_RETURN_IF_ERROR(CheckStopRecord(config, log, trainer->iteration()).Prefixed(checkpoint_path));
  return trainer;
}

StatusOr<LoadedRun> LoadRunDirectory(const std::string& run_dir) {
  StatusOr<RunConfig> config = LoadRunDirectoryConfig(run_dir);
  if (!config.ok()) return config.status();
  IMBUE_RETURN_IF_ERROR(CheckMemoryFits(*config));  // Reading it back restores the whole state.
  const fs::path dir(run_dir);
  const std::string checkpoint_path = (dir / "checkpoint.bin").string();
  Checkpoint checkpoint;
  IMBUE_RETURN_IF_ERROR(LoadCheckpoint(checkpoint_path, &checkpoint));
  const std::string config_path = (dir / "config.toml").string();
  // Read as resume reads it: a config.toml edited after training, or a state
  // no training could have reached, is refused here too, not evaluated. A run
  // on an environment this process cannot make (a Python one not given) has
  // its config and model checked, which is all that can be.
  // The checked trainer's model is the run's: built once, not again for the caller.
  LoadedRun run;
  if ((*config).env->CanMake()) {
    StatusOr<std::unique_ptr<Trainer>> trainer = RestoreCheckedTrainer(*config, config_path, checkpoint, checkpoint_path);
    if (!trainer.ok()) return trainer.status();
    run.maddpg = std::move(**trainer).ReleaseModel();
  } else {
    IMBUE_RETURN_IF_ERROR(CheckTrainedWith(*config, config_path, checkpoint, checkpoint_path));
    run.maddpg = MakeModel(*config);
    IMBUE_RETURN_IF_ERROR(RestoreCheckpointModel(checkpoint, *run.maddpg).Prefixed(checkpoint_path));
  }
  run.config = std::move(*config);
  return run;
}

StatusOr<Characterization> EvaluateRun(const RunConfig& config, Maddpg* maddpg,
                                       const EvaluationOptions& options) {
  if (options.policy == PolicyMode::kRandom || options.policy == PolicyMode::kScripted) {
    std::vector<std::vector<double>> priors;
    for (const AgentSpec& agent : config.agents) priors.push_back(agent.prior);
    return CharacterizeBaseline(priors, *config.env, options);
  }
  if (maddpg == nullptr) {
    return Status::Error(fmt::format("the {} policy is a trained run's: it needs a run directory, not a config",
                                     PolicyModeName(options.policy)));
  }
  EvaluationOptions with_contracts = options;
  with_contracts.mean_policy_tolerances.clear();
  for (const AgentSpec& agent : config.agents) {
    with_contracts.mean_policy_tolerances.push_back(agent.contract.max_mean_policy_tv);
  }
  Characterization measured = Characterize(*maddpg, *config.env, with_contracts);
  std::vector<CharacterContract> contracts;
  for (const AgentSpec& agent : config.agents) contracts.push_back(agent.contract);
  const RegularizerKind kind = config.algo.regularizer;
  JudgeContracts(measured, contracts, MasksForbiddenActions(kind));
  return measured;
}

}  // namespace imbue
