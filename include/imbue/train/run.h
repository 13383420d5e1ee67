#pragma once
// A training run on disk. The run directory holds:
//   config.toml   the resolved config (reads back to the same run)
//   metrics.csv   one row per iteration (see MetricsHeader)
//   checkpoint.bin the final model (io/checkpoint.h)
//   summary.json  what the run was and what it reached

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "imbue/algo/maddpg.h"
#include "imbue/config/config.h"
#include "imbue/train/trainer.h"

namespace imbue {

struct TrainOptions {
  bool progress = true;     // A live progress line on stderr.
  bool overwrite = false;   // Replace an existing run directory's files.
};

// The CSV header of metrics.csv for n agents.
std::string MetricsHeader(int num_agents);
std::string MetricsRow(const IterationMetrics& metrics);

// Trains config into run_dir. Returns false with *error on failure; a config
// problem is caught before anything is written.
bool TrainToDirectory(const RunConfig& config, const std::string& run_dir, const TrainOptions& options,
                      std::string* error);

// A trained run read back: its config and its model.
struct LoadedRun {
  RunConfig config;
  std::unique_ptr<Maddpg> maddpg;
};
std::optional<LoadedRun> LoadRunDirectory(const std::string& run_dir, std::string* error);

}  // namespace imbue
