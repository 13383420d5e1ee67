// The binary's side of resuming: `imbue train --resume` refuses a damaged
// checkpoint or an edited config with exit code 2 and touches nothing; eval
// refuses a damaged checkpoint; `imbue inspect --json` shows the sections; and
// SIGTERM or SIGINT stop a run with 128 + the signal after a checkpoint from
// which --resume ends equal to the uninterrupted run.

#include <fcntl.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "imbue/config/config.h"
#include "imbue/train/checkpoint.h"
#include "imbue/train/run.h"
#include "test_util.h"
#include "train_state_util.h"

#ifndef IMBUE_CLI_PATH
#error "IMBUE_CLI_PATH must name the imbue binary"
#endif

namespace imbue {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using imbue::testing::CliResult;
using imbue::testing::DataRows;
using imbue::testing::OnGrids;
using imbue::testing::DirectorySnapshot;
using imbue::testing::ReadAll;
using imbue::testing::RunCli;
using imbue::testing::SmallPreset;
using imbue::testing::Snapshot;
using imbue::testing::TempDir;
using imbue::testing::WithoutTimings;
using imbue::testing::WriteAll;

const std::string kPreset = std::string(IMBUE_SOURCE_DIR) + "/configs/paper-single.toml";

Checkpoint LoadOrFail(const std::string& path) {
  Checkpoint checkpoint;
  const Status load = LoadCheckpoint(path, &checkpoint);
  EXPECT_TRUE(load.ok()) << load.message();
  return checkpoint;
}

// A run stopped (as by a signal) after 3 of its 12 iterations, written by the
// library in process; each test damages a copy of it.
class ResumeCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scratch_ = new TempDir();
    // One batch thread, so that a copy without the batch_threads line is the
    // same run (its default is 1); the default kernel choice, "auto", which
    // the tests below rewrite as earlier binaries wrote it.
    const RunConfig config =
        SmallPreset("paper-single.toml", {{"train.batch_threads", "1"}, {"train.matmul", "\"auto\""}});
    const std::string run = Base().string();
    volatile std::sig_atomic_t stop = SIGTERM;
    TrainOptions options;
    options.on_iteration = [&stop](const IterationMetrics&, const RunProgress&) { return stop == 0; };
    StatusOr<TrainOutcome> outcome = TrainToDirectory(config, run, options);
    for (int k = 0; k < 2 && outcome.ok(); ++k) outcome = ResumeRunDirectory(run, options);
    base_ok_ = outcome.ok();
    base_error_ = outcome.message();
  }
  static void TearDownTestSuite() {
    delete scratch_;
    scratch_ = nullptr;
  }
  void SetUp() override {
    ASSERT_TRUE(base_ok_) << base_error_;
    ASSERT_EQ(LoadOrFail((Base() / "checkpoint.bin").string()).trainer.iteration, 3);
    ASSERT_FALSE(fs::exists(Base() / "summary.json"));
  }

  static fs::path Base() { return scratch_->path() / "stopped"; }
  // A fresh copy of the stopped run.
  static fs::path Copy(const TempDir& dir, const std::string& name) {
    const fs::path copy = dir.path() / name;
    fs::copy(Base(), copy, fs::copy_options::recursive);
    return copy;
  }

  static TempDir* scratch_;
  static bool base_ok_;
  static std::string base_error_;
};
TempDir* ResumeCli::scratch_ = nullptr;
bool ResumeCli::base_ok_ = false;
std::string ResumeCli::base_error_;

std::string Replace(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

struct Damage {
  std::string label;
  std::function<void(const fs::path& run)> apply;
  std::vector<std::string> expected;  // In stderr, besides the file's name.
  std::string file;                   // The file stderr must name.
};

TEST_F(ResumeCli, ADamagedRunExitsTwoNamingTheFileAndProblemAndTouchesNothing) {
  const std::vector<Damage> damages = {
      {"truncated checkpoint",
       [](const fs::path& run) {
         const std::string path = (run / "checkpoint.bin").string();
         const std::string bytes = ReadAll(path);
         WriteAll(path, bytes.substr(0, bytes.size() - 1000));
       },
       {"truncated"},
       "checkpoint.bin"},
      {"flipped bit",
       [](const fs::path& run) {
         const std::string path = (run / "checkpoint.bin").string();
         std::string bytes = ReadAll(path);
         bytes[bytes.size() / 3] ^= 0x04;
         WriteAll(path, bytes);
       },
       {"checksum mismatch", "corrupt"},
       "checkpoint.bin"},
      {"wrong magic",
       [](const fs::path& run) {
         const std::string path = (run / "checkpoint.bin").string();
         std::string bytes = ReadAll(path);
         bytes.replace(0, 8, "NOTIMBUE");
         WriteAll(path, bytes);
       },
       {"wrong magic", "not an imbue checkpoint"},
       "checkpoint.bin"},
      {"empty checkpoint", [](const fs::path& run) { WriteAll((run / "checkpoint.bin").string(), ""); },
       {"truncated"},
       "checkpoint.bin"},
      // The config says another width; the checkpoint stays as trained.
      {"hidden_width edited in config.toml",
       [](const fs::path& run) {
         const std::string path = (run / "config.toml").string();
         WriteAll(path, Replace(ReadAll(path), "hidden_width = 8", "hidden_width = 16"));
       },
       {"not the config", "hidden_width = 16"},
       "config.toml"},
      // Both say the other width, but the networks are the old ones: RestoreState's check.
      {"networks of another width",
       [](const fs::path& run) {
         const std::string config_path = (run / "config.toml").string();
         WriteAll(config_path, Replace(ReadAll(config_path), "hidden_width = 8", "hidden_width = 16"));
         StatusOr<RunConfig> edited = LoadRunConfig(config_path);
         ASSERT_TRUE(edited.ok()) << edited.message();
         const std::string path = (run / "checkpoint.bin").string();
         Checkpoint checkpoint = LoadOrFail(path);
         checkpoint.config_toml = RunConfigToToml(*edited);
         WriteAll(path, SerializeCheckpoint(checkpoint));
       },
       {"architecture", "agent 0 actor", "8", "16"},
       "checkpoint.bin"},
  };
  TempDir dir;
  int index = 0;
  for (const Damage& damage : damages) {
    SCOPED_TRACE(damage.label);
    const fs::path run = Copy(dir, "run" + std::to_string(index++));
    damage.apply(run);
    const DirectorySnapshot before = Snapshot(run);
    const CliResult r = RunCli({"train", "--resume", run.string(), "-q"}, dir);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find((run / damage.file).string()), std::string::npos) << r.err;
    for (const std::string& part : damage.expected) {
      EXPECT_NE(r.err.find(part), std::string::npos) << "'" << part << "' not in: " << r.err;
    }
    EXPECT_EQ(Snapshot(run), before) << "the run directory changed";
  }
}

// A checkpoint rewritten with a valid checksum around a state no training
// could have reached.
std::function<void(const fs::path&)> RewriteState(std::function<void(TrainerState&)> damage) {
  return [damage = std::move(damage)](const fs::path& run) {
    const std::string path = (run / "checkpoint.bin").string();
    Checkpoint checkpoint = LoadOrFail(path);
    damage(checkpoint.trainer);
    WriteAll(path, SerializeCheckpoint(checkpoint));
  };
}

std::function<void(const fs::path&)> EditConfig(const std::string& from, const std::string& to) {
  return [from, to](const fs::path& run) {
    const std::string path = (run / "config.toml").string();
    WriteAll(path, Replace(ReadAll(path), from, to));
  };
}

// eval, plot and inspect read a run as resume does: an edited config.toml or
// an impossible state behind a valid checksum is refused by each, naming the
// file that disagrees, and nothing in the directory changes.
TEST_F(ResumeCli, EvalPlotAndInspectRefuseWhatResumeRefuses) {
  const std::vector<Damage> damages = {
      {"prior edited", EditConfig("prior = [0.0, 0.6, 0.4]", "prior = [0.0, 0.4, 0.6]"), {"not the config", "prior"},
       "config.toml"},
      {"grid size edited", EditConfig("width = 6", "width = 7"), {"not the config", "width = 7"}, "config.toml"},
      {"seed edited", EditConfig("seed = ", "seed = 1"), {"not the config", "seed = 1"}, "config.toml"},
      {"heading 7", RewriteState(OnGrids([](GridState& env, GridState&) { env.poses[0].heading = 7; })),
       {"agent 0", "heading"}, "checkpoint.bin"},
      {"a step count past max_steps",
       RewriteState(OnGrids([](GridState& env, GridState&) { env.step_count = 1000000; })), {"step count"},
       "checkpoint.bin"},
      {"a NaN optimizer moment",
       RewriteState([](TrainerState& s) { s.optimizers[0].first_moment(0) = std::nanf(""); }), {"optimizer"},
       "checkpoint.bin"},
      {"an all-zero generator", RewriteState([](TrainerState& s) { s.noise_rng = RngState{}; }), {"all zeros"},
       "checkpoint.bin"},
  };
  TempDir dir;
  int index = 0;
  for (const Damage& damage : damages) {
    SCOPED_TRACE(damage.label);
    const fs::path run = Copy(dir, "run" + std::to_string(index++));
    damage.apply(run);
    const DirectorySnapshot before = Snapshot(run);
    for (const std::vector<std::string>& args :
         {std::vector<std::string>{"train", "--resume", run.string(), "-q"},
          std::vector<std::string>{"eval", run.string(), "--episodes", "3"},
          std::vector<std::string>{"plot", run.string()},
          std::vector<std::string>{"inspect", run.string()}}) {
      SCOPED_TRACE(args[0]);
      const CliResult r = RunCli(args, dir);
      EXPECT_EQ(r.exit_code, 2) << r.err;
      EXPECT_NE(r.err.find((run / damage.file).string()), std::string::npos) << r.err;
      for (const std::string& part : damage.expected) {
        EXPECT_NE(r.err.find(part), std::string::npos) << "'" << part << "' not in: " << r.err;
      }
    }
    if (damage.file == "checkpoint.bin") {
      // Alone, the file is checked against the config it carries.
      const CliResult alone = RunCli({"inspect", (run / "checkpoint.bin").string()}, dir);
      EXPECT_EQ(alone.exit_code, 2) << alone.err;
    }
    EXPECT_EQ(Snapshot(run), before) << "the run directory changed";
  }
}

TEST_F(ResumeCli, EvalAndInspectOfACorruptCheckpointExitTwoNamingIt) {
  TempDir dir;
  const fs::path run = Copy(dir, "run");
  const std::string path = (run / "checkpoint.bin").string();
  std::string bytes = ReadAll(path);
  bytes[bytes.size() / 2] ^= 0x01;
  WriteAll(path, bytes);
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"eval", run.string(), "--episodes", "3"},
        std::vector<std::string>{"inspect", run.string()}, std::vector<std::string>{"inspect", path, "--json"}}) {
    SCOPED_TRACE(args[0]);
    const CliResult r = RunCli(args, dir);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find(path), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("checksum"), std::string::npos) << r.err;
  }
}

TEST_F(ResumeCli, ResumeTakesNoConfigNorOverridesAndTrainNeedsOneOfThem) {
  TempDir dir;
  const fs::path run = Copy(dir, "run");
  const DirectorySnapshot before = Snapshot(run);
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"train", "--resume", run.string(), "--set", "seed=2", "-q"},
        std::vector<std::string>{"train", kPreset, "--resume", run.string(), "-q"},
        std::vector<std::string>{"train", "--resume", run.string(), "--out", (dir / "elsewhere"), "-q"},
        std::vector<std::string>{"train", "--resume", run.string(), "--force", "-q"}}) {
    SCOPED_TRACE(args[3]);
    const CliResult r = RunCli(args, dir);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find("--resume"), std::string::npos) << r.err;
  }
  EXPECT_EQ(Snapshot(run), before);
  EXPECT_FALSE(fs::exists(dir / "elsewhere"));

  const CliResult neither = RunCli({"train", "-q"}, dir);
  EXPECT_EQ(neither.exit_code, 2) << neither.err;
  EXPECT_NE(neither.err.find("CONFIG"), std::string::npos) << neither.err;
  EXPECT_NE(neither.err.find("--resume"), std::string::npos) << neither.err;

  const std::string missing = dir / "no-such-run";
  const CliResult absent = RunCli({"train", "--resume", missing, "-q"}, dir);
  EXPECT_EQ(absent.exit_code, 2) << absent.err;
  EXPECT_NE(absent.err.find(missing), std::string::npos) << absent.err;
  EXPECT_FALSE(fs::exists(missing));
}

TEST_F(ResumeCli, ResumeCompletesAndThenReportsAlreadyComplete) {
  TempDir dir;
  const fs::path run = Copy(dir, "run");
  const CliResult resumed = RunCli({"train", "--resume", run.string(), "-q"}, dir);
  ASSERT_EQ(resumed.exit_code, 0) << resumed.err;
  EXPECT_NE(resumed.err.find("from iteration 3"), std::string::npos) << resumed.err;
  EXPECT_TRUE(fs::exists(run / "summary.json"));
  EXPECT_EQ(DataRows(ReadAll((run / "metrics.csv").string())), 12);
  const DirectorySnapshot before = Snapshot(run);
  const CliResult again = RunCli({"train", "--resume", run.string(), "-q"}, dir);
  EXPECT_EQ(again.exit_code, 0) << again.err;
  EXPECT_NE(again.err.find("already complete"), std::string::npos) << again.err;
  EXPECT_EQ(Snapshot(run), before);
}

// The deterministic sections of a run directory's checkpoint, by tag.
std::map<std::string, uint64_t> DeterministicDigests(const fs::path& run) {
  std::map<std::string, uint64_t> digests;
  for (const CheckpointSection& s : LoadOrFail((run / "checkpoint.bin").string()).sections) {
    if (s.tag != "RLOG" && s.tag != "CONF") digests[s.tag] = s.digest;
  }
  return digests;
}

// Rewrites one line of both config.toml and the checkpoint's CONF, as a run
// written by a binary that printed its config differently would hold it.
void RewriteConfigLine(const fs::path& run, const std::string& line, const std::string& replacement) {
  WriteAll((run / "config.toml").string(), Replace(ReadAll((run / "config.toml").string()), line, replacement));
  Checkpoint checkpoint = LoadOrFail((run / "checkpoint.bin").string());
  checkpoint.config_toml = Replace(checkpoint.config_toml, line, replacement);
  const Status saved = SaveCheckpoint((run / "checkpoint.bin").string(), checkpoint);
  ASSERT_TRUE(saved.ok()) << saved.message();
}

TEST_F(ResumeCli, ACheckpointFromBeforeAKeyExistedResumesWithThatKeysDefault) {
  // A run written before train.batch_threads existed: neither its config.toml
  // nor its checkpoint's CONF names the key, and the run used its default, 1.
  TempDir dir;
  const fs::path run = Copy(dir, "run");
  const std::string key_line = "batch_threads = 1\n";
  RewriteConfigLine(run, key_line, "");
  const fs::path current = Copy(dir, "current");
  ASSERT_EQ(RunCli({"train", "--resume", run.string(), "-q"}, dir).exit_code, 0);
  ASSERT_EQ(RunCli({"train", "--resume", current.string(), "-q"}, dir).exit_code, 0);
  EXPECT_EQ(DeterministicDigests(run).size(), 6u);
  EXPECT_EQ(DeterministicDigests(run), DeterministicDigests(current));
  // Still refused: a key that is present and differs.
  const fs::path edited = Copy(dir, "edited");
  WriteAll((edited / "config.toml").string(),
           Replace(ReadAll((edited / "config.toml").string()), key_line, "batch_threads = 2\n"));
  const CliResult refused = RunCli({"train", "--resume", edited.string(), "-q"}, dir);
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.err.find("batch_threads = 2"), std::string::npos) << refused.err;
}

TEST_F(ResumeCli, ARunFromBeforeTrainMatmulResumesOnEigensProductsAsItRan) {
  // Every binary before train.matmul ran Eigen's products: a run whose config
  // does not name the key goes on with them, not with today's "auto".
  TempDir dir;
  const fs::path old_run = Copy(dir, "old");
  RewriteConfigLine(old_run, "matmul = \"auto\"\n", "");
  const fs::path eigen_run = Copy(dir, "eigen");
  RewriteConfigLine(eigen_run, "matmul = \"auto\"\n", "matmul = \"eigen\"\n");
  const fs::path auto_run = Copy(dir, "auto");
  for (const fs::path& run : {old_run, eigen_run, auto_run}) {
    const CliResult resumed = RunCli({"train", "--resume", run.string(), "-q"}, dir);
    ASSERT_EQ(resumed.exit_code, 0) << run << ": " << resumed.err;
  }
  EXPECT_EQ(DeterministicDigests(old_run), DeterministicDigests(eigen_run));
  if (nn::BlockedMatmulAvailable()) {
    // "auto" is the blocked kernel here, which rounds differently: the
    // comparison above could tell the two apart.
    EXPECT_NE(DeterministicDigests(auto_run), DeterministicDigests(eigen_run));
  }
  // An old run whose config.toml now asks for another kernel is refused.
  const fs::path edited = Copy(dir, "edited");
  RewriteConfigLine(edited, "matmul = \"auto\"\n", "");
  const std::string config = (edited / "config.toml").string();
  WriteAll(config, Replace(ReadAll(config), "[train]\n", "[train]\nmatmul = \"auto\"\n"));
  const CliResult refused = RunCli({"train", "--resume", edited.string(), "-q"}, dir);
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.err.find("matmul"), std::string::npos) << refused.err;
}

// "auto" and "fastest" pick a kernel by machine, so a run moved between
// machines may go on computing on another one: the resume says so, and the
// checkpoint and summary.json record the run as "mixed".
TEST_F(ResumeCli, AResumeOnAnotherKernelThanTheRunsSaysSoAndRecordsTheRunAsMixed) {
  TempDir dir;
  const std::string here = LoadOrFail((Base() / "checkpoint.bin").string()).log.matmul_kernel;
  ASSERT_FALSE(here.empty()) << "this build's checkpoints record the kernel";
  const auto rewrite_kernel = [](const fs::path& run, const std::string& kernel) {
    Checkpoint checkpoint = LoadOrFail((run / "checkpoint.bin").string());
    checkpoint.log.matmul_kernel = kernel;
    const Status saved = SaveCheckpoint((run / "checkpoint.bin").string(), checkpoint);
    ASSERT_TRUE(saved.ok()) << saved.message();
  };
  const auto summary_kernel = [](const fs::path& run) {
    return json::parse(ReadAll((run / "summary.json").string()))["matmul_kernel"].get<std::string>();
  };

  // Its earlier sessions, as another machine would have recorded them.
  const std::string elsewhere = here == "bf16" ? "blocked" : "bf16";
  const fs::path moved = Copy(dir, "moved");
  rewrite_kernel(moved, elsewhere);
  const CliResult resumed = RunCli({"train", "--resume", moved.string(), "-q"}, dir);
  ASSERT_EQ(resumed.exit_code, 0) << resumed.err;
  EXPECT_NE(resumed.err.find("note: "), std::string::npos) << resumed.err;
  EXPECT_NE(resumed.err.find("computed on the " + elsewhere + " kernel"), std::string::npos) << resumed.err;
  EXPECT_NE(resumed.err.find("this one computes on " + here), std::string::npos) << resumed.err;
  EXPECT_NE(resumed.err.find("bit for bit"), std::string::npos) << resumed.err;
  EXPECT_EQ(summary_kernel(moved), "mixed");
  EXPECT_EQ(LoadOrFail((moved / "checkpoint.bin").string()).log.matmul_kernel, "mixed");

  // A checkpoint that does not record it (as one read from format 4): a note, and this session's kernel from now.
  const fs::path unrecorded = Copy(dir, "unrecorded");
  rewrite_kernel(unrecorded, "");
  const CliResult old = RunCli({"train", "--resume", unrecorded.string(), "-q"}, dir);
  ASSERT_EQ(old.exit_code, 0) << old.err;
  EXPECT_NE(old.err.find("does not record which kernel"), std::string::npos) << old.err;
  EXPECT_EQ(summary_kernel(unrecorded), here);

  // The same kernel: nothing to say, and the run's own.
  const fs::path same = Copy(dir, "same");
  const CliResult plain = RunCli({"train", "--resume", same.string(), "-q"}, dir);
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  EXPECT_EQ(plain.err.find("note: "), std::string::npos) << plain.err;
  EXPECT_EQ(summary_kernel(same), here);
}

TEST_F(ResumeCli, InspectJsonListsTheEightSectionsInOrderWithTheirDigests) {
  const std::string path = (Base() / "checkpoint.bin").string();
  const Checkpoint checkpoint = LoadOrFail(path);
  TempDir dir;
  const CliResult r = RunCli({"inspect", Base().string(), "--json"}, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json report;
  ASSERT_NO_THROW(report = json::parse(r.out)) << r.out;
  EXPECT_EQ(report["file"], path);
  EXPECT_EQ(report["format_version"], kCheckpointVersion);
  EXPECT_EQ(report["matmul_kernel"], checkpoint.log.matmul_kernel);
  EXPECT_FALSE(checkpoint.log.matmul_kernel.empty());
  EXPECT_EQ(report["env"], "grid");
  EXPECT_EQ(report["iteration"], DataRows(ReadAll((Base() / "metrics.csv").string())));
  EXPECT_EQ(report["iteration"], 3);
  EXPECT_EQ(report["env_steps"], 3 * 16);
  EXPECT_EQ(report["sessions"], 3);
  EXPECT_EQ(report["networks"], 4);
  EXPECT_EQ(report["replay_size"], 3 * 16);
  const char* tags[] = {"CONF", "NETS", "OPTM", "RPLY", "RNGS", "ENVS", "LOOP", "RLOG"};
  ASSERT_EQ(report["sections"].size(), 8u);
  ASSERT_EQ(checkpoint.sections.size(), 8u);
  size_t offset = 12;
  for (size_t s = 0; s < 8; ++s) {
    SCOPED_TRACE(tags[s]);
    const json& section = report["sections"][s];
    EXPECT_EQ(section["tag"], tags[s]);
    EXPECT_EQ(section["offset"], offset);
    EXPECT_EQ(section["bytes"], checkpoint.sections[s].length);
    const std::string digest = section["digest"];
    EXPECT_EQ(digest.size(), 16u);
    EXPECT_EQ(digest, fmt::format("{:016x}", checkpoint.sections[s].digest));
    offset += 12 + checkpoint.sections[s].length;
  }
  EXPECT_EQ(offset + 8, ReadAll(path).size());

  // The file itself works as well as its directory; the table names every tag.
  const CliResult file = RunCli({"inspect", path, "--json"}, dir);
  EXPECT_EQ(file.out, r.out);
  const CliResult table = RunCli({"inspect", path}, dir);
  ASSERT_EQ(table.exit_code, 0) << table.err;
  for (const char* tag : tags) EXPECT_NE(table.out.find(tag), std::string::npos) << tag;
  EXPECT_NE(table.out.find(fmt::format("format version {}", kCheckpointVersion)), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("products on "), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("environment \"grid\""), std::string::npos) << table.out;
}

// ---- Signals ----

// A run long enough to be still running when the test has seen two rows of it,
// and short enough that a whole one takes well under a second.
std::vector<std::string> LongRunArgs(const std::string& out) {
  return {"train", kPreset, "--set", "algo.hidden_width=32", "--set", "replay.capacity=256", "--set",
          "algo.batch_size=32", "--set", "train.steps_per_iteration=32", "--set", "train.iterations=2000", "--set",
          "train.test_interval=50", "--set", "train.test_episodes=2", "--out", out, "-q"};
}
constexpr int kLongRunIterations = 2000;

// Starts the binary with stdout and stderr going to files; returns its pid.
pid_t Spawn(const std::vector<std::string>& args, const std::string& out_path, const std::string& err_path) {
  std::vector<std::string> argv_strings = {IMBUE_CLI_PATH};
  argv_strings.insert(argv_strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : argv_strings) argv.push_back(s.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    // Only async-signal-safe calls between fork and exec.
    const int in = ::open("/dev/null", O_RDONLY);
    const int out = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (in < 0 || out < 0 || err < 0) ::_exit(126);
    ::dup2(in, 0);
    ::dup2(out, 1);
    ::dup2(err, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

std::map<std::string, uint64_t> DeterministicDigests(const std::string& checkpoint_path) {
  std::map<std::string, uint64_t> digests;
  for (const CheckpointSection& s : LoadOrFail(checkpoint_path).sections) {
    if (s.tag != "RLOG") digests[s.tag] = s.digest;
  }
  return digests;
}

class SignalStop : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scratch_ = new TempDir();
    reference_ = new CliResult(RunCli(LongRunArgs((scratch_->path() / "reference").string()), *scratch_));
  }
  static void TearDownTestSuite() {
    delete reference_;
    delete scratch_;
  }
  void SetUp() override { ASSERT_EQ(reference_->exit_code, 0) << reference_->err; }
  static fs::path Reference() { return scratch_->path() / "reference"; }

  // Starts the long run, signals it once its metrics show two rows, checks the
  // clean stop, resumes it and compares the end with the uninterrupted run.
  void StopAndResume(int signal, const char* name) {
    TempDir dir;
    const fs::path run = dir.path() / "run";
    const std::string err_path = dir / "stderr";
    const pid_t pid = Spawn(LongRunArgs(run.string()), dir / "stdout", err_path);
    ASSERT_GT(pid, 0);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    int rows = 0;
    int status = 0;
    while (true) {
      rows = DataRows(ReadAll((run / "metrics.csv").string()));
      if (rows >= 2) break;
      const pid_t done = ::waitpid(pid, &status, WNOHANG);
      ASSERT_EQ(done, 0) << "the run ended before it showed two rows: " << ReadAll(err_path);
      if (std::chrono::steady_clock::now() > deadline) {
        ::kill(pid, SIGKILL);
        ::waitpid(pid, &status, 0);
        FAIL() << "no two rows of metrics.csv in 120 s";
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    ASSERT_EQ(::kill(pid, signal), 0) << std::strerror(errno);
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    const std::string err = ReadAll(err_path);
    ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << (WIFSIGNALED(status) ? WTERMSIG(status) : 0) << ": "
                                   << err;
    EXPECT_EQ(WEXITSTATUS(status), 128 + signal) << err;
    EXPECT_NE(err.find(name), std::string::npos) << err;
    EXPECT_NE(err.find("--resume"), std::string::npos) << err;
    EXPECT_NE(err.find(run.string()), std::string::npos) << err;

    // Stopped after a checkpoint of the iteration it was in, below the total.
    const Checkpoint stopped = LoadOrFail((run / "checkpoint.bin").string());
    EXPECT_GE(stopped.trainer.iteration, rows);
    EXPECT_LT(stopped.trainer.iteration, kLongRunIterations);
    EXPECT_EQ(DataRows(ReadAll((run / "metrics.csv").string())), stopped.trainer.iteration);
    EXPECT_FALSE(fs::exists(run / "summary.json"));
    std::cout << "[ signal ] " << name << " stopped the run after iteration " << stopped.trainer.iteration << " of "
              << kLongRunIterations << "\n";

    TempDir scratch;
    const CliResult resumed = RunCli({"train", "--resume", run.string(), "-q"}, scratch);
    ASSERT_EQ(resumed.exit_code, 0) << resumed.err;
    EXPECT_EQ(DeterministicDigests((run / "checkpoint.bin").string()),
              DeterministicDigests((Reference() / "checkpoint.bin").string()));
    EXPECT_EQ(DeterministicDigests((run / "checkpoint.bin").string()).size(), 7u);
    EXPECT_EQ(WithoutTimings(ReadAll((run / "metrics.csv").string())),
              WithoutTimings(ReadAll((Reference() / "metrics.csv").string())));
    EXPECT_EQ(ReadAll((run / "config.toml").string()), ReadAll((Reference() / "config.toml").string()));
    const json summary = json::parse(ReadAll((run / "summary.json").string()));
    EXPECT_EQ(summary["sessions"], 2);
    EXPECT_EQ(summary["env_steps"], json::parse(ReadAll((Reference() / "summary.json").string()))["env_steps"]);
  }

  static TempDir* scratch_;
  static CliResult* reference_;
};
TempDir* SignalStop::scratch_ = nullptr;
CliResult* SignalStop::reference_ = nullptr;

TEST_F(SignalStop, SigtermStopsWith143AfterACheckpointAndResumeEndsEqual) { StopAndResume(SIGTERM, "SIGTERM"); }

TEST_F(SignalStop, SigintStopsWith130AfterACheckpointAndResumeEndsEqual) { StopAndResume(SIGINT, "SIGINT"); }

}  // namespace
}  // namespace imbue
