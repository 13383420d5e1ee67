#include "imbue/train/run.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/io/checkpoint.h"
#include "imbue/io/files.h"

namespace imbue {
namespace {

namespace fs = std::filesystem;

constexpr const char* kActionColumnNames[kNumActions] = {"left", "straight", "right"};

std::string Number(double value) {
  if (std::isnan(value)) return "";
  return fmt::format("{:.6g}", value);
}

class ProgressLine {
 public:
  // Rates and the ETA count from where this session started (a resume starts midway).
  ProgressLine(bool enabled, int total, int64_t start_iteration, int64_t start_steps)
      : enabled_(enabled),
        total_(total),
        interactive_(::isatty(2)),
        start_iteration_(start_iteration),
        start_steps_(start_steps) {
    start_ = last_ = std::chrono::steady_clock::now();
  }

  void Update(const IterationMetrics& m, double last_test_return) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    const double since_last = std::chrono::duration<double>(now - last_).count();
    const bool milestone = m.iteration == total_ || m.iteration % std::max(1, total_ / 10) == 0;
    if (interactive_ ? (since_last < 0.2 && m.iteration != total_) : !milestone) return;
    last_ = now;
    const double elapsed = std::max(std::chrono::duration<double>(now - start_).count(), 1e-9);
    const double done = static_cast<double>(m.iteration - start_iteration_);
    const double eta = elapsed / std::max(done, 1.0) * (total_ - m.iteration);
    const std::string line =
        fmt::format("iter {:>6}/{} | {:>8.0f} steps/s | train return {:>8.2f} | test return {:>8.2f} | ETA {:>5.0f}s",
                    m.iteration, total_, (m.env_steps - start_steps_) / elapsed, m.train_return, last_test_return,
                    eta);
    std::fprintf(stderr, interactive_ ? "\r%s" : "%s\n", line.c_str());
    if (interactive_ && m.iteration == total_) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  bool enabled_;
  int total_;
  bool interactive_;
  int64_t start_iteration_, start_steps_;
  std::chrono::steady_clock::time_point start_, last_;
};

const char* SignalName(int signal) {
  switch (signal) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    default: return "a signal";
  }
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

bool WriteSummary(const RunConfig& config, const fs::path& dir, const Trainer& trainer, const RunLog& log,
                  std::string* error) {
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
  const nlohmann::json summary = {
      {"name", config.name},
      {"seed", config.seed},
      {"agents", config.env.num_agents},
      {"observation", ObservationModeName(config.env.observation)},
      {"iterations", config.train.iterations},
      {"env_steps", trainer.env_steps()},
      {"episodes", trainer.episodes()},
      {"sessions", log.sessions},
      {"wall_seconds", log.wall_seconds},
      {"rollout_seconds", log.rollout_seconds},
      {"update_seconds", log.update_seconds},
      {"seconds_per_iteration", log.wall_seconds / config.train.iterations},
      {"final_train_return", tail_count > 0 ? tail_sum / tail_count : 0.0},
      {"final_test_return", std::isnan(log.last_test_return) ? 0.0 : log.last_test_return},
      {"files", {"config.toml", "metrics.csv", "checkpoint.bin", "summary.json"}},
  };
  return WriteFileAtomically((dir / "summary.json").string(), summary.dump(2) + "\n", error);
}

// Iterates from wherever trainer stands to the end of the run, appending to
// metrics.csv and checkpointing as configured. log holds what earlier sessions
// accumulated and receives this one's.
bool TrainLoop(const RunConfig& config, const fs::path& dir, Trainer& trainer, RunLog& log,
               const TrainOptions& options, std::string* error, TrainOutcome* outcome) {
  const std::string metrics_path = (dir / "metrics.csv").string();
  const std::string checkpoint_path = (dir / "checkpoint.bin").string();
  // metrics.csv restarts from what the checkpoint holds: rows written after it are dropped.
  if (!WriteFileAtomically(metrics_path, log.metrics_csv, error)) return false;
  std::ofstream metrics(metrics_path, std::ios::app);
  if (!metrics) {
    *error = fmt::format("{}: cannot open for writing", metrics_path);
    return false;
  }
  const std::string config_toml = RunConfigToToml(config);
  const auto start = std::chrono::steady_clock::now();
  const double earlier_wall_seconds = log.wall_seconds;
  int64_t last_checkpoint = trainer.iteration();
  const bool had_checkpoint = trainer.iteration() > 0;
  auto save_checkpoint = [&]() {
    metrics.flush();
    log.wall_seconds =
        earlier_wall_seconds + std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    Checkpoint checkpoint;
    checkpoint.config_toml = config_toml;
    trainer.CaptureState(&checkpoint.trainer);
    checkpoint.log = log;
    if (!SaveCheckpoint(checkpoint_path, checkpoint, error)) return false;
    last_checkpoint = trainer.iteration();
    return true;
  };

  ProgressLine progress(options.progress, config.train.iterations, trainer.iteration(), trainer.env_steps());
  while (trainer.iteration() < config.train.iterations) {
    const IterationMetrics& m = trainer.RunIteration();
    if (m.test_return) log.last_test_return = *m.test_return;
    log.rollout_seconds += m.rollout_seconds;
    log.update_seconds += m.update_seconds;
    log.train_returns.push_back(m.train_return);
    const std::string row = MetricsRow(m) + "\n";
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
      *error = fmt::format(
          "training diverged at iteration {}: a NaN or infinity in the {}; {}. Lower the learning rates or set "
          "algo.gradient_clip",
          m.iteration, m.divergence, last_good);
      return false;
    }
    progress.Update(m, log.last_test_return);
    if (m.iteration == config.train.iterations) break;
    const int interval = config.train.checkpoint_interval;
    if (interval > 0 && m.iteration % interval == 0 && !save_checkpoint()) return false;
    if (options.stop_signal != nullptr && *options.stop_signal != 0) {
      if (last_checkpoint != m.iteration && !save_checkpoint()) return false;
      if (outcome) {
        outcome->stop_signal = *options.stop_signal;
        outcome->iteration = m.iteration;
      }
      std::fprintf(stderr, "\nimbue: %s after iteration %d of %d: checkpoint written to %s\n",
                   SignalName(*options.stop_signal), m.iteration, config.train.iterations, checkpoint_path.c_str());
      return true;
    }
  }
  if (!metrics.flush()) {
    *error = fmt::format("{}: write failed", metrics_path);
    return false;
  }
  if (!save_checkpoint()) return false;
  if (outcome) outcome->iteration = trainer.iteration();
  return WriteSummary(config, dir, trainer, log, error);
}

// Old temporary files are the torn writes of a killed run: never valid, never needed.
void RemoveTemporaryFiles(const fs::path& dir) {
  std::error_code ec;
  for (const char* name : {"checkpoint.bin.tmp", "metrics.csv.tmp", "summary.json.tmp", "config.toml.tmp"}) {
    fs::remove(dir / name, ec);
  }
}

}  // namespace

std::string MetricsHeader(int num_agents) {
  std::string header = "iteration,env_steps,train_return,test_return,rollout_seconds,update_seconds";
  for (int i = 0; i < num_agents; ++i) {
    header += fmt::format(",agent{0}_critic_loss,agent{0}_actor_loss,agent{0}_regularizer_loss", i);
    for (const char* action : kActionColumnNames) header += fmt::format(",agent{}_mean_{}", i, action);
  }
  return header;
}

std::string MetricsRow(const IterationMetrics& m) {
  std::string row = fmt::format("{},{},{},{},{:.6f},{:.6f}", m.iteration, m.env_steps, Number(m.train_return),
                                m.test_return ? Number(*m.test_return) : "", m.rollout_seconds, m.update_seconds);
  for (const AgentUpdateStats& a : m.agents) {
    row += fmt::format(",{},{},{}", Number(a.critic_loss), Number(a.actor_loss), Number(a.regularizer_loss));
    for (Eigen::Index j = 0; j < a.mean_action.size(); ++j) row += "," + Number(a.mean_action(j));
  }
  return row;
}

bool TrainToDirectory(const RunConfig& config, const std::string& run_dir, const TrainOptions& options,
                      std::string* error, TrainOutcome* outcome) {
  const fs::path dir(run_dir);
  std::error_code ec;
  if (fs::exists(dir / "checkpoint.bin") && !options.overwrite) {
    *error = fmt::format(
        "{}: already holds a run (checkpoint.bin); continue it with 'imbue train --resume {}', choose another "
        "--out, or pass --force to start over",
        run_dir, run_dir);
    return false;
  }
  fs::create_directories(dir, ec);
  if (ec) {
    *error = fmt::format("{}: cannot create run directory: {}", run_dir, ec.message());
    return false;
  }
  RemoveTemporaryFiles(dir);
  // Starting over: the older run's files must not be mistaken for this one's.
  fs::remove(dir / "summary.json", ec);
  fs::remove(dir / "checkpoint.bin", ec);
  if (!WriteFileAtomically((dir / "config.toml").string(), RunConfigToToml(config), error)) return false;
  Trainer trainer(config);
  RunLog log;
  log.metrics_csv = MetricsHeader(config.env.num_agents) + "\n";
  log.last_test_return = std::nan("");
  return TrainLoop(config, dir, trainer, log, options, error, outcome);
}

namespace {

// Every binary before train.matmul existed ran Eigen's products, so a run
// config that does not name the key resumes with "eigen", which is what it
// ran with, not with today's default "auto".
std::vector<ConfigOverride> DefaultsOfEarlierBinaries(const std::string& toml_text) {
  if (ConfigNamesKey(toml_text, "train.matmul")) return {};
  return {{"train.matmul", "\"eigen\""}};
}

}  // namespace

bool ResumeRunDirectory(const std::string& run_dir, const TrainOptions& options, std::string* error,
                        TrainOutcome* outcome) {
  const fs::path dir(run_dir);
  const std::string config_path = (dir / "config.toml").string();
  if (!fs::is_directory(dir) || !fs::exists(config_path)) {
    *error = fmt::format("{}: nothing to resume: no run directory with a config.toml (start it with 'imbue train')",
                         run_dir);
    return false;
  }
  std::string config_text;
  if (!ReadFile(config_path, &config_text, error)) return false;
  ConfigResult loaded = ParseRunConfig(config_text, config_path, DefaultsOfEarlierBinaries(config_text));
  if (!loaded.config) {
    *error = loaded.error;
    return false;
  }
  const RunConfig& config = *loaded.config;
  const std::string checkpoint_path = (dir / "checkpoint.bin").string();
  if (!fs::exists(checkpoint_path)) {
    // Stopped before its first checkpoint: the same run from the start is the same run.
    TrainOptions fresh = options;
    fresh.overwrite = true;
    if (outcome) outcome->resumed_from = 0;
    return TrainToDirectory(config, run_dir, fresh, error, outcome);
  }
  Checkpoint checkpoint;
  if (!LoadCheckpoint(checkpoint_path, &checkpoint, error)) return false;
  // Both sides as this binary prints them: a checkpoint written before a key
  // existed holds that key's default, which is what the run used, or for
  // train.matmul the earlier binaries' Eigen products.
  const ConfigResult trained = ParseRunConfig(checkpoint.config_toml, checkpoint_path + " (CONF)",
                                              DefaultsOfEarlierBinaries(checkpoint.config_toml));
  if (!trained.config) {
    *error = trained.error;
    return false;
  }
  const std::string trained_toml = RunConfigToToml(*trained.config);
  const std::string config_toml = RunConfigToToml(config);
  if (trained_toml != config_toml) {
    *error = fmt::format(
        "{}: config.toml is not the config {} was trained with (first difference: {}); restore it, or start a new "
        "run",
        config_path, checkpoint_path, FirstDifference(trained_toml, config_toml));
    return false;
  }
  Trainer trainer(config);
  if (!trainer.RestoreState(checkpoint.trainer, error)) {
    *error = checkpoint_path + ": " + *error;
    return false;
  }
  RunLog& log = checkpoint.log;
  constexpr int64_t kMaxSessions = int64_t{1} << 40;  // Resumes are counted; far beyond any real run's.
  if (log.train_returns.size() != static_cast<size_t>(trainer.iteration()) || log.sessions < 1 ||
      log.sessions > kMaxSessions) {
    *error = fmt::format("{}: its log holds {} iterations' returns and {} sessions, its trainer {} iterations",
                         checkpoint_path, log.train_returns.size(), log.sessions, trainer.iteration());
    return false;
  }
  if (outcome) outcome->resumed_from = trainer.iteration();
  if (trainer.iteration() == config.train.iterations && fs::exists(dir / "summary.json")) {
    if (outcome) {
      outcome->already_complete = true;
      outcome->iteration = trainer.iteration();
    }
    return true;
  }
  RemoveTemporaryFiles(dir);
  ++log.sessions;
  if (trainer.iteration() == config.train.iterations) {
    // Killed between the final checkpoint and the summary.
    if (outcome) outcome->iteration = trainer.iteration();
    if (!WriteFileAtomically((dir / "metrics.csv").string(), log.metrics_csv, error)) return false;
    return WriteSummary(config, dir, trainer, log, error);
  }
  return TrainLoop(config, dir, trainer, log, options, error, outcome);
}

std::optional<LoadedRun> LoadRunDirectory(const std::string& run_dir, std::string* error) {
  if (!fs::is_directory(run_dir)) {
    *error = fmt::format("{}: not a run directory (it does not exist or is not a directory)", run_dir);
    return std::nullopt;
  }
  const std::string config_path = (fs::path(run_dir) / "config.toml").string();
  if (!fs::exists(config_path)) {
    *error = fmt::format("{}: no config.toml: not a run directory written by 'imbue train'", run_dir);
    return std::nullopt;
  }
  ConfigResult loaded = LoadRunConfig(config_path);
  if (!loaded.config) {
    *error = loaded.error;
    return std::nullopt;
  }
  LoadedRun run;
  run.config = *loaded.config;
  const RunConfig& c = run.config;
  run.maddpg = std::make_unique<Maddpg>(c.algo, c.agents, ObservationSize(c.env.observation), kNumActions,
                                        RunSeeds::FromSeed(c.seed).init);
  const std::string checkpoint_path = (fs::path(run_dir) / "checkpoint.bin").string();
  if (!LoadCheckpointModel(checkpoint_path, *run.maddpg, error)) return std::nullopt;
  return run;
}

}  // namespace imbue
