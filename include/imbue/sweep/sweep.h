#pragma once
// Sweeps: one base config run at every point of a grid of config values
// (prior x lambda x regularizer x seed, or any config keys), each point a run
// directory, evaluated once trained.
//
// A sweep file (TOML):
//
//   base = "../paper-single.toml"      # the config every point starts from (relative to this file)
//   [set]                              # applied to every point, before the axes
//   "train.batch_threads" = 1
//   [axes]                             # one list per config key; the grid product of all of them
//   "algo.lambda" = [0, 0.5, 2]
//   seed = [1, 2, 3]
//   [[zip]]                            # keys whose lists vary together: one axis of the product
//   "agents[0].prior" = [[0, 0.6, 0.4], [0.2, 0.4, 0.4]]
//   "name" = ["never-left", "mild"]
//   [eval]
//   episodes = 1000                    # evaluation episodes per point (imbue eval's)
//   seed = 12345
//
// Axes are taken in the order of their keys (sorted), zipped groups after
// them; the last axis varies fastest. Every point's overrides are checked
// against the base config before anything runs.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "imbue/config/config.h"
#include "imbue/core/status.h"

namespace imbue {

// One axis of the product: keys that vary together (one key unless zipped)
// and their values, as TOML text, values[index][key].
struct SweepAxis {
  std::vector<std::string> keys;
  std::vector<std::vector<std::string>> values;
  int size() const { return static_cast<int>(values.size()); }
};

struct SweepSpec {
  std::string path;                  // The sweep file.
  std::string base_config_path;      // Resolved against the sweep file's folder.
  std::string base_config_text;      // Its TOML, read once: every point's config is parsed from it.
  int threads_per_run = 1;           // The most threads any point's run keeps busy (ThreadsPerRun).
  std::vector<ConfigOverride> sets;  // [set], then any given on the command line.
  std::vector<SweepAxis> axes;
  int eval_episodes = 1000;
  uint64_t eval_seed = 12345;
};

struct SweepPoint {
  int index = 0;       // Position in the product, 0-based.
  std::string name;    // Its run directory's name: "lambda=0.5,seed=2".
  std::vector<std::pair<std::string, std::string>> values;  // key -> TOML value, axis by axis.
  std::vector<ConfigOverride> overrides;                     // sets, then the point's values.
};

// Reads and checks a sweep file: the base config must load, every axis list
// be non-empty, zipped lists of equal length.
StatusOr<SweepSpec> LoadSweep(const std::string& path, const std::vector<ConfigOverride>& extra_sets = {});

// Every point, in order. Names are unique: each value appears under the last
// part of its key ("lambda" for "algo.lambda") unless two keys share it.
std::vector<SweepPoint> ExpandSweep(const SweepSpec& spec);

// The point's config: the base config with the point's overrides.
StatusOr<RunConfig> SweepPointConfig(const SweepSpec& spec, const SweepPoint& point);

// Where a point stands in the sweep directory.
enum class PointState { kNew, kInterrupted, kFinished, kFailed };
PointState ReadPointState(const std::string& sweep_dir, const SweepPoint& point);

struct PointResult {
  // kStopped: should_stop asked, the run is checkpointed and the point left interrupted.
  enum Outcome { kRan, kResumed, kSkipped, kFailed, kStopped } outcome = kRan;
  std::string error;       // Where it failed.
  double seconds = 0;      // Training and evaluation, this session.
};

// Runs one point to its end: trains it (or resumes it, or finds it done),
// evaluates it, and writes RUN/point.json, the mark of a finished point. A
// failure is written there too, with its error; it does not throw.
// should_stop is polled every iteration (a signal, say): the run is then
// checkpointed and the point left interrupted.
PointResult RunSweepPoint(const SweepSpec& spec, const SweepPoint& point, const std::string& sweep_dir,
                          const std::function<bool()>& should_stop = {});

// Writes SWEEP_DIR/sweep.json (the sweep's points and their values), which
// `imbue report` reads. Points are never renumbered: rewriting it for the
// same sweep gives the same file.
Status WriteSweepManifest(const SweepSpec& spec, const std::vector<SweepPoint>& points, const std::string& sweep_dir);

// Appends one event ("start", "resume", "skip", "done", "failed") to
// SWEEP_DIR/sweep-log.jsonl: what ran where, and when.
void AppendSweepEvent(const std::string& sweep_dir, const SweepPoint& point, const std::string& event, int rank,
                      const std::string& detail = "");

// The threads one run of this config keeps busy.
int ThreadsPerRun(const RunConfig& config);

}  // namespace imbue
