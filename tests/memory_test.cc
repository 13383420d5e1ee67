// The memory estimate (train/memory.h): close to the peak resident memory of
// real `imbue train` processes and their resumes, for configs dominated by
// each part (networks, replay, update batch, batch-thread replicas); a config
// that cannot fit is refused naming its key before anything is written;
// --dry-run shows the estimate; and an allocation that fails anyway ends with
// exit 2.

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "imbue/config/config.h"
#include "imbue/train/memory.h"
#include "test_util.h"

#ifndef IMBUE_CLI_PATH
#error "IMBUE_CLI_PATH must name the imbue binary"
#endif

namespace imbue {
namespace {

namespace fs = std::filesystem;
using imbue::testing::CliResult;
using imbue::testing::RunCli;
using imbue::testing::TempDir;

const std::string kConfigs = std::string(IMBUE_SOURCE_DIR) + "/configs/";

std::vector<ConfigOverride> Overrides(const std::vector<std::string>& sets) {
  std::vector<ConfigOverride> overrides;
  for (const std::string& set : sets) {
    const size_t eq = set.find('=');
    overrides.push_back({set.substr(0, eq), set.substr(eq + 1)});
  }
  return overrides;
}

// Peak resident memory, in bytes, of one imbue process run to its end.
double PeakResidentBytesOf(std::vector<std::string> args) {
  std::vector<char*> argv;
  for (std::string& arg : args) argv.push_back(arg.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  int status = 0;
  struct rusage usage {};
  EXPECT_EQ(::wait4(pid, &status, 0, &usage), pid);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "imbue " << args[1] << " failed";
  return static_cast<double>(usage.ru_maxrss) * 1024;  // Linux reports KiB.
}

// The higher peak of `imbue train PRESET --set ...` run to its end (a full
// replay buffer, the final checkpoint written) and of a resume of that run
// (as after a kill between the final checkpoint and the summary: the
// checkpoint read back and restored into a fresh trainer).
double PeakResidentBytes(const std::string& preset, const std::vector<std::string>& sets, const TempDir& dir) {
  const std::string run = dir / "run";
  std::vector<std::string> train = {IMBUE_CLI_PATH, "train", kConfigs + preset, "--out", run, "--force", "-q"};
  for (const std::string& set : sets) train.insert(train.end(), {"--set", set});
  const double trained = PeakResidentBytesOf(train);
  fs::remove(fs::path(run) / "summary.json");
  const double resumed = PeakResidentBytesOf({IMBUE_CLI_PATH, "train", "--resume", run, "-q"});
  return std::max(trained, resumed);
}

TEST(MemoryEstimate, IsWithinAFifthOfThePeakOfRealRuns) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "a sanitizer's shadow memory is not the program's";
#endif
  struct Case {
    std::string label, preset;
    std::vector<std::string> sets;
    std::string dominant;  // The key of the estimate's largest part.
  };
  const std::vector<Case> cases = {
      {"replay", "paper-dual.toml",
       {"replay.capacity=131072", "train.steps_per_iteration=8192", "train.iterations=16",
        "train.updates_per_iteration=1", "algo.hidden_width=16"},
       "replay.capacity"},
      {"networks", "paper-dual.toml",
       {"algo.hidden_width=768", "algo.hidden_layers=3", "train.iterations=2", "train.updates_per_iteration=1"},
       "algo.hidden_width"},
      {"update batch", "paper-dual.toml",
       {"algo.batch_size=16384", "replay.capacity=16384", "train.steps_per_iteration=16384", "train.iterations=1",
        "train.updates_per_iteration=1", "algo.hidden_width=256"},
       "algo.batch_size"},
      {"batch-thread replicas", "paper-single.toml",
       {"train.batch_threads=4", "algo.hidden_width=768", "train.iterations=2", "train.updates_per_iteration=1"},
       "train.batch_threads"},
  };
  TempDir dir;
  // What the process holds whatever the config: the binary, its libraries, its threads.
  const double baseline = PeakResidentBytes(
      "paper-single.toml", {"algo.hidden_width=2", "replay.capacity=64", "algo.batch_size=8", "train.iterations=1",
                            "train.steps_per_iteration=64"},
      dir);
  for (const Case& c : cases) {
    SCOPED_TRACE(c.label);
    const StatusOr<RunConfig> config = LoadRunConfig(kConfigs + c.preset, Overrides(c.sets));
    ASSERT_TRUE(config.ok()) << config.message();
    const MemoryEstimate estimate = EstimateTrainingMemory(*config);
    const double measured = PeakResidentBytes(c.preset, c.sets, dir) - baseline;
    ASSERT_GT(measured, 32.0 * (1 << 20)) << "too small a case to measure";
    EXPECT_NEAR(estimate.total_bytes() / measured, 1.0, 0.2)
        << "estimate " << FormatBytes(estimate.total_bytes()) << ", measured " << FormatBytes(measured) << "\n"
        << DescribeMemory(estimate);
    EXPECT_EQ(estimate.largest().key, c.dominant) << DescribeMemory(estimate);
  }
}

TEST(MemoryEstimate, AConfigBeyondTheMachineIsRefusedNamingItsKeyAndWritesNothing) {
  TempDir dir;
  const std::string out = dir / "run";
  // A critic of 65536 x 65536 weights per layer: hundreds of GiB.
  const CliResult wide = RunCli({"train", kConfigs + "paper-single.toml", "--set", "algo.hidden_width=65536",
                                 "--set", "algo.hidden_layers=8", "--out", out, "-q"},
                                dir);
  EXPECT_EQ(wide.exit_code, 2) << wide.err;
  EXPECT_NE(wide.err.find("'algo.hidden_width'"), std::string::npos) << wide.err;
  EXPECT_NE(wide.err.find("more than this machine's"), std::string::npos) << wide.err;
  EXPECT_FALSE(fs::exists(out));
  const CliResult dry = RunCli({"train", kConfigs + "paper-single.toml", "--set", "algo.hidden_width=65536",
                                "--set", "algo.hidden_layers=8", "--dry-run"},
                               dir);
  EXPECT_EQ(dry.exit_code, 2) << dry.err;
}

TEST(MemoryEstimate, DryRunShowsEachPartWithItsKey) {
  TempDir dir;
  // 4M transitions of a few tens of bytes: about 1 GiB with the checkpoint's
  // copies, which any machine that runs the suite holds.
  const CliResult dry = RunCli({"train", kConfigs + "paper-single.toml", "--set", "replay.capacity=4194304",
                                "--dry-run"},
                               dir);
  ASSERT_EQ(dry.exit_code, 0) << dry.err;
  EXPECT_NE(dry.err.find("memory: about"), std::string::npos) << dry.err;
  // The largest part is listed first, sized by its key.
  const size_t first_part = dry.err.find('\n') + 1;
  const std::string largest = dry.err.substr(first_part, dry.err.find('\n', first_part) - first_part);
  EXPECT_NE(largest.find("replay.capacity"), std::string::npos) << dry.err;
  for (const char* part : {"replay buffer", "networks", "optimizer moments", "update batch", "checkpoint"}) {
    EXPECT_NE(dry.err.find(part), std::string::npos) << part << " missing: " << dry.err;
  }
  // stdout is still the config alone.
  EXPECT_TRUE(ParseRunConfig(dry.out, "dry-run output").ok());
}

// Past the estimate (a limit the machine's memory does not show, here
// RLIMIT_AS), an allocation that fails ends with a message and exit 2, and
// what the run had written stays readable.
TEST(MemoryEstimate, AFailedAllocationExitsTwoWithAMessage) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "sanitizers reserve address space far beyond any RLIMIT_AS";
#endif
  TempDir dir;
  const std::string command = "ulimit -v 400000; " + imbue::testing::Quote(IMBUE_CLI_PATH) + " train " +
                              imbue::testing::Quote(kConfigs + "paper-dual.toml") +
                              " --set algo.hidden_width=2048 --set algo.hidden_layers=3 --set train.iterations=1 --out " +
                              imbue::testing::Quote(dir / "run") + " -q 2>" + imbue::testing::Quote(dir / "err");
  const int status = std::system(("bash -c " + imbue::testing::Quote(command)).c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2);
  const std::string err = imbue::testing::ReadAll(dir / "err");
  EXPECT_NE(err.find("out of memory"), std::string::npos) << err;
  EXPECT_EQ(err.find("terminate"), std::string::npos) << err;
}

}  // namespace
}  // namespace imbue
