// The checkpoint format (train/checkpoint.h): a real training state round-trips
// byte for byte; every truncation, every single-bit flip and each deliberate
// structural corruption is rejected with a message that says where; random
// corruptions behind the checksum never crash the parser or RestoreState; a
// checkpoint of another architecture is refused before anything is copied;
// a checkpoint streamed from a live trainer is the serialized bytes whatever
// the chunk, and a failed write names the file and keeps the old one.

#include "imbue/train/checkpoint.h"

#include <sys/resource.h>

#include <csignal>
#include <cstdint>
#include <cstring>
#include <functional>
#include <iostream>
#include <iterator>
#include <limits>
#include <filesystem>
#include <map>
#include <optional>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "imbue/config/config.h"
#include "imbue/train/run.h"
#include "imbue/train/trainer.h"
#include "test_util.h"
#include "train_state_util.h"

namespace imbue {
namespace {

using imbue::testing::Capture;
using imbue::testing::SameBits;
using imbue::testing::SameLog;
using imbue::testing::SameState;
using imbue::testing::SmallPreset;
using imbue::testing::TempDir;

constexpr const char* kTags[] = {"CONF", "NETS", "OPTM", "RPLY", "RNGS", "ENVS", "LOOP", "RLOG"};
constexpr size_t kFrameBytes = 12;  // Tag and u64 length.

// A checkpoint as the run directory writes it: the trainer after `iterations`
// iterations and the log those iterations produced.
Checkpoint MakeCheckpoint(const RunConfig& config, int iterations) {
  Trainer trainer(config);
  RunLog log;
  log.metrics_csv = MetricsHeader(config.env_spec()) + "\n";
  log.last_test_return = std::numeric_limits<double>::quiet_NaN();
  for (int it = 0; it < iterations; ++it) {
    const IterationMetrics& m = trainer.RunIteration();
    EXPECT_TRUE(m.divergence.empty()) << m.divergence;
    log.metrics_csv += MetricsRow(m) + "\n";
    log.train_returns.push_back(m.train_return);
    if (m.test_return) log.last_test_return = *m.test_return;
    log.rollout_seconds += m.rollout_seconds;
    log.update_seconds += m.update_seconds;
  }
  log.wall_seconds = 1.25;
  log.sessions = 2;
  log.matmul_kernel = "blocked";
  Checkpoint checkpoint;
  checkpoint.config_toml = RunConfigToToml(config);
  trainer.CaptureState(&checkpoint.trainer);
  checkpoint.log = log;
  return checkpoint;
}

// The smallest real training state: networks of one hidden layer of width 2,
// a replay of 20 transitions holding 16.
RunConfig TinyConfig(const std::string& preset) {
  return SmallPreset(preset, {{"algo.hidden_width", "2"},
                              {"algo.hidden_layers", "1"},
                              {"replay.capacity", "20"},
                              {"algo.batch_size", "8"},
                              {"train.steps_per_iteration", "8"},
                              {"train.iterations", "4"},
                              {"train.test_interval", "1"},
                              {"train.test_episodes", "1"},
                              {"train.agent_threads", "1"}});
}

const std::string& TinyBytes() {
  static const std::string bytes = SerializeCheckpoint(MakeCheckpoint(TinyConfig("paper-single.toml"), 2));
  return bytes;
}

// Replaces the trailing checksum with the right one for the bytes before it.
std::string Reseal(std::string bytes) {
  const uint64_t hash = HashBytes(std::string_view(bytes).substr(0, bytes.size() - 8));
  std::memcpy(&bytes[bytes.size() - 8], &hash, sizeof(hash));
  return bytes;
}

template <class T>
void Poke(std::string& bytes, size_t offset, T value) {
  ASSERT_LE(offset + sizeof(T), bytes.size());
  std::memcpy(&bytes[offset], &value, sizeof(T));
}

std::vector<CheckpointSection> SectionsOf(const std::string& bytes) {
  Checkpoint parsed;
  const Status status = ParseCheckpoint(bytes, &parsed);
  EXPECT_TRUE(status.ok()) << status.message();
  return parsed.sections;
}

// The first "byte N" the message names.
std::optional<size_t> ByteNamed(const std::string& message) {
  static const std::regex pattern(R"(\bbyte (\d+))");
  std::smatch match;
  if (!std::regex_search(message, match, pattern)) return std::nullopt;
  return std::stoull(match[1].str());
}

std::string ParseError(const std::string& bytes, bool verify_checksum = true) {
  Checkpoint parsed;
  const Status status = ParseCheckpoint(bytes, &parsed, verify_checksum);
  if (status.ok()) return "";
  const std::string& error = status.message();
  EXPECT_FALSE(error.empty()) << "rejected without a message";
  return error.empty() ? "(no message)" : error;
}

TEST(Checkpoint, RoundTripOfARealDualAgentStateIsByteIdenticalAndEveryFieldEqual) {
  const RunConfig config = SmallPreset("paper-dual.toml", {{"train.agent_threads", "2"}});
  ASSERT_EQ(config.num_agents(), 2);
  const Checkpoint original = MakeCheckpoint(config, 5);
  // The state is a real one: updates ran, episodes ended, the generators moved.
  ASSERT_EQ(original.trainer.networks.size(), 8u);
  ASSERT_EQ(original.trainer.optimizers.size(), 4u);
  EXPECT_GT(original.trainer.optimizers[0].step, 0);
  EXPECT_GT(original.trainer.episodes, 0);
  EXPECT_EQ(original.trainer.replay.size, 5 * 16);

  const std::string bytes = SerializeCheckpoint(original);
  ASSERT_GE(bytes.size(), 12u);
  EXPECT_EQ(bytes.substr(0, 8), "IMBUECKP");
  uint32_t version = 0;
  std::memcpy(&version, bytes.data() + 8, sizeof(version));
  EXPECT_EQ(version, 6u);
  EXPECT_EQ(version, kCheckpointVersion);
  uint64_t stored_hash = 0;
  std::memcpy(&stored_hash, bytes.data() + bytes.size() - 8, sizeof(stored_hash));
  EXPECT_EQ(stored_hash, HashBytes(std::string_view(bytes).substr(0, bytes.size() - 8)));

  Checkpoint parsed;
  const Status parse = ParseCheckpoint(bytes, &parsed);
  ASSERT_TRUE(parse.ok()) << parse.message();
  EXPECT_EQ(parsed.format_version, 6u);
  EXPECT_EQ(parsed.trainer.env_kind, "grid");
  EXPECT_EQ(SerializeCheckpoint(parsed), bytes);
  EXPECT_EQ(parsed.config_toml, original.config_toml);
  EXPECT_TRUE(SameState(parsed.trainer, original.trainer));
  EXPECT_TRUE(SameLog(parsed.log, original.log));
  EXPECT_TRUE(std::isnan(parsed.log.train_returns[0]));  // NaN where no episode ended survives.

  // The sections: in order, back to back, ending at the checksum, each digest the payload's hash.
  ASSERT_EQ(parsed.sections.size(), 8u);
  size_t offset = 12;
  for (size_t s = 0; s < 8; ++s) {
    SCOPED_TRACE(kTags[s]);
    const CheckpointSection& section = parsed.sections[s];
    EXPECT_EQ(section.tag, kTags[s]);
    EXPECT_EQ(section.offset, offset);
    EXPECT_EQ(bytes.substr(offset, 4), kTags[s]);
    uint64_t length = 0;
    std::memcpy(&length, bytes.data() + offset + 4, sizeof(length));
    EXPECT_EQ(section.length, length);
    EXPECT_EQ(section.digest, HashBytes(std::string_view(bytes).substr(offset + kFrameBytes, length)));
    offset += kFrameBytes + length;
  }
  EXPECT_EQ(offset, bytes.size() - 8);

  // Through a file.
  TempDir dir;
  const Status saved = SaveCheckpoint(dir / "checkpoint.bin", original);
  ASSERT_TRUE(saved.ok()) << saved.message();
  EXPECT_EQ(imbue::testing::ReadAll(dir / "checkpoint.bin"), bytes);
  Checkpoint loaded;
  const Status load = LoadCheckpoint(dir / "checkpoint.bin", &loaded);
  ASSERT_TRUE(load.ok()) << load.message();
  EXPECT_TRUE(SameState(loaded.trainer, original.trainer));
  EXPECT_TRUE(SameLog(loaded.log, original.log));
}

// Before its first iteration: an empty replay, whose matrices have rows but no columns.
// What training writes (straight from the trainer's memory, through a chunk
// buffer, hashed as it goes) is what SerializeCheckpoint makes of a copy of the
// same state: with chunks smaller than a field, than a frame, than an array,
// and larger than the file.
TEST(Checkpoint, StreamedFromALiveTrainerItIsTheSerializedBytesWhateverTheChunk) {
  const RunConfig config = SmallPreset("paper-dual.toml", {{"train.agent_threads", "2"}});
  const Checkpoint copied = MakeCheckpoint(config, 3);
  const std::string bytes = SerializeCheckpoint(copied);
  Trainer trainer(config);
  for (int it = 0; it < 3; ++it) trainer.RunIteration();
  TempDir dir;
  const std::string path = dir / "checkpoint.bin";
  for (size_t chunk : {size_t{1}, size_t{5}, size_t{12}, size_t{4096}, kCheckpointChunkBytes, size_t{1} << 30}) {
    SCOPED_TRACE(chunk);
    const Status saved = SaveCheckpoint(path, CheckpointView{copied.config_toml, trainer.ViewState(), copied.log}, chunk);
    ASSERT_TRUE(saved.ok()) << saved.message();
    EXPECT_EQ(imbue::testing::ReadAll(path), bytes);
  }
  // Nothing but the file is left in the directory.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), std::filesystem::directory_iterator()), 1);
}

// A write that fails part-way (here the file-size limit, as a full disk would)
// names the file and why, leaves the checkpoint already there as it was, and
// leaves no temporary file behind.
TEST(Checkpoint, AWriteThatFailsPartWayNamesTheFileAndKeepsTheOldOne) {
  const RunConfig config = SmallPreset("paper-dual.toml");
  const Checkpoint older = MakeCheckpoint(config, 1);
  const Checkpoint newer = MakeCheckpoint(config, 2);
  TempDir dir;
  const std::string path = dir / "checkpoint.bin";
  ASSERT_TRUE(SaveCheckpoint(path, older).ok());
  const std::string older_bytes = imbue::testing::ReadAll(path);

  struct rlimit saved_limit {};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &saved_limit), 0);
  struct rlimit limit = saved_limit;
  limit.rlim_cur = older_bytes.size() / 2;
  const auto saved_handler = std::signal(SIGXFSZ, SIG_IGN);  // write(2) fails with EFBIG instead.
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &limit), 0);
  const Status failed = SaveCheckpoint(path, newer);
  ::setrlimit(RLIMIT_FSIZE, &saved_limit);
  std::signal(SIGXFSZ, saved_handler);

  ASSERT_FALSE(failed.ok());
  EXPECT_NE(failed.message().find(path), std::string::npos) << failed.message();
  EXPECT_NE(failed.message().find("write failed"), std::string::npos) << failed.message();
  EXPECT_EQ(imbue::testing::ReadAll(path), older_bytes);
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), std::filesystem::directory_iterator()), 1);

  const Status missing = SaveCheckpoint(dir / "no-such-directory/checkpoint.bin", newer);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find("no-such-directory"), std::string::npos) << missing.message();
}

TEST(Checkpoint, AStateBeforeTheFirstIterationRoundTrips) {
  for (const char* preset : {"paper-single.toml", "paper-dual.toml"}) {
    SCOPED_TRACE(preset);
    const RunConfig config = SmallPreset(preset);
    const Checkpoint original = MakeCheckpoint(config, 0);
    ASSERT_EQ(original.trainer.replay.size, 0);
    ASSERT_GT(original.trainer.replay.next_observations.rows(), 0);
    const std::string bytes = SerializeCheckpoint(original);
    Checkpoint parsed;
    const Status parse = ParseCheckpoint(bytes, &parsed);
    ASSERT_TRUE(parse.ok()) << parse.message();
    EXPECT_EQ(SerializeCheckpoint(parsed), bytes);
    EXPECT_TRUE(SameState(parsed.trainer, original.trainer));
    EXPECT_EQ(parsed.trainer.replay.next_arrived.rows(), config.num_agents());
    EXPECT_EQ(parsed.trainer.replay.next_arrived.cols(), 0);
    Trainer fresh(config);
    const Status restore = fresh.RestoreState(parsed.trainer);
    EXPECT_TRUE(restore.ok()) << restore.message();
  }
}

// Every limit of the reader is one the config reader enforces first: the
// largest agent count a config accepts writes a checkpoint that reads back
// and restores (4 networks per agent, the reader's most).
TEST(Checkpoint, TheLargestAcceptedAgentCountRoundTrips) {
  std::string text = "[env]\nkind = \"grid\"\nobservation = \"heading\"\n";
  for (int i = 0; i < kMaxConfigAgents; ++i) text += "[[agents]]\nprior = [0.2, 0.4, 0.4]\n";
  text += "[algo]\nhidden_width = 1\nhidden_layers = 1\nbatch_size = 1\n[replay]\ncapacity = 2\n";
  text += "[train]\niterations = 1\nsteps_per_iteration = 1\n";
  const StatusOr<RunConfig> config = ParseRunConfig(text, "largest.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  ASSERT_EQ(config->num_agents(), kMaxConfigAgents);
  const Checkpoint original = MakeCheckpoint(*config, 0);
  ASSERT_EQ(original.trainer.networks.size(), 4u * kMaxConfigAgents);
  const std::string bytes = SerializeCheckpoint(original);
  Checkpoint parsed;
  const Status parse = ParseCheckpoint(bytes, &parsed);
  ASSERT_TRUE(parse.ok()) << parse.message();
  Trainer fresh(*config);
  const Status restore = fresh.RestoreState(parsed.trainer);
  EXPECT_TRUE(restore.ok()) << restore.message();
}

TEST(Checkpoint, TruncationAtEveryByteIsRejectedNamingIt) {
  const std::string& bytes = TinyBytes();
  int cases = 0;
  for (size_t length = 0; length < bytes.size(); ++length) {
    const std::string error = ParseError(bytes.substr(0, length));
    ASSERT_FALSE(error.empty()) << "a checkpoint cut to " << length << " of " << bytes.size() << " bytes parsed";
    ASSERT_NE(error.find("truncated"), std::string::npos) << length << ": " << error;
    ++cases;
  }
  EXPECT_EQ(cases, static_cast<int>(bytes.size()));
  RecordProperty("truncations", cases);
  std::cout << "[ checkpoint ] " << cases << " truncations rejected (file of " << bytes.size() << " bytes)\n";
}

TEST(Checkpoint, EverySingleBitFlipIsRejected) {
  const std::string& bytes = TinyBytes();
  std::map<std::string, int> kinds;
  int cases = 0;
  std::string flipped = bytes;
  for (size_t offset = 0; offset < bytes.size(); ++offset) {
    for (int bit = 0; bit < 8; ++bit) {
      flipped[offset] = static_cast<char>(bytes[offset] ^ (1 << bit));
      const std::string error = ParseError(flipped);
      flipped[offset] = bytes[offset];
      ASSERT_FALSE(error.empty()) << "flipping bit " << bit << " of byte " << offset << " went unnoticed";
      ASSERT_TRUE(ByteNamed(error).has_value()) << error;
      ++cases;
      const char* kind = error.find("checksum") != std::string::npos ? "checksum"
                         : error.find("magic") != std::string::npos  ? "magic"
                         : error.find("version") != std::string::npos ? "version"
                                                                      : "frame";
      ++kinds[kind];
    }
  }
  EXPECT_EQ(cases, static_cast<int>(8 * bytes.size()));
  EXPECT_EQ(kinds["magic"], 64);
  // Two flips turn version 6 into others this build reads (bit 1: 4, bit 2:
  // 2), which the checksum rejects, as it does any readable version written
  // over it without resealing; the other 30 name the version.
  EXPECT_EQ(kinds["version"], 30);
  for (const char older : {2, 3, 4, 5}) {
    flipped[8] = older;
    const std::string to_older = ParseError(flipped);
    EXPECT_NE(to_older.find("checksum"), std::string::npos) << to_older;
  }
  flipped[8] = bytes[8];
  RecordProperty("bit_flips", cases);
  std::cout << "[ checkpoint ] " << cases << " bit flips rejected:";
  for (const auto& [kind, count] : kinds) std::cout << " " << kind << " " << count;
  std::cout << "\n";
}

TEST(Checkpoint, AKernelNameThisBuildDoesNotKnowIsRejectedNamingIt) {
  Checkpoint checkpoint = MakeCheckpoint(SmallPreset("paper-single.toml"), 1);
  for (const char* name : {"eigen", "blocked", "bf16", "mixed", ""}) {
    checkpoint.log.matmul_kernel = name;
    EXPECT_EQ(ParseError(SerializeCheckpoint(checkpoint)), "") << name;
  }
  checkpoint.log.matmul_kernel = "fp8";
  const std::string error = ParseError(SerializeCheckpoint(checkpoint));
  EXPECT_NE(error.find("\"fp8\""), std::string::npos) << error;
  EXPECT_NE(error.find("kernel"), std::string::npos) << error;
  EXPECT_TRUE(ByteNamed(error).has_value()) << error;
}

TEST(Checkpoint, WrongMagicIsRejectedAtByteZero) {
  std::string bytes = TinyBytes();
  bytes[0] = 'X';
  for (const std::string& candidate : {bytes, Reseal(bytes)}) {
    const std::string error = ParseError(candidate);
    EXPECT_NE(error.find("magic"), std::string::npos) << error;
    EXPECT_EQ(ByteNamed(error), 0u) << error;
  }
  // Not a checkpoint at all, but long enough.
  const std::string error = ParseError(std::string(TinyBytes().size(), 'a'));
  EXPECT_NE(error.find("not an imbue checkpoint"), std::string::npos) << error;
}

TEST(Checkpoint, OtherFormatVersionsAreRejectedNamingThem) {
  std::string v1 = TinyBytes();
  Poke<uint32_t>(v1, 8, 1);
  std::string error = ParseError(Reseal(v1));
  EXPECT_NE(error.find("version 1"), std::string::npos) << error;
  EXPECT_NE(error.find("only the networks"), std::string::npos) << error;  // Model-only: cannot be resumed.
  EXPECT_EQ(ByteNamed(error), 8u) << error;

  std::string v7 = TinyBytes();
  Poke<uint32_t>(v7, 8, 7);
  error = ParseError(Reseal(v7));
  EXPECT_NE(error.find("version 7"), std::string::npos) << error;
  EXPECT_NE(error.find("reads versions 2 to 6"), std::string::npos) << error;
  EXPECT_EQ(error.find("only the networks"), std::string::npos) << error;
  EXPECT_EQ(ByteNamed(error), 8u) << error;

  std::string v0 = TinyBytes();
  Poke<uint32_t>(v0, 8, 0);
  error = ParseError(Reseal(v0));
  EXPECT_NE(error.find("version 0"), std::string::npos) << error;
  EXPECT_NE(error.find("reads versions 2 to 6"), std::string::npos) << error;
  EXPECT_EQ(ByteNamed(error), 8u) << error;
}

TEST(Checkpoint, TrailingBytesAreRejected) {
  const std::string& bytes = TinyBytes();
  const size_t body_end = bytes.size() - 8;
  // After the checksum: the checksum no longer sits at the end.
  EXPECT_FALSE(ParseError(bytes + "junk!").empty());
  // Between the last section and the checksum, resealed so that only they are wrong.
  const std::string sealed = Reseal(bytes.substr(0, body_end) + "junk!" + std::string(8, '\0'));
  const std::string error = ParseError(sealed);
  EXPECT_NE(error.find("5 unexpected bytes"), std::string::npos) << error;
  EXPECT_EQ(ByteNamed(error), body_end) << error;
  // Even without checksum verification.
  EXPECT_FALSE(ParseError(sealed, /*verify_checksum=*/false).empty());
}

TEST(Checkpoint, ACorruptSectionTagIsRejectedNamingItsOffset) {
  const std::string& bytes = TinyBytes();
  const std::vector<CheckpointSection> sections = SectionsOf(bytes);
  ASSERT_EQ(sections.size(), 8u);
  for (size_t s = 0; s < sections.size(); ++s) {
    SCOPED_TRACE(kTags[s]);
    std::string corrupt = bytes;
    corrupt[sections[s].offset + 3] = 'x';
    const std::string error = ParseError(Reseal(corrupt));
    EXPECT_NE(error.find(std::string("should start section ") + kTags[s]), std::string::npos) << error;
    EXPECT_EQ(ByteNamed(error), sections[s].offset) << error;
  }
  // Two sections swapped in order: the first out-of-place tag is named.
  std::string swapped = bytes;
  std::memcpy(&swapped[sections[4].offset], "ENVS", 4);
  const std::string error = ParseError(Reseal(swapped));
  EXPECT_NE(error.find("should start section RNGS"), std::string::npos) << error;
}

TEST(Checkpoint, ACorruptSectionLengthIsRejectedNamingTheSection) {
  const std::string& bytes = TinyBytes();
  const std::vector<CheckpointSection> sections = SectionsOf(bytes);
  for (size_t s = 0; s < sections.size(); ++s) {
    SCOPED_TRACE(kTags[s]);
    for (uint64_t length : {sections[s].length + 1, sections[s].length - 1, uint64_t{1} << 62,
                            std::numeric_limits<uint64_t>::max()}) {
      std::string corrupt = bytes;
      Poke<uint64_t>(corrupt, sections[s].offset + 4, length);
      const std::string error = ParseError(Reseal(corrupt));
      EXPECT_FALSE(error.empty()) << "length " << length;
      EXPECT_TRUE(ByteNamed(error).has_value()) << error;
    }
  }
  // Too long: the message names the section and the declared size.
  std::string corrupt = bytes;
  Poke<uint64_t>(corrupt, sections[7].offset + 4, sections[7].length + 100);
  const std::string error = ParseError(Reseal(corrupt));
  EXPECT_NE(error.find("section RLOG"), std::string::npos) << error;
  EXPECT_EQ(ByteNamed(error), sections[7].offset) << error;
}

// Corruptions inside a section's payload, resealed: the section's reader names
// the section, the byte and the field. The environments' own bytes in ENVS
// (after the kind) are the environment's to read: the parser keeps them, and
// Trainer::RestoreState rejects them with the same kind of message.
TEST(Checkpoint, CorruptPayloadFieldsAreRejectedNamingTheSectionAndByte) {
  const std::string& bytes = TinyBytes();
  const std::vector<CheckpointSection> sections = SectionsOf(bytes);
  auto payload = [&](int s) { return sections[s].offset + kFrameBytes; };
  // ENVS: u64 length and "grid", then the training grid's generator (41 bytes),
  // i32 step count, u32 agents.
  const size_t grid_state = payload(5) + 8 + 4;
  struct Case {
    std::string label;
    size_t at;      // Where the field lies.
    size_t width;   // Its size: the message may name its first byte or the byte after it.
    std::function<void(std::string&)> corrupt;
    std::string expected;
    bool restore = false;  // Parsed, then rejected by RestoreState.
  };
  const std::vector<Case> cases = {
      {"config length", payload(0), 8, [&](std::string& b) { Poke<uint64_t>(b, payload(0), sections[0].length); },
       "section CONF"},
      {"network count", payload(1), 4, [&](std::string& b) { Poke<uint32_t>(b, payload(1), 100000); },
       "100000 networks"},
      {"output activation", payload(1) + 4 + 16, 4,
       [&](std::string& b) { Poke<int32_t>(b, payload(1) + 4 + 16, 7); }, "output activation 7"},
      {"parameter count", payload(1) + 4 + 20, 8,
       [&](std::string& b) { Poke<uint64_t>(b, payload(1) + 4 + 20, uint64_t{1} << 61); }, "section NETS"},
      {"optimizer moment count", payload(2) + 4 + 8, 8,
       [&](std::string& b) { Poke<uint64_t>(b, payload(2) + 4 + 8, std::numeric_limits<uint64_t>::max()); },
       "section OPTM"},
      {"replay matrix rows", payload(3) + 12, 16,
       [&](std::string& b) { Poke<int64_t>(b, payload(3) + 12, int64_t{1} << 40); }, "does not fit the section"},
      {"replay matrix negative", payload(3) + 12, 16, [&](std::string& b) { Poke<int64_t>(b, payload(3) + 12, -1); },
       "does not fit the section"},
      {"spare-normal flag", payload(4) + 40, 1, [&](std::string& b) { Poke<uint8_t>(b, payload(4) + 40, 2); },
       "spare-normal flag of 2"},
      {"environment kind length", payload(5), 8,
       [&](std::string& b) { Poke<uint64_t>(b, payload(5), sections[5].length); }, "section ENVS"},
      {"environment agents", grid_state + 41 + 4, 4,
       [&](std::string& b) { Poke<uint32_t>(b, grid_state + 41 + 4, 0xFFFFFFFFu); }, "section ENVS",
       /*restore=*/true},
      {"environment spare-normal flag", grid_state + 40, 1,
       [&](std::string& b) { Poke<uint8_t>(b, grid_state + 40, 2); }, "spare-normal flag of 2", /*restore=*/true},
      {"running returns count", payload(6) + 24, 8,
       [&](std::string& b) { Poke<uint64_t>(b, payload(6) + 24, uint64_t{1} << 40); }, "section LOOP"},
      {"lambdas count", sections[6].offset + 12 + sections[6].length - 16, 8,
       [&](std::string& b) { Poke<uint64_t>(b, sections[6].offset + 12 + sections[6].length - 16, 5); },
       "section LOOP"},
      {"metrics text length", payload(7), 8,
       [&](std::string& b) { Poke<uint64_t>(b, payload(7), sections[7].length - 8 + 1); }, "section RLOG"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.label);
    std::string corrupt = bytes;
    c.corrupt(corrupt);
    ASSERT_NE(corrupt, bytes);
    std::string error = ParseError(Reseal(corrupt));
    if (c.restore) {
      ASSERT_EQ(error, "") << "the parser reads the environments' bytes";
      Checkpoint parsed;
      ASSERT_TRUE(ParseCheckpoint(Reseal(corrupt), &parsed).ok());
      Trainer trainer(TinyConfig("paper-single.toml"));
      const Status restore = trainer.RestoreState(parsed.trainer);
      ASSERT_FALSE(restore.ok());
      error = restore.message();
      EXPECT_NE(error.find("training environment"), std::string::npos) << error;
    }
    EXPECT_NE(error.find(c.expected), std::string::npos) << error;
    const std::optional<size_t> named = ByteNamed(error);
    ASSERT_TRUE(named.has_value()) << error;
    EXPECT_GE(*named, c.at) << error;
    EXPECT_LE(*named, c.at + c.width) << error;
  }
}

// Behind the checksum (verify_checksum = false, as the fuzzer parses): random
// corruptions either fail to parse, or parse into a state RestoreState refuses
// with a message, or one it accepts, which must then be safe to train on.
// CI runs this under AddressSanitizer and UndefinedBehaviorSanitizer.
TEST(Checkpoint, RandomCorruptionsBehindTheChecksumNeverCrash) {
  const RunConfig config = TinyConfig("paper-dual.toml");
  const std::string bytes = SerializeCheckpoint(MakeCheckpoint(config, 2));
  Trainer trainer(config);
  std::mt19937_64 rng(0x1b0eu);
  auto uniform = [&](uint64_t n) { return std::uniform_int_distribution<uint64_t>(0, n - 1)(rng); };
  const uint64_t extremes[] = {0, 1, 2, 4, 7, 0x7F, 0xFF, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF, uint64_t{1} << 62,
                               0x7FFFFFFFFFFFFFFF, 0xFFFFFFFFFFFFFFFF};
  const int kTrials = 4000;
  int parse_rejected = 0, restore_rejected = 0, accepted = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    std::string corrupt = bytes;
    switch (trial % 3) {
      case 0: {  // A few random bytes.
        const int count = 1 + static_cast<int>(uniform(4));
        for (int k = 0; k < count; ++k) corrupt[uniform(corrupt.size())] = static_cast<char>(uniform(256));
        break;
      }
      case 1: {  // A 4- or 8-byte field set to an extreme value.
        const size_t width = uniform(2) ? 8 : 4;
        const size_t at = uniform(corrupt.size() - width + 1);
        const uint64_t value = extremes[uniform(std::size(extremes))];
        std::memcpy(&corrupt[at], &value, width);
        break;
      }
      default: {  // A random run of bytes.
        const size_t length = 1 + uniform(16);
        const size_t at = uniform(corrupt.size() - length + 1);
        for (size_t k = 0; k < length; ++k) corrupt[at + k] = static_cast<char>(uniform(256));
        break;
      }
    }
    Checkpoint parsed;
    const Status parse = ParseCheckpoint(corrupt, &parsed, /*verify_checksum=*/false);
    if (!parse.ok()) {
      ASSERT_FALSE(parse.message().empty()) << "trial " << trial;
      ++parse_rejected;
      continue;
    }
    const Status restore = trainer.RestoreState(parsed.trainer);
    if (!restore.ok()) {
      ASSERT_FALSE(restore.message().empty()) << "trial " << trial;
      ++restore_rejected;
      continue;
    }
    ++accepted;
    trainer.RunIteration();
  }
  EXPECT_EQ(parse_rejected + restore_rejected + accepted, kTrials);
  // The corruptions reach all three outcomes.
  EXPECT_GT(parse_rejected, 0);
  EXPECT_GT(restore_rejected, 0);
  EXPECT_GT(accepted, 0);
  RecordProperty("random_corruptions", kTrials);
  std::cout << "[ checkpoint ] " << kTrials << " random corruptions of a " << bytes.size()
            << "-byte checkpoint: " << parse_rejected << " rejected by the parser, " << restore_rejected
            << " by RestoreState, " << accepted << " accepted (then trained one iteration)\n";
}

TEST(Checkpoint, AnotherArchitectureIsRefusedNamingTheNetworkAndChangesNothing) {
  const RunConfig narrow = SmallPreset("paper-single.toml");
  const RunConfig wide = SmallPreset("paper-single.toml", {{"algo.hidden_width", "16"}});
  const Checkpoint checkpoint = MakeCheckpoint(narrow, 2);
  TempDir dir;
  const std::string path = dir / "checkpoint.bin";
  const Status saved = SaveCheckpoint(path, checkpoint);
  ASSERT_TRUE(saved.ok()) << saved.message();

  auto parameters = [](const Maddpg& maddpg) {
    std::vector<Eigen::VectorXf> out;
    for (const nn::Mlp* network : maddpg.Networks()) out.push_back(network->parameters());
    return out;
  };
  auto same = [](const std::vector<Eigen::VectorXf>& a, const std::vector<Eigen::VectorXf>& b) {
    if (a.size() != b.size()) return false;
    for (size_t k = 0; k < a.size(); ++k) {
      if (!SameBits(a[k], b[k])) return false;
    }
    return true;
  };
  Maddpg model(wide.algo, wide.agents, wide.env_spec().observation_sizes, wide.env_spec().num_actions,
               RunSeeds::FromSeed(wide.seed).init);
  const std::vector<Eigen::VectorXf> before = parameters(model);
  const Status wide_load = LoadCheckpointModel(path, model);
  EXPECT_FALSE(wide_load.ok());
  std::string error = wide_load.message();
  EXPECT_NE(error.find("architecture"), std::string::npos) << error;
  EXPECT_NE(error.find("agent 0 actor"), std::string::npos) << error;
  EXPECT_NE(error.find(path), std::string::npos) << error;
  EXPECT_TRUE(same(parameters(model), before));

  Trainer trainer(wide);
  const TrainerState untouched = Capture(trainer);
  const Status restore = trainer.RestoreState(checkpoint.trainer);
  EXPECT_FALSE(restore.ok());
  error = restore.message();
  EXPECT_NE(error.find("architecture"), std::string::npos) << error;
  EXPECT_NE(error.find("agent 0 actor"), std::string::npos) << error;
  EXPECT_TRUE(SameState(Capture(trainer), untouched));

  // One hidden layer more, the same width: refused too.
  Maddpg deeper(SmallPreset("paper-single.toml", {{"algo.hidden_layers", "3"}}).algo, narrow.agents,
                narrow.env_spec().observation_sizes, narrow.env_spec().num_actions, 5);
  const Status deeper_load = LoadCheckpointModel(path, deeper);
  EXPECT_FALSE(deeper_load.ok());
  error = deeper_load.message();
  EXPECT_NE(error.find("architecture"), std::string::npos) << error;

  // The right architecture loads exactly the stored parameters.
  Maddpg same_shape(narrow.algo, narrow.agents, narrow.env_spec().observation_sizes, narrow.env_spec().num_actions,
                    99);
  const Status same_load = LoadCheckpointModel(path, same_shape);
  ASSERT_TRUE(same_load.ok()) << same_load.message();
  const std::vector<Eigen::VectorXf> loaded = parameters(same_shape);
  ASSERT_EQ(loaded.size(), checkpoint.trainer.networks.size());
  for (size_t k = 0; k < loaded.size(); ++k) EXPECT_TRUE(SameBits(loaded[k], checkpoint.trainer.networks[k].parameters));
}

TEST(Checkpoint, HashIsXxh3With64Bits) {
  EXPECT_EQ(HashBytes(""), 0x2D06800538D394C2ull);
  EXPECT_NE(HashBytes("a"), HashBytes("b"));
}

}  // namespace
}  // namespace imbue
