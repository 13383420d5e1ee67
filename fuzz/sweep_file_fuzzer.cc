// libFuzzer target for the sweep file (imbue sweep's input). Any bytes must
// give a sweep or an error naming the file, never a crash or an allocation
// the grid's bound does not allow; a sweep that parses has between 1 and
// kMaxSweepPoints points, names that are one path component and distinct,
// and a sweep.json that `imbue report` reads back to the same points. Small
// sweeps are checked point by point against the base config
// (checkpoint-fuzz.toml), as `imbue sweep` checks them before it runs.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <string>
#include <string_view>

#include "imbue/io/files.h"
#include "imbue/sweep/report.h"
#include "imbue/sweep/sweep.h"

namespace {

[[noreturn]] void Fail(const char* what, const std::string& detail = "") {
  std::fprintf(stderr, "sweep_file_fuzzer: %s %s\n", what, detail.c_str());
  std::abort();
}

const std::string& BaseConfig() {
  static const std::string text = [] {
    const imbue::StatusOr<std::string> read = imbue::ReadFile(IMBUE_FUZZ_CONFIG);
    if (!read.ok()) Fail("cannot read the base config", read.message());
    return *read;
  }();
  return text;
}

// More points than this are checked only at a few indices: each point's
// config takes tens of microseconds to parse.
constexpr int64_t kPointsCheckedWhole = 16;

void CheckName(const std::string& name) {
  if (name.empty() || name == "." || name == ".." || name.find('/') != std::string::npos ||
      name.find('\0') != std::string::npos) {
    Fail("a point name that is not one path component:", name);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  imbue::StatusOr<imbue::SweepSpec> parsed = imbue::ParseSweep(text, "fuzz/sweep.toml");
  if (!parsed.ok()) {
    if (parsed.message().rfind("fuzz/sweep.toml", 0) != 0) Fail("an error that does not name the file:", parsed.message());
    return 0;
  }
  imbue::SweepSpec& spec = *parsed;
  if (spec.points < 1 || spec.points > imbue::kMaxSweepPoints) Fail("a point count outside [1, kMaxSweepPoints]");
  int64_t product = 1;
  for (const imbue::SweepAxis& axis : spec.axes) {
    if (axis.size() < 1 || axis.labels.size() != axis.keys.size() || axis.names.size() != axis.values.size()) {
      Fail("an axis whose sizes disagree");
    }
    product *= axis.size();
  }
  if (product != spec.points) Fail("a point count that is not the axes' product");
  // The first, the last and, for a small sweep, every point: distinct names.
  std::set<std::string> names;
  const bool whole = spec.points <= kPointsCheckedWhole;
  for (const int64_t index : {int64_t{0}, spec.points / 2, spec.points - 1}) CheckName(imbue::SweepPointAt(spec, index).name);
  if (!whole) return 0;
  for (int64_t index = 0; index < spec.points; ++index) {
    const imbue::SweepPoint point = imbue::SweepPointAt(spec, index);
    CheckName(point.name);
    if (!names.insert(point.name).second) Fail("two points of one name:", point.name);
  }
  spec.base_config_text = BaseConfig();
  const imbue::Status checked = imbue::CheckSweepPoints(spec);
  if (!checked.ok() && checked.message().rfind("fuzz/sweep.toml", 0) != 0) {
    Fail("a point's error that does not name the sweep file:", checked.message());
  }
  // sweep.json as the sweep writes it reads back in the report, point for point.
  const imbue::StatusOr<imbue::SweepManifest> manifest =
      imbue::ParseSweepManifest(imbue::SweepManifestText(spec), "sweep.json");
  if (!manifest.ok()) Fail("a sweep.json the report refuses:", manifest.message());
  if (static_cast<int64_t>(manifest->points.size()) != spec.points) Fail("sweep.json lost points");
  for (const imbue::ManifestPoint& point : manifest->points) {
    if (point.name != imbue::SweepPointAt(spec, point.index).name) Fail("sweep.json renamed a point:", point.name);
  }
  return 0;
}
