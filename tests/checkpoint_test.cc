// The model checkpoint: exact round trips, and rejection of every truncation,
// every flipped bit, a wrong magic, version or architecture.

#include "imbue/io/checkpoint.h"

#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "imbue/io/files.h"
#include "test_util.h"

namespace imbue {
namespace {

MaddpgConfig SmallConfig(int hidden_width = 4) {
  MaddpgConfig config;
  config.hidden_width = hidden_width;
  config.hidden_layers = 2;
  return config;
}

std::vector<AgentSpec> OneAgent() { return {AgentSpec{{0.0, 0.6, 0.4}, 2.0}}; }
std::vector<AgentSpec> TwoAgents() { return {AgentSpec{{0.0, 0.6, 0.4}, 2.0}, AgentSpec{{0.4, 0.6, 0.0}, 2.0}}; }

// Every parameter of every network, in checkpoint order.
std::vector<Eigen::VectorXf> Snapshot(Maddpg& maddpg) {
  std::vector<Eigen::VectorXf> out;
  for (nn::Mlp* network : maddpg.Networks()) out.push_back(network->parameters());
  return out;
}

bool BitIdentical(const std::vector<Eigen::VectorXf>& a, const std::vector<Eigen::VectorXf>& b) {
  if (a.size() != b.size()) return false;
  for (size_t k = 0; k < a.size(); ++k) {
    if (a[k].size() != b[k].size()) return false;
    if (std::memcmp(a[k].data(), b[k].data(), sizeof(float) * a[k].size()) != 0) return false;
  }
  return true;
}

// Makes the target networks differ from the online ones, so that a checkpoint
// that mixed them up could not round trip.
void Perturb(Maddpg& maddpg, float scale) {
  int k = 0;
  for (nn::Mlp* network : maddpg.Networks()) {
    network->parameters().array() += scale * static_cast<float>(++k);
  }
}

void PutU32(std::string& bytes, size_t offset, uint32_t value) { std::memcpy(&bytes[offset], &value, 4); }

// Rewrites the trailing CRC-32 so only the deliberate change is wrong.
void Reseal(std::string& bytes) {
  PutU32(bytes, bytes.size() - 4, Crc32(std::string_view(bytes).substr(0, bytes.size() - 4)));
}

TEST(Crc32, StandardCheckValue) {
  EXPECT_EQ(Crc32("123456789"), 0xCBF43926u);  // The CRC-32 (IEEE 802.3) check value.
  EXPECT_EQ(Crc32(""), 0u);
}

TEST(Checkpoint, LayoutStartsWithMagicVersionAndCount) {
  Maddpg maddpg(SmallConfig(), OneAgent(), 2, 3, 1);
  const std::string bytes = SerializeCheckpoint(maddpg);
  EXPECT_EQ(bytes.substr(0, 8), "IMBUECKP");
  uint32_t version = 0, count = 0;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&count, bytes.data() + 12, 4);
  EXPECT_EQ(version, kCheckpointVersion);
  EXPECT_EQ(count, 4u);  // Actor, critic and their targets.
  // Actor 2 -> 4 -> 4 -> 3: 12 + 20 + 15 = 47 parameters; critic 5 -> 4 -> 4 -> 1:
  // 24 + 20 + 5 = 49. Each network
  // has a 5 x i32 + u64 header; then the CRC.
  const size_t expected = 8 + 4 + 4 + 4 * (5 * 4 + 8) + 4 * (2 * 47 + 2 * 49) + 4;
  EXPECT_EQ(bytes.size(), expected);
  uint32_t crc = 0;
  std::memcpy(&crc, bytes.data() + bytes.size() - 4, 4);
  EXPECT_EQ(crc, Crc32(std::string_view(bytes).substr(0, bytes.size() - 4)));
}

TEST(Checkpoint, RoundTripRestoresEveryParameterExactly) {
  Maddpg source(SmallConfig(8), TwoAgents(), 6, 3, 1);
  Perturb(source, 0.001f);
  const std::string bytes = SerializeCheckpoint(source);
  Maddpg restored(SmallConfig(8), TwoAgents(), 6, 3, 999);  // Different initialization.
  ASSERT_FALSE(BitIdentical(Snapshot(source), Snapshot(restored)));
  std::string error;
  ASSERT_TRUE(DeserializeCheckpoint(bytes, restored, &error)) << error;
  EXPECT_TRUE(BitIdentical(Snapshot(source), Snapshot(restored)));
  EXPECT_EQ(SerializeCheckpoint(restored), bytes);
}

TEST(Checkpoint, RoundTripKeepsSpecialFloatBitPatterns) {
  Maddpg source(SmallConfig(), OneAgent(), 2, 3, 1);
  source.agent(0).actor.parameters()(0) = -0.0f;
  source.agent(0).actor.parameters()(1) = 1e-40f;  // Denormal.
  source.agent(0).critic.parameters()(0) = 3.4e38f;
  Maddpg restored(SmallConfig(), OneAgent(), 2, 3, 2);
  std::string error;
  ASSERT_TRUE(DeserializeCheckpoint(SerializeCheckpoint(source), restored, &error)) << error;
  EXPECT_TRUE(BitIdentical(Snapshot(source), Snapshot(restored)));
  EXPECT_TRUE(std::signbit(restored.agent(0).actor.parameters()(0)));
}

TEST(Checkpoint, EveryTruncationIsRejectedAndLeavesTheModelUnchanged) {
  Maddpg source(SmallConfig(4), OneAgent(), 2, 3, 1);
  const std::string bytes = SerializeCheckpoint(source);
  Maddpg target(SmallConfig(4), OneAgent(), 2, 3, 2);
  const auto before = Snapshot(target);
  for (size_t length = 0; length < bytes.size(); ++length) {
    std::string error;
    EXPECT_FALSE(DeserializeCheckpoint(std::string_view(bytes).substr(0, length), target, &error))
        << "accepted a checkpoint cut to " << length << " of " << bytes.size() << " bytes";
    EXPECT_FALSE(error.empty()) << "length " << length;
    ASSERT_TRUE(BitIdentical(Snapshot(target), before)) << "model changed at length " << length;
  }
  // Trailing garbage is rejected too.
  std::string error;
  EXPECT_FALSE(DeserializeCheckpoint(bytes + std::string(1, '\0'), target, &error));
  EXPECT_FALSE(error.empty());
  EXPECT_TRUE(BitIdentical(Snapshot(target), before));
}

TEST(Checkpoint, EveryFlippedBitIsRejectedAndLeavesTheModelUnchanged) {
  Maddpg source(SmallConfig(4), OneAgent(), 2, 3, 1);
  const std::string bytes = SerializeCheckpoint(source);
  Maddpg target(SmallConfig(4), OneAgent(), 2, 3, 2);
  const auto before = Snapshot(target);
  for (size_t offset = 0; offset < bytes.size(); ++offset) {
    for (int bit = 0; bit < 8; ++bit) {
      std::string corrupt = bytes;
      corrupt[offset] = static_cast<char>(corrupt[offset] ^ (1 << bit));
      std::string error;
      ASSERT_FALSE(DeserializeCheckpoint(corrupt, target, &error)) << "byte " << offset << " bit " << bit;
      ASSERT_FALSE(error.empty());
      ASSERT_TRUE(BitIdentical(Snapshot(target), before)) << "byte " << offset << " bit " << bit;
    }
  }
}

TEST(Checkpoint, CorruptParametersAreReportedAsAChecksumMismatch) {
  Maddpg source(SmallConfig(4), OneAgent(), 2, 3, 1);
  std::string bytes = SerializeCheckpoint(source);
  bytes[100] = static_cast<char>(bytes[100] ^ 0x10);  // Inside the first network's parameters.
  std::string error;
  EXPECT_FALSE(DeserializeCheckpoint(bytes, source, &error));
  EXPECT_NE(error.find("checksum"), std::string::npos) << error;
}

TEST(Checkpoint, WrongMagicIsRejectedSayingSo) {
  Maddpg maddpg(SmallConfig(), OneAgent(), 2, 3, 1);
  std::string bytes = SerializeCheckpoint(maddpg);
  bytes[0] = 'X';
  Reseal(bytes);
  std::string error;
  EXPECT_FALSE(DeserializeCheckpoint(bytes, maddpg, &error));
  EXPECT_NE(error.find("magic"), std::string::npos) << error;
  // A file of the right length that is something else entirely.
  std::string text(bytes.size(), 'a');
  EXPECT_FALSE(DeserializeCheckpoint(text, maddpg, &error));
  EXPECT_NE(error.find("magic"), std::string::npos) << error;
}

TEST(Checkpoint, WrongVersionIsRejectedSayingSo) {
  Maddpg maddpg(SmallConfig(), OneAgent(), 2, 3, 1);
  const auto before = Snapshot(maddpg);
  std::string bytes = SerializeCheckpoint(maddpg);
  PutU32(bytes, 8, kCheckpointVersion + 1);
  Reseal(bytes);
  Perturb(maddpg, 0.5f);
  const auto perturbed = Snapshot(maddpg);
  std::string error;
  EXPECT_FALSE(DeserializeCheckpoint(bytes, maddpg, &error));
  EXPECT_NE(error.find("version"), std::string::npos) << error;
  EXPECT_NE(error.find(std::to_string(kCheckpointVersion + 1)), std::string::npos) << error;
  EXPECT_TRUE(BitIdentical(Snapshot(maddpg), perturbed));
  EXPECT_FALSE(BitIdentical(before, perturbed));
}

TEST(Checkpoint, WrongArchitectureIsRejectedSayingSo) {
  Maddpg wide(SmallConfig(8), OneAgent(), 2, 3, 1);
  Maddpg narrow(SmallConfig(4), OneAgent(), 2, 3, 1);
  const auto before = Snapshot(narrow);
  std::string error;
  EXPECT_FALSE(DeserializeCheckpoint(SerializeCheckpoint(wide), narrow, &error));
  EXPECT_NE(error.find("architecture"), std::string::npos) << error;
  EXPECT_TRUE(BitIdentical(Snapshot(narrow), before));

  // A different observation size is a different architecture, too.
  Maddpg full_obs(SmallConfig(4), OneAgent(), 8, 3, 1);
  EXPECT_FALSE(DeserializeCheckpoint(SerializeCheckpoint(full_obs), narrow, &error));
  EXPECT_NE(error.find("architecture"), std::string::npos) << error;

  // As is a different depth with the same width.
  MaddpgConfig deep = SmallConfig(4);
  deep.hidden_layers = 3;
  Maddpg deeper(deep, OneAgent(), 2, 3, 1);
  EXPECT_FALSE(DeserializeCheckpoint(SerializeCheckpoint(deeper), narrow, &error));
  EXPECT_NE(error.find("architecture"), std::string::npos) << error;
  EXPECT_TRUE(BitIdentical(Snapshot(narrow), before));
}

TEST(Checkpoint, WrongNumberOfAgentsIsRejected) {
  Maddpg two(SmallConfig(4), TwoAgents(), 2, 3, 1);
  Maddpg one(SmallConfig(4), OneAgent(), 2, 3, 1);
  const auto before = Snapshot(one);
  std::string error;
  EXPECT_FALSE(DeserializeCheckpoint(SerializeCheckpoint(two), one, &error));
  EXPECT_NE(error.find("networks"), std::string::npos) << error;
  EXPECT_TRUE(BitIdentical(Snapshot(one), before));
}

TEST(Checkpoint, SaveAndLoadThroughAFile) {
  imbue::testing::TempDir dir;
  Maddpg source(SmallConfig(4), TwoAgents(), 2, 3, 1);
  Perturb(source, 0.01f);
  std::string error;
  const std::string path = dir / "checkpoint.bin";
  ASSERT_TRUE(SaveCheckpoint(path, source, &error)) << error;
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  Maddpg restored(SmallConfig(4), TwoAgents(), 2, 3, 5);
  ASSERT_TRUE(LoadCheckpoint(path, restored, &error)) << error;
  EXPECT_TRUE(BitIdentical(Snapshot(source), Snapshot(restored)));

  // A missing file and a corrupt file are errors naming the path.
  EXPECT_FALSE(LoadCheckpoint(dir / "missing.bin", restored, &error));
  EXPECT_NE(error.find("missing.bin"), std::string::npos) << error;
  std::string bytes;
  ASSERT_TRUE(ReadFile(path, &bytes, &error));
  bytes[bytes.size() / 2] ^= 0x01;
  ASSERT_TRUE(WriteFileAtomically(path, bytes, &error));
  EXPECT_FALSE(LoadCheckpoint(path, restored, &error));
  EXPECT_NE(error.find(path), std::string::npos) << error;
}

}  // namespace
}  // namespace imbue
