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
//
// A point is made from its index when it is needed (SweepPointAt), never the
// whole grid at once: the number of points is bounded (kMaxSweepPoints) and
// known before any is made.
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "imbue/config/config.h"
#include "imbue/core/status.h"

namespace imbue {

// The most points a sweep may have. Each is a training run: 100,000 of them
// is years of a machine's time at the presets' few minutes each; a sweep file
// that asks for more is a typo (a list pasted twice, an extra axis), and is
// refused at once naming its axes, before any point is made.
constexpr int64_t kMaxSweepPoints = 100000;
// The most swept keys: a report's settings table has a column for each, and
// each adds to every point's directory name.
constexpr int kMaxSweptKeys = 64;

// One axis of the product: keys that vary together (one key unless zipped)
// and their values, as TOML text, values[index][key].
struct SweepAxis {
  std::vector<std::string> keys;
  std::vector<std::vector<std::string>> values;
  // How each key and each value appear in a point's directory name:
  // labels[key] ("lambda" for "algo.lambda"), names[index][key]. Distinct
  // values have distinct names (LoadSweep refuses an axis where two would not).
  std::vector<std::string> labels;
  std::vector<std::vector<std::string>> names;
  int size() const { return static_cast<int>(values.size()); }
};

struct SweepSpec {
  std::string path;                  // The sweep file.
  std::string base_config_path;      // Resolved against the sweep file's folder.
  std::string base_config_text;      // Its TOML, read once: every point's config is parsed from it.
  int threads_per_run = 1;           // The most threads any point's run keeps busy (ThreadsPerRun).
  std::vector<ConfigOverride> sets;  // [set], then any given on the command line.
  std::vector<SweepAxis> axes;
  int64_t points = 0;                // The product of the axes' sizes, at most kMaxSweepPoints.
  int eval_episodes = 1000;
  uint64_t eval_seed = 12345;
  // Each point's identity digest (PointIdentity::digest), by index: filled by
  // CheckSweepPoints, empty before.
  std::vector<uint64_t> digests;
};

struct SweepPoint {
  int index = 0;       // Position in the product, 0-based.
  std::string name;    // Its run directory's name: "lambda=0.5,seed=2".
  std::vector<std::pair<std::string, std::string>> values;  // key -> TOML value, axis by axis.
  std::vector<ConfigOverride> overrides;                     // sets, then the point's values.
};

// Parses and checks a sweep file's text (path names it in messages and places
// `base`): every axis list non-empty, zipped lists of equal length, no value
// twice in an axis, no two values one directory name, at most
// kMaxSweepPoints points and kMaxSweptKeys keys. Reads no file: the base
// config's text is left empty.
StatusOr<SweepSpec> ParseSweep(std::string_view text, const std::string& path,
                               const std::vector<ConfigOverride>& extra_sets = {});

// Reads the sweep file (ParseSweep) and its base config, then, where
// check_points, checks every point (CheckSweepPoints). `--list` needs no
// point's config and skips that.
StatusOr<SweepSpec> LoadSweep(const std::string& path, const std::vector<ConfigOverride>& extra_sets = {},
                              bool check_points = true);

// Every point must make a valid config, and no two points the same run (a
// value written twice, as 1 and 1.0): found now, not hours into the sweep.
// Sets threads_per_run and digests.
Status CheckSweepPoints(SweepSpec& spec);

// The point at index (0 <= index < spec.points).
SweepPoint SweepPointAt(const SweepSpec& spec, int64_t index);

// Every point, in order (spec.points of them: at most kMaxSweepPoints).
std::vector<SweepPoint> ExpandSweep(const SweepSpec& spec);

// The point's config: the base config with the point's overrides.
StatusOr<RunConfig> SweepPointConfig(const SweepSpec& spec, const SweepPoint& point);

// What a point's results are results of: its resolved config as this binary
// writes it (config.toml's text) and the sweep's evaluation settings. A
// finished point records the digest in its point.json; a sweep finding a
// point of another identity refuses it (CheckPointIdentity).
struct PointIdentity {
  std::string config_toml;
  int eval_episodes = 0;
  uint64_t eval_seed = 0;
  uint64_t digest = 0;  // XXH3-64 (HashBytes) of the three.
};
StatusOr<PointIdentity> ResolvePointIdentity(const SweepSpec& spec, const SweepPoint& point);
// The digest as point.json and sweep.json write it: 16 hexadecimal digits.
std::string DigestText(uint64_t digest);

// Success where the point's directory holds nothing yet, a failed point (it
// is trained again from its start), or a run of this identity. Otherwise an
// error naming the point and the first setting that differs ("algo.lambda is
// 0.5 there, 2.0 in this sweep"): its results would mix into the sweep's.
Status CheckPointIdentity(const std::string& sweep_dir, const SweepPoint& point, const PointIdentity& identity);

// Where a point stands in the sweep directory, by its files. Never throws: a
// directory that cannot be looked at (a name too long, a symbolic link loop)
// reads as kNew, and running it fails with the reason.
enum class PointState { kNew, kInterrupted, kFinished, kFailed };
PointState ReadPointState(const std::string& sweep_dir, const SweepPoint& point);
// Whether another process holds the point now: another sweep running it, or
// an `imbue train --resume` of its directory.
bool PointIsRunning(const std::string& sweep_dir, const SweepPoint& point);

struct PointResult {
  // kStopped: should_stop asked, the run is checkpointed and the point left interrupted.
  // kBusy: another process holds the point; this one changed nothing in it.
  // kChanged: the point's directory holds a run of other settings
  //   (CheckPointIdentity); nothing was changed.
  enum Outcome { kRan, kResumed, kSkipped, kFailed, kStopped, kBusy, kChanged } outcome = kRan;
  std::string error;       // Where it failed (kFailed, kChanged), or who holds it (kBusy).
  double seconds = 0;      // Training and evaluation, this session.
};

struct PointRunOptions {
  // Polled every iteration (a signal, say): the run is then checkpointed and
  // the point left interrupted. May be empty.
  std::function<bool()> should_stop;
  // A point holding a run of other settings is trained again from its start
  // under this sweep's (its old results deleted) instead of refused.
  bool rerun_changed = false;
};

// Runs one point to its end: trains it (or resumes it, or finds it done),
// evaluates it, and writes RUN/point.json, the mark of a finished point. A
// failure is written there too, with its error, where the directory can be
// written; it never throws. The point is held (an flock on RUN/point.lock)
// from its state's reading to its record's writing, so two sweeps never run
// one point at once, and a point another process holds is left as it is
// (kBusy).
PointResult RunSweepPoint(const SweepSpec& spec, const SweepPoint& point, const std::string& sweep_dir,
                          const PointRunOptions& options = {});

// Writes SWEEP_DIR/sweep.json (the sweep's points, their values and, where
// CheckSweepPoints ran, their identity digests), which `imbue report` reads.
// Points are never renumbered: rewriting it for the same sweep gives the same
// file.
Status WriteSweepManifest(const SweepSpec& spec, const std::string& sweep_dir);
// sweep.json's text, as WriteSweepManifest writes it.
std::string SweepManifestText(const SweepSpec& spec);

// Appends one event ("start", "resume", "skip", "done", "failed", "busy") to
// SWEEP_DIR/sweep-log.jsonl: what ran where, and when. One write(2) a line,
// so that events of several processes do not interleave; the log is never
// opened through a symbolic link.
Status AppendSweepEvent(const std::string& sweep_dir, const SweepPoint& point, const std::string& event, int rank,
                        const std::string& detail = "");

// The threads one run of this config keeps busy.
int ThreadsPerRun(const RunConfig& config);

// How a value appears in a directory name: its TOML text without quotes, an
// array's elements joined by '_', every byte but ASCII letters, digits and
// . - + _ written as %XX (and '_' too inside an array). Distinct strings give
// distinct names; values of different types may not ("1" and 1), which
// ParseSweep refuses within one axis. Exposed for the tests.
std::string ValueNameText(std::string_view toml_text);

}  // namespace imbue
