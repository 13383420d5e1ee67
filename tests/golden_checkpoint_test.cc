// The checkpoint's byte layout, pinned.
//
// - A synthetic checkpoint serializes to exactly the bytes of a file checked
//   in beside this test: a layout change without a version bump fails here.
//   (Regenerate with IMBUE_UPDATE_GOLDEN=1 only together with a new
//   kCheckpointVersion and a reader for the old one.)
// - The format-5 golden file still loads, as a run whose lambdas were all
//   the config's; the format-4 one as a run that does not say which kernel
//   computed; the format-3 one as a run the stopping rule never checked.
// - Format-2 run directories (written by an earlier binary, checked in
//   under tests/data/format2) load, map byte for byte into today's format,
//   and resume to the end.

#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>

#include "imbue/train/checkpoint.h"
#include "imbue/io/coding.h"
#include "imbue/train/run.h"
#include "imbue/train/trainer.h"
#include "test_util.h"
#include "train_state_util.h"

namespace imbue {
namespace {

namespace fs = std::filesystem;
using testing::ReadAll;
using testing::TempDir;
using testing::WriteAll;

const std::string kData = std::string(IMBUE_SOURCE_DIR) + "/tests/data";

// What format 4 appends to RLOG for a run the stopping rule never checked:
// three i64 counters, an f64, and an empty string (its u64 length).
constexpr size_t kFormat4RecordBytes = 3 * 8 + 8 + 8;
// What format 5 appends to RLOG for a log read from an older format: an
// empty kernel name (its u64 length).
constexpr size_t kFormat5RecordBytes = 8;
// What format 6 appends to LOOP: the agents' lambdas (a u64 count and an f64 each).
size_t Format6LambdaBytes(size_t agents) { return 8 + 8 * agents; }

// Every field set to a value that is not its default, so that each one shows in the bytes.
Checkpoint SyntheticCheckpoint() {
  Checkpoint c;
  c.config_toml = "name = \"golden\"\n";
  TrainerState& t = c.trainer;
  NetworkState network;
  network.shape = {2, 3, 1, 2, nn::OutputActivation::kSoftmax};
  network.parameters = Eigen::VectorXf::LinSpaced(7, -1.5f, 1.5f);
  t.networks = {network, network};
  t.networks[1].shape.output_activation = nn::OutputActivation::kIdentity;
  OptimizerState adam;
  adam.step = 42;
  adam.first_moment = Eigen::VectorXf::Constant(3, 0.25f);
  adam.second_moment = Eigen::VectorXf::Constant(3, 0.125f);
  t.optimizers = {adam};
  t.replay.capacity = 4;
  t.replay.size = 2;
  t.replay.next = 2;
  t.replay.observations = Eigen::MatrixXf::Constant(3, 2, 1.0f);
  t.replay.actions = Eigen::MatrixXf::Constant(2, 2, 0.5f);
  t.replay.rewards = Eigen::MatrixXf::Constant(1, 2, -1.0f);
  t.replay.next_observations = Eigen::MatrixXf::Constant(3, 2, 2.0f);
  t.replay.next_arrived = Eigen::MatrixXf::Zero(1, 2);
  t.noise_rng = {{1, 2, 3, 4}, 0.5, true};
  t.sample_rng = {{5, 6, 7, 8}, 0.0, false};
  t.env_kind = "golden-env";
  t.environments = std::string("\x01\x02\x03\x04", 4);
  t.iteration = 7;
  t.env_steps = 70;
  t.episodes = 3;
  t.episode_returns = {-1.25, 2.5};
  t.lambdas = {0.75, 3.5};
  c.log.metrics_csv = "iteration\n1\n";
  c.log.train_returns = {-3.0, -2.0};
  c.log.last_test_return = -1.0;
  c.log.rollout_seconds = 0.5;
  c.log.update_seconds = 0.25;
  c.log.wall_seconds = 1.0;
  c.log.sessions = 2;
  c.log.checks = 5;
  c.log.passing_checks = 2;
  c.log.stopped_at = 7;
  c.log.check_seconds = 0.125;
  c.log.last_check = "{\"passed\":true}";
  c.log.matmul_kernel = "bf16";
  return c;
}

TEST(GoldenCheckpoint, TheLayoutIsPinnedToItsVersion) {
  const std::string golden_path = kData + "/golden/format6-synthetic.bin";
  const std::string bytes = SerializeCheckpoint(SyntheticCheckpoint());
  if (std::getenv("IMBUE_UPDATE_GOLDEN") != nullptr) WriteAll(golden_path, bytes);
  ASSERT_EQ(kCheckpointVersion, 6u) << "a new format version: check in a golden file for it, and keep a test "
                                       "that version 6 files still load";
  const std::string golden = ReadAll(golden_path);
  ASSERT_EQ(bytes.size(), golden.size()) << "the checkpoint layout changed without a version bump";
  EXPECT_TRUE(bytes == golden) << "the checkpoint layout changed without a version bump";

  Checkpoint parsed;
  ASSERT_TRUE(ParseCheckpoint(golden, &parsed).ok());
  const Checkpoint synthetic = SyntheticCheckpoint();
  EXPECT_EQ(parsed.format_version, 6u);
  // Format 6's addition: the agents' lambdas, at the end of LOOP.
  EXPECT_EQ(parsed.trainer.lambdas, synthetic.trainer.lambdas);
  // Format 5's addition: the products' kernel, at the end of RLOG.
  EXPECT_EQ(parsed.log.matmul_kernel, "bf16");
  // Format 4's: the stopping rule's record.
  EXPECT_EQ(parsed.log.checks, 5);
  EXPECT_EQ(parsed.log.passing_checks, 2);
  EXPECT_EQ(parsed.log.stopped_at, 7);
  EXPECT_EQ(parsed.log.check_seconds, 0.125);
  EXPECT_EQ(parsed.log.last_check, synthetic.log.last_check);
  EXPECT_EQ(parsed.config_toml, synthetic.config_toml);
  EXPECT_EQ(parsed.trainer.env_kind, "golden-env");
  EXPECT_EQ(parsed.trainer.environments, synthetic.trainer.environments);
  EXPECT_EQ(parsed.trainer.networks[0].parameters, synthetic.trainer.networks[0].parameters);
  EXPECT_EQ(parsed.trainer.optimizers[0].step, 42);
  EXPECT_EQ(parsed.trainer.episode_returns, synthetic.trainer.episode_returns);
  EXPECT_EQ(parsed.log.sessions, 2);
  // The environments' bytes start right after the kind string in section ENVS.
  const CheckpointSection& envs = parsed.sections[5];
  EXPECT_EQ(envs.tag, "ENVS");
  EXPECT_EQ(parsed.trainer.environments_offset, envs.offset + 12 + 8 + std::string("golden-env").size());
  EXPECT_EQ(golden.substr(parsed.trainer.environments_offset, 4), synthetic.trainer.environments);
}

// The format-5 file this test pinned before format 6 (the same synthetic
// checkpoint, without the lambdas) still reads, as a run whose lambdas are
// the config's.
TEST(GoldenCheckpoint, Format5StillLoadsWithoutLambdas) {
  const std::string golden = ReadAll(kData + "/golden/format5-synthetic.bin");
  Checkpoint parsed;
  parsed.trainer.lambdas = {9.0};  // Reset by the reader, not left over.
  const Status status = ParseCheckpoint(golden, &parsed);
  ASSERT_TRUE(status.ok()) << status.message();
  const Checkpoint synthetic = SyntheticCheckpoint();
  EXPECT_EQ(parsed.format_version, 5u);
  EXPECT_TRUE(parsed.trainer.lambdas.empty());
  EXPECT_EQ(parsed.log.matmul_kernel, "bf16");
  EXPECT_EQ(parsed.trainer.episode_returns, synthetic.trainer.episode_returns);
  // Written again, it is today's format with no lambdas: the format-5 LOOP, then an empty vector.
  Checkpoint rewritten;
  ASSERT_TRUE(ParseCheckpoint(SerializeCheckpoint(parsed), &rewritten).ok());
  EXPECT_EQ(rewritten.format_version, kCheckpointVersion);
  EXPECT_EQ(rewritten.sections[6].tag, "LOOP");
  EXPECT_EQ(rewritten.sections[6].length, parsed.sections[6].length + Format6LambdaBytes(0));
}

// The format-4 file this test pinned before format 5 (the same synthetic
// checkpoint, without the kernel) still reads, as a run that does not say
// which kernel its sessions computed on.
TEST(GoldenCheckpoint, Format4StillLoadsWithoutAKernel) {
  const std::string golden = ReadAll(kData + "/golden/format4-synthetic.bin");
  Checkpoint parsed;
  parsed.log.matmul_kernel = "eigen";  // Reset by the reader, not left over.
  const Status status = ParseCheckpoint(golden, &parsed);
  ASSERT_TRUE(status.ok()) << status.message();
  const Checkpoint synthetic = SyntheticCheckpoint();
  EXPECT_EQ(parsed.format_version, 4u);
  EXPECT_TRUE(parsed.log.matmul_kernel.empty());
  EXPECT_EQ(parsed.log.stopped_at, 7);
  EXPECT_EQ(parsed.log.last_check, synthetic.log.last_check);
  EXPECT_EQ(parsed.trainer.networks[0].parameters, synthetic.trainer.networks[0].parameters);
  // Written again, it is today's format with an empty kernel: the format-4 bytes, then its length.
  Checkpoint rewritten;
  ASSERT_TRUE(ParseCheckpoint(SerializeCheckpoint(parsed), &rewritten).ok());
  EXPECT_EQ(rewritten.format_version, kCheckpointVersion);
  EXPECT_EQ(rewritten.sections[7].length, parsed.sections[7].length + kFormat5RecordBytes);
}

// The format-3 file this test pinned before format 4 (the same synthetic
// checkpoint, without the stopping rule's record) still reads, as a run the
// rule never checked.
TEST(GoldenCheckpoint, Format3StillLoadsWithoutAStopRecord) {
  const std::string golden = ReadAll(kData + "/golden/format3-synthetic.bin");
  Checkpoint parsed;
  parsed.log.checks = 99;  // Reset by the reader, not left over.
  const Status status = ParseCheckpoint(golden, &parsed);
  ASSERT_TRUE(status.ok()) << status.message();
  const Checkpoint synthetic = SyntheticCheckpoint();
  EXPECT_EQ(parsed.format_version, 3u);
  EXPECT_EQ(parsed.config_toml, synthetic.config_toml);
  EXPECT_EQ(parsed.trainer.environments, synthetic.trainer.environments);
  EXPECT_EQ(parsed.trainer.networks[0].parameters, synthetic.trainer.networks[0].parameters);
  EXPECT_EQ(parsed.log.metrics_csv, synthetic.log.metrics_csv);
  EXPECT_EQ(parsed.log.sessions, 2);
  EXPECT_EQ(parsed.log.checks, 0);
  EXPECT_EQ(parsed.log.passing_checks, 0);
  EXPECT_EQ(parsed.log.stopped_at, 0);
  EXPECT_EQ(parsed.log.check_seconds, 0.0);
  EXPECT_TRUE(parsed.log.last_check.empty());
  // Written again, it is today's format with empty records: the format-3 bytes, then the records.
  Checkpoint rewritten;
  ASSERT_TRUE(ParseCheckpoint(SerializeCheckpoint(parsed), &rewritten).ok());
  EXPECT_EQ(rewritten.format_version, kCheckpointVersion);
  const CheckpointSection& old_log = parsed.sections[7];
  const CheckpointSection& new_log = rewritten.sections[7];
  EXPECT_EQ(new_log.tag, "RLOG");
  EXPECT_EQ(new_log.length, old_log.length + kFormat4RecordBytes + kFormat5RecordBytes);
}

class Format2Run : public ::testing::TestWithParam<const char*> {};

TEST_P(Format2Run, LoadsAndMapsByteForByteIntoTodaysFormat) {
  const std::string dir = kData + "/format2/" + GetParam();
  Checkpoint old_format;
  ASSERT_TRUE(LoadCheckpoint(dir + "/checkpoint.bin", &old_format).ok());
  EXPECT_EQ(old_format.format_version, 2u);
  EXPECT_EQ(old_format.trainer.env_kind, "grid");
  StatusOr<RunConfig> config = LoadRunDirectoryConfig(dir);
  ASSERT_TRUE(config.ok()) << config.message();
  Trainer trainer(*config);
  const Status restored = trainer.RestoreState(old_format.trainer);
  ASSERT_TRUE(restored.ok()) << restored.message();

  Checkpoint new_format;
  new_format.config_toml = old_format.config_toml;
  trainer.CaptureState(&new_format.trainer);
  new_format.log = old_format.log;
  Checkpoint reparsed;
  ASSERT_TRUE(ParseCheckpoint(SerializeCheckpoint(new_format), &reparsed).ok());
  EXPECT_EQ(reparsed.format_version, kCheckpointVersion);
  ASSERT_EQ(reparsed.sections.size(), old_format.sections.size());
  for (size_t s = 0; s < reparsed.sections.size(); ++s) {
    const CheckpointSection& a = old_format.sections[s];
    const CheckpointSection& b = reparsed.sections[s];
    if (a.tag == "ENVS") {
      // Format 3 adds the kind ("grid": u64 length + 4 bytes) before the grid's own unchanged bytes.
      EXPECT_EQ(b.length, a.length + 12);
      EXPECT_EQ(reparsed.trainer.environments, old_format.trainer.environments);
    } else if (a.tag == "RLOG") {
      // Formats 4 and 5 append the stopping rule's record (none for these
      // runs) and the kernel (not recorded) to the unchanged log.
      EXPECT_EQ(b.length, a.length + kFormat4RecordBytes + kFormat5RecordBytes);
      EXPECT_TRUE(testing::SameLog(reparsed.log, old_format.log));
      EXPECT_EQ(reparsed.log.checks, 0);
    } else if (a.tag == "LOOP") {
      // Format 6 appends the agents' lambdas, the config's for these runs.
      EXPECT_EQ(b.length, a.length + Format6LambdaBytes(config->agents.size()));
      EXPECT_EQ(reparsed.trainer.episode_returns, old_format.trainer.episode_returns);
      ASSERT_EQ(reparsed.trainer.lambdas.size(), config->agents.size());
      for (size_t i = 0; i < config->agents.size(); ++i) EXPECT_EQ(reparsed.trainer.lambdas[i], config->agents[i].lambda);
    } else {
      EXPECT_EQ(a.length, b.length) << a.tag;
      EXPECT_EQ(a.digest, b.digest) << a.tag;
    }
  }
}

// The run the previous binary stopped at iteration 5 resumes to its end; on
// the build the previous binary was (Release, -march=native on an AVX-512 CPU,
// no sanitizer: scripts/build.sh), exactly as it resumed it. Other builds
// (the sanitizers' RelWithDebInfo, a portable one) round differently.
TEST_P(Format2Run, ResumesToTheEndAsThePreviousBinaryDid) {
  TempDir scratch;
  const std::string dir = scratch / "run";
  fs::copy(kData + "/format2/" + GetParam(), dir, fs::copy_options::recursive);
  const StatusOr<TrainOutcome> resumed = ResumeRunDirectory(dir);
  ASSERT_TRUE(resumed.ok()) << resumed.message();
  EXPECT_EQ(resumed->resumed_from, 5);
  EXPECT_EQ(resumed->iteration, 3000);
  Checkpoint final_state;
  ASSERT_TRUE(LoadCheckpoint(dir + "/checkpoint.bin", &final_state).ok());
  EXPECT_EQ(final_state.format_version, kCheckpointVersion);
  EXPECT_TRUE(fs::exists(dir + "/summary.json"));
#if defined(IMBUE_REFERENCE_BUILD) && defined(__AVX512F__)
  // Digests of the previous binary's resumed run: NETS, OPTM, RPLY, RNGS, LOOP.
  // LOOP's is format 6's: the format-5 binary's bytes (f9235c629eb5740a,
  // 66a2bda7ee49bfeb) and the config's lambdas after them; the other four
  // are the format-5 binary's own, unchanged.
  const std::map<std::string, std::vector<std::string>> previous = {
      {"single", {"f6fd53e0760ca2e1", "da2ea64c242094c5", "acbb540e058f64d2", "c5d389173a4b3c4d", "a09c86fab208a777"}},
      {"dual", {"074b99d69743af3c", "6cbbadd206dce4a2", "983f5c7376749f45", "b4bc53d28d974477", "0776159279d97dea"}}};
  const std::vector<std::string>& expected = previous.at(GetParam());
  const std::vector<size_t> compared = {1, 2, 3, 4, 6};
  for (size_t k = 0; k < compared.size(); ++k) {
    const CheckpointSection& section = final_state.sections[compared[k]];
    EXPECT_EQ(fmt::format("{:016x}", section.digest), expected[k]) << section.tag;
  }
#endif
}

INSTANTIATE_TEST_SUITE_P(OneAndTwoAgents, Format2Run, ::testing::Values("single", "dual"));

}  // namespace
}  // namespace imbue
