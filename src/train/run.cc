#include "imbue/train/run.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/io/checkpoint.h"
#include "imbue/io/files.h"

namespace imbue {
namespace {

constexpr const char* kActionColumnNames[kNumActions] = {"left", "straight", "right"};

std::string Number(double value) {
  if (std::isnan(value)) return "";
  return fmt::format("{:.6g}", value);
}

class ProgressLine {
 public:
  ProgressLine(bool enabled, int total) : enabled_(enabled), total_(total), interactive_(::isatty(2)) {
    start_ = last_ = std::chrono::steady_clock::now();
  }

  void Update(const IterationMetrics& m, double last_test_return) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    const double since_last = std::chrono::duration<double>(now - last_).count();
    const bool milestone = m.iteration == total_ || m.iteration % std::max(1, total_ / 10) == 0;
    if (interactive_ ? (since_last < 0.2 && m.iteration != total_) : !milestone) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta = elapsed / m.iteration * (total_ - m.iteration);
    const std::string line =
        fmt::format("iter {:>6}/{} | {:>8.0f} steps/s | train return {:>8.2f} | test return {:>8.2f} | ETA {:>5.0f}s",
                    m.iteration, total_, m.env_steps / std::max(elapsed, 1e-9), m.train_return, last_test_return, eta);
    std::fprintf(stderr, interactive_ ? "\r%s" : "%s\n", line.c_str());
    if (interactive_ && m.iteration == total_) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  bool enabled_;
  int total_;
  bool interactive_;
  std::chrono::steady_clock::time_point start_, last_;
};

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
                      std::string* error) {
  namespace fs = std::filesystem;
  const fs::path dir(run_dir);
  std::error_code ec;
  if (fs::exists(dir / "checkpoint.bin") && !options.overwrite) {
    *error = fmt::format("{}: already holds a trained run (checkpoint.bin); choose another --out or pass --force",
                         run_dir);
    return false;
  }
  fs::create_directories(dir, ec);
  if (ec) {
    *error = fmt::format("{}: cannot create run directory: {}", run_dir, ec.message());
    return false;
  }
  if (!WriteFileAtomically((dir / "config.toml").string(), RunConfigToToml(config), error)) return false;

  const std::string metrics_path = (dir / "metrics.csv").string();
  std::ofstream metrics(metrics_path, std::ios::trunc);
  if (!metrics) {
    *error = fmt::format("{}: cannot open for writing", metrics_path);
    return false;
  }
  metrics << MetricsHeader(config.env.num_agents) << "\n";

  const auto start = std::chrono::steady_clock::now();
  Trainer trainer(config);
  ProgressLine progress(options.progress, config.train.iterations);
  double last_test = std::nan("");
  double rollout_seconds = 0, update_seconds = 0;
  std::vector<double> train_returns;
  int64_t env_steps = 0;
  int last_checkpoint = 0;  // Iteration of the last checkpoint written, 0 if none.
  for (int it = 0; it < config.train.iterations; ++it) {
    const IterationMetrics& m = trainer.RunIteration();
    if (m.test_return) last_test = *m.test_return;
    rollout_seconds += m.rollout_seconds;
    update_seconds += m.update_seconds;
    env_steps = m.env_steps;
    train_returns.push_back(m.train_return);
    metrics << MetricsRow(m) << "\n";
    if (!m.divergence.empty()) {
      metrics.flush();
      // Nothing is written after this point: checkpoint.bin, if any, stays the last good model.
      const std::string last_good =
          last_checkpoint > 0 ? fmt::format("the last good checkpoint is {} (iteration {})",
                                            (dir / "checkpoint.bin").string(), last_checkpoint)
                              : "no checkpoint was written before it (see train.checkpoint_interval)";
      *error = fmt::format(
          "training diverged at iteration {}: a NaN or infinity in the {}; {}. Lower the learning rates or set "
          "algo.gradient_clip",
          m.iteration, m.divergence, last_good);
      return false;
    }
    progress.Update(m, last_test);
    const int interval = config.train.checkpoint_interval;
    if (interval > 0 && m.iteration % interval == 0 && m.iteration < config.train.iterations) {
      if (!SaveCheckpoint((dir / "checkpoint.bin").string(), trainer.maddpg(), error)) return false;
      last_checkpoint = m.iteration;
    }
  }
  metrics.flush();
  if (!metrics) {
    *error = fmt::format("{}: write failed", metrics_path);
    return false;
  }
  const double wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!SaveCheckpoint((dir / "checkpoint.bin").string(), trainer.maddpg(), error)) return false;

  // The final training return: the mean over the last tenth of the run, which the noise still perturbs.
  const size_t tail = std::max<size_t>(1, train_returns.size() / 10);
  double tail_sum = 0;
  size_t tail_count = 0;
  for (size_t k = train_returns.size() - tail; k < train_returns.size(); ++k) {
    if (!std::isnan(train_returns[k])) {
      tail_sum += train_returns[k];
      ++tail_count;
    }
  }
  const nlohmann::json summary = {
      {"name", config.name},
      {"seed", config.seed},
      {"agents", config.env.num_agents},
      {"observation", ObservationModeName(config.env.observation)},
      {"iterations", config.train.iterations},
      {"env_steps", env_steps},
      {"wall_seconds", wall_seconds},
      {"rollout_seconds", rollout_seconds},
      {"update_seconds", update_seconds},
      {"seconds_per_iteration", wall_seconds / config.train.iterations},
      {"final_train_return", tail_count > 0 ? tail_sum / tail_count : 0.0},
      {"final_test_return", std::isnan(last_test) ? 0.0 : last_test},
      {"files", {"config.toml", "metrics.csv", "checkpoint.bin", "summary.json"}},
  };
  return WriteFileAtomically((dir / "summary.json").string(), summary.dump(2) + "\n", error);
}

std::optional<LoadedRun> LoadRunDirectory(const std::string& run_dir, std::string* error) {
  namespace fs = std::filesystem;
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
  if (!LoadCheckpoint(checkpoint_path, *run.maddpg, error)) return std::nullopt;
  return run;
}

}  // namespace imbue
