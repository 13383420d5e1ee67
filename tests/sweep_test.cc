// Sweeps and their reports (issue 33): point names are injective, the grid's
// size is bounded before any point is made, a point carries its config's
// identity, a point that cannot be written or is held elsewhere never throws
// or is marked failed, and the report's inputs are checked and its tables
// neutralized. tests/sweep/sweep_trust_test.sh checks the same through the
// command line.
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "imbue/io/files.h"
#include "imbue/io/table_reader.h"
#include "imbue/sweep/report.h"
#include "imbue/sweep/sweep.h"

namespace imbue {
namespace {

namespace fs = std::filesystem;

// A sweep file's text: tiny runs of paper-single, the given axes.
std::string SweepText(const std::string& axes, int iterations = 6, int episodes = 3) {
  return fmt::format(R"(base = "{}/configs/paper-single.toml"
[set]
"train.iterations" = {}
"train.batch_threads" = 1
"train.checkpoint_interval" = 3
"algo.hidden_width" = 8
[axes]
{}
[eval]
episodes = {}
)",
                     IMBUE_SOURCE_DIR, iterations, axes, episodes);
}

class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "imbue-sweep-test-XXXXXX").string();
    path_ = ::mkdtemp(pattern.data());
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

SweepSpec Load(const TempDir& dir, const std::string& text, const std::vector<ConfigOverride>& sets = {}) {
  const std::string path = (fs::path(dir.path()) / "sweep.toml").string();
  std::ofstream(path) << text;
  StatusOr<SweepSpec> spec = LoadSweep(path, sets);
  EXPECT_TRUE(spec.ok()) << spec.message();
  return spec.ok() ? *spec : SweepSpec();
}

std::string FileText(const fs::path& path) {
  const StatusOr<std::string> text = ReadFile(path.string());
  return text.ok() ? *text : "";
}

// A random string of the bytes that make names collide: spaces, non-ASCII
// letters, the escape's own '%', separators, quotes and backslashes.
std::string RandomValue(std::mt19937& rng) {
  static const std::vector<std::string> pieces = {"a", "b", " ", "é", "ü", "~", "%", "%20", "_", ",", "=", "/",
                                                  ".", "-", "+", "\"", "\\", "ß", "日", "x y", "%C3%A9"};
  std::uniform_int_distribution<int> length(0, 4);
  std::uniform_int_distribution<size_t> pick(0, pieces.size() - 1);
  std::string value;
  for (int n = length(rng); n > 0; --n) value += pieces[pick(rng)];
  return value;
}

// Property: for any list of strings, a sweep over them is accepted with one
// distinct directory name per value, each one path component, or (only where
// a value is repeated) refused naming the repeat.
TEST(SweepNames, DistinctValuesGetDistinctNamesAndRepeatsAreRefused) {
  std::mt19937 rng(33);
  int accepted = 0, refused = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::vector<std::string> values(1 + trial % 7);
    for (std::string& value : values) value = RandomValue(rng);
    std::string list;
    for (const std::string& value : values) list += (list.empty() ? "" : ", ") + TomlString(value);
    const std::string text = SweepText(fmt::format("name = [{}]\nseed = [1, 2]", list));
    const StatusOr<SweepSpec> spec = ParseSweep(text, "sweep.toml");
    const bool repeated = std::set<std::string>(values.begin(), values.end()).size() < values.size();
    if (repeated) {
      ASSERT_FALSE(spec.ok()) << list;
      EXPECT_NE(spec.message().find("is listed twice"), std::string::npos) << spec.message();
      ++refused;
      continue;
    }
    ASSERT_TRUE(spec.ok()) << list << ": " << spec.message();
    std::set<std::string> names;
    for (const SweepPoint& point : ExpandSweep(*spec)) {
      EXPECT_EQ(point.name.find('/'), std::string::npos) << point.name;
      EXPECT_TRUE(names.insert(point.name).second) << "two points named " << point.name << " in " << list;
    }
    EXPECT_EQ(names.size(), values.size() * 2);
    ++accepted;
  }
  EXPECT_GT(accepted, 100);
  EXPECT_GT(refused, 20);
}

TEST(SweepNames, TheIssuesCollisionsAreDistinctAndOldNamesAreKept) {
  EXPECT_NE(ValueNameText("\"a b\""), ValueNameText("\"ab\""));
  EXPECT_NE(ValueNameText("\"café\""), ValueNameText("\"cafü\""));
  EXPECT_EQ(ValueNameText("\"café\""), "caf%C3%A9");
  // What earlier sweeps named plainly keeps its name, so their directories are found again.
  EXPECT_EQ(ValueNameText("0.5"), "0.5");
  EXPECT_EQ(ValueNameText("\"per_state_kl\""), "per_state_kl");
  EXPECT_EQ(ValueNameText("[0, 0.6, 0.4]"), "0_0.6_0.4");
  // Within an array '_' separates: an element's own is escaped.
  EXPECT_NE(ValueNameText("[\"a_b\", \"c\"]"), ValueNameText("[\"a\", \"b_c\"]"));
  EXPECT_NE(ValueNameText("[[1, 2], [3]]"), ValueNameText("[[1], [2, 3]]"));
}

TEST(SweepNames, ValuesOfTwoTypesSharingANameAreRefusedNamingBoth) {
  const StatusOr<SweepSpec> spec = ParseSweep(SweepText("name = [\"1\", 1]"), "sweep.toml");
  ASSERT_FALSE(spec.ok());
  EXPECT_NE(spec.message().find("name = \"1\" (value 1) and name = 1 (value 2)"), std::string::npos)
      << spec.message();
}

TEST(SweepNames, TwoValuesMakingOneRunAreRefusedAtLoad) {
  TempDir dir;
  const std::string path = (fs::path(dir.path()) / "sweep.toml").string();
  std::ofstream(path) << SweepText("\"algo.lambda\" = [1, 1.0]");
  const StatusOr<SweepSpec> spec = LoadSweep(path);
  ASSERT_FALSE(spec.ok());
  EXPECT_NE(spec.message().find("are the same run"), std::string::npos) << spec.message();
}

TEST(SweepSize, AGridPastTheBoundIsRefusedNamingItsAxesBeforeAnyPointIsMade) {
  auto axes = [](int count, int size) {
    std::string text;
    for (int a = 0; a < count; ++a) {
      text += fmt::format("\"env.k{}\" = [", a);
      for (int v = 0; v < size; ++v) text += fmt::format("{}{}", v ? ", " : "", v);
      text += "]\n";
    }
    return text;
  };
  // 2^64 (which wrapped to 0 points), 2^63 (vector::reserve), 10^12 (out of memory).
  for (const auto& [count, size] : std::vector<std::pair<int, int>>{{16, 16}, {63, 2}, {6, 100}}) {
    const StatusOr<SweepSpec> spec = ParseSweep(SweepText(axes(count, size)), "sweep.toml");
    ASSERT_FALSE(spec.ok()) << count << " axes of " << size;
    EXPECT_NE(spec.message().find(fmt::format("more than the {} a sweep may have", kMaxSweepPoints)), std::string::npos)
        << spec.message();
    EXPECT_NE(spec.message().find(fmt::format("env.k{} ({})", count - 1, size)), std::string::npos) << spec.message();
  }
  // 10^5 exactly is a sweep; one more point is not.
  StatusOr<SweepSpec> spec = ParseSweep(SweepText(axes(5, 10)), "sweep.toml");
  ASSERT_TRUE(spec.ok()) << spec.message();
  EXPECT_EQ(spec->points, 100000);
  EXPECT_EQ(SweepPointAt(*spec, 99999).name, "k0=9,k1=9,k2=9,k3=9,k4=9");
  EXPECT_FALSE(ParseSweep(SweepText(axes(5, 10) + "\"env.z\" = [0, 1]"), "sweep.toml").ok());
  // 65 keys of one value each: one point, but too many columns and name parts.
  EXPECT_FALSE(ParseSweep(SweepText(axes(65, 1)), "sweep.toml").ok());
}

TEST(SweepIdentity, APointOfOtherSettingsIsRefusedNamingTheKeyOrRunAgain) {
  TempDir dir;
  const std::string out = (fs::path(dir.path()) / "out").string();
  const SweepSpec spec = Load(dir, SweepText("\"algo.lambda\" = [0, 2]"));
  const SweepPoint point = SweepPointAt(spec, 1);
  ASSERT_EQ(RunSweepPoint(spec, point, out).outcome, PointResult::kRan);
  const fs::path record = fs::path(out) / point.name / "point.json";
  const std::string done = FileText(record);
  EXPECT_NE(done.find(DigestText(spec.digests[1])), std::string::npos) << done;
  EXPECT_EQ(RunSweepPoint(spec, point, out).outcome, PointResult::kSkipped);

  // The same sweep file with another --set, then with another evaluation.
  const SweepSpec other = Load(dir, SweepText("\"algo.lambda\" = [0, 2]"), {{"algo.gamma", "0.9"}});
  const SweepPoint changed = SweepPointAt(other, 1);
  ASSERT_EQ(changed.name, point.name);
  const StatusOr<PointIdentity> identity = ResolvePointIdentity(other, changed);
  ASSERT_TRUE(identity.ok());
  const Status same = CheckPointIdentity(out, changed, *identity);
  ASSERT_FALSE(same.ok());
  EXPECT_NE(same.message().find("point 1 (lambda=2)"), std::string::npos) << same.message();
  EXPECT_NE(same.message().find("algo.gamma is 0.95 there, 0.9 in this sweep"), std::string::npos) << same.message();
  const PointResult refused = RunSweepPoint(other, changed, out);
  EXPECT_EQ(refused.outcome, PointResult::kChanged);
  EXPECT_EQ(FileText(record), done) << "the refused point was changed";
  const SweepSpec evaluated = Load(dir, SweepText("\"algo.lambda\" = [0, 2]", 6, 4));
  const SweepPoint evaluated_point = SweepPointAt(evaluated, 1);
  const Status eval = CheckPointIdentity(out, evaluated_point, *ResolvePointIdentity(evaluated, evaluated_point));
  EXPECT_NE(eval.message().find("eval.episodes is 3 there, 4 in this sweep"), std::string::npos) << eval.message();

  // Asked to, the point is trained again under the new settings.
  PointRunOptions rerun;
  rerun.rerun_changed = true;
  EXPECT_EQ(RunSweepPoint(other, changed, out, rerun).outcome, PointResult::kRan);
  EXPECT_NE(FileText(record).find(DigestText(identity->digest)), std::string::npos);
  EXPECT_TRUE(CheckPointIdentity(out, changed, *identity).ok());
  EXPECT_NE(FileText(fs::path(out) / point.name / "config.toml").find("gamma = 0.9\n"), std::string::npos);
}

TEST(SweepIdentity, AnInterruptedPointOfOtherSettingsIsNotResumed) {
  TempDir dir;
  const std::string out = (fs::path(dir.path()) / "out").string();
  const SweepSpec spec = Load(dir, SweepText("\"algo.lambda\" = [0]"));
  const SweepPoint point = SweepPointAt(spec, 0);
  PointRunOptions stop;
  stop.should_stop = [] { return true; };
  ASSERT_EQ(RunSweepPoint(spec, point, out, stop).outcome, PointResult::kStopped);
  ASSERT_EQ(ReadPointState(out, point), PointState::kInterrupted);
  const SweepSpec edited = Load(dir, SweepText("\"algo.lambda\" = [0]", 7));
  const PointResult result = RunSweepPoint(edited, SweepPointAt(edited, 0), out);
  EXPECT_EQ(result.outcome, PointResult::kChanged);
  EXPECT_NE(result.error.find("train.iterations is 6 there, 7 in this sweep"), std::string::npos) << result.error;
  EXPECT_EQ(ReadPointState(out, point), PointState::kInterrupted);
  EXPECT_EQ(RunSweepPoint(spec, point, out).outcome, PointResult::kResumed);
}

TEST(SweepPoints, APointThatCannotBeWrittenFailsWithoutThrowing) {
  TempDir dir;
  const std::string out = (fs::path(dir.path()) / "out").string();
  const std::string text = SweepText(fmt::format("name = [\"{}\", \"loop\", \"ok\"]", std::string(300, 'x')));
  const SweepSpec spec = Load(dir, text);
  fs::create_directories(out);
  fs::create_symlink("name=loop", fs::path(out) / "name=loop");
  for (int index = 0; index < 2; ++index) {
    const SweepPoint point = SweepPointAt(spec, index);
    EXPECT_EQ(ReadPointState(out, point), PointState::kNew);
    const PointResult result = RunSweepPoint(spec, point, out);
    EXPECT_EQ(result.outcome, PointResult::kFailed) << point.name;
    EXPECT_FALSE(result.error.empty());
  }
  EXPECT_EQ(RunSweepPoint(spec, SweepPointAt(spec, 2), out).outcome, PointResult::kRan);
}

TEST(SweepLock, APointAnotherProcessHoldsIsLeftAsItIs) {
  TempDir dir;
  const std::string out = (fs::path(dir.path()) / "out").string();
  const SweepSpec spec = Load(dir, SweepText("\"algo.lambda\" = [0]"));
  const SweepPoint point = SweepPointAt(spec, 0);
  const fs::path point_dir = fs::path(out) / point.name;
  fs::create_directories(point_dir);
  // Another holder: a separate open file description, as another process's is.
  for (const char* file : {"point.lock", "lock"}) {
    const int fd = ::open((point_dir / file).c_str(), O_RDWR | O_CREAT, 0644);
    ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
    EXPECT_TRUE(PointIsRunning(out, point));
    const PointResult result = RunSweepPoint(spec, point, out);
    EXPECT_EQ(result.outcome, PointResult::kBusy) << file;
    EXPECT_FALSE(fs::exists(point_dir / "point.json")) << "a record written into a point held by " << file;
    ::close(fd);
  }
  EXPECT_FALSE(PointIsRunning(out, point));
  EXPECT_EQ(RunSweepPoint(spec, point, out).outcome, PointResult::kRan);
}

TEST(SweepLog, IsNeverWrittenThroughASymbolicLink) {
  TempDir dir;
  const fs::path target = fs::path(dir.path()) / "target";
  std::ofstream(target) << "keep\n";
  fs::create_symlink(target, fs::path(dir.path()) / "sweep-log.jsonl");
  SweepPoint point;
  point.name = "p";
  EXPECT_FALSE(AppendSweepEvent(dir.path(), point, "start", 0).ok());
  EXPECT_EQ(FileText(target), "keep\n");
}

TEST(SweepReport, CellsAreNeutralizedForSpreadsheetsAndMarkdown) {
  EXPECT_EQ(CsvCell("=HYPERLINK(\"x\")"), "\"'=HYPERLINK(\"\"x\"\")\"");
  EXPECT_EQ(CsvCell("@SUM(1)"), "'@SUM(1)");
  EXPECT_EQ(CsvCell("+1+2"), "'+1+2");
  EXPECT_EQ(CsvCell("\tcmd"), "'\tcmd");
  EXPECT_EQ(CsvCell("\rcmd"), "\"'\rcmd\"");
  // Numbers stay numbers: a report's returns are negative.
  EXPECT_EQ(CsvCell("-4.65"), "-4.65");
  EXPECT_EQ(CsvCell("1e-05"), "1e-05");
  EXPECT_EQ(CsvCell("per_state_kl"), "per_state_kl");
  EXPECT_EQ(MarkdownCell("a|b<img src=x>&[l](j)`\n"), "a\\|b&lt;img src=x&gt;&amp;\\[l\\](j)\\` ");
}

TEST(SweepReport, ItsInputsAreCheckedAndBlamedByTheirOwnName) {
  const StatusOr<ReportMeasures> empty = ParseEvaluation(R"({"mean_return": -4, "agents": []})", "P/evaluation.json");
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.message().find("P/evaluation.json: 'agents' is empty"), std::string::npos);
  EXPECT_FALSE(ParseEvaluation(R"({"mean_return": "high", "agents": [{}]})", "e").ok());
  EXPECT_FALSE(ParseEvaluation(R"({"mean_return": 1, "agents": [{"forbidden_actions": null}]})", "e").ok());
  EXPECT_FALSE(ParseEvaluation(R"({"mean_return": 1, "agents": [{"frequency_tv": "x"}]})", "e").ok());
  const StatusOr<ReportMeasures> kl = ParseEvaluation(R"({"mean_return": 1, "agents": [{"mean_policy_kl": null}]})", "e");
  ASSERT_TRUE(kl.ok()) << kl.message();
  EXPECT_TRUE(std::isinf(kl->policy_kl));
  for (const char* name : {"../outside", "/etc", "..", ".", "", "a/b"}) {
    const std::string manifest = fmt::format(
        R"({{"axes": [{{"keys": ["seed"]}}], "points": [{{"index": 0, "name": {}, "values": {{"seed": "1"}}}}]}})",
        nlohmann::json(name).dump());
    const StatusOr<SweepManifest> parsed = ParseSweepManifest(manifest, "S/sweep.json");
    ASSERT_FALSE(parsed.ok()) << name;
    EXPECT_NE(parsed.message().find("S/sweep.json: points[0]"), std::string::npos) << parsed.message();
  }
}

// The sweep file fuzzer's finds (fuzz/corpus/sweep_file/crash-*): a key with
// a '/' named a point outside its directory, a point name past 255 bytes made
// the report refuse the whole sweep.json, an empty key made one it refused.
TEST(SweepFuzzFinds, EverySweepReadsBackInTheReportWithNamesInPlace) {
  int inputs = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(IMBUE_SOURCE_DIR) / "fuzz/corpus/sweep_file")) {
    if (entry.path().filename().string().rfind("crash-", 0) != 0) continue;
    ++inputs;
    const StatusOr<SweepSpec> spec = ParseSweep(FileText(entry.path()), "sweep.toml");
    if (!spec.ok()) continue;
    for (const SweepPoint& point : ExpandSweep(*spec)) EXPECT_EQ(point.name.find('/'), std::string::npos) << point.name;
    const StatusOr<SweepManifest> manifest = ParseSweepManifest(SweepManifestText(*spec), "sweep.json");
    EXPECT_TRUE(manifest.ok()) << entry.path() << ": " << manifest.message();
  }
  EXPECT_GE(inputs, 3);
}

}  // namespace
}  // namespace imbue
