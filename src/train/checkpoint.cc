#include "imbue/train/checkpoint.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>
#define XXH_INLINE_ALL
#include <xxhash.h>

#include "imbue/config/config.h"
#include "imbue/io/coding.h"
#include "imbue/io/files.h"

namespace imbue {
namespace {

constexpr const char* kSectionTags[] = {"CONF", "NETS", "OPTM", "RPLY", "RNGS", "ENVS", "LOOP", "RLOG"};
constexpr size_t kNumSections = sizeof(kSectionTags) / sizeof(kSectionTags[0]);
constexpr size_t kHeaderBytes = sizeof(kCheckpointMagic) + sizeof(uint32_t);
constexpr size_t kSectionFrameBytes = 4 + sizeof(uint64_t);
constexpr size_t kHashBytes = sizeof(uint64_t);

bool ParseNetworks(ByteReader& r, std::vector<NetworkState>* networks) {
  const uint32_t count = r.Get<uint32_t>("the network count");
  // Four per agent (actor, critic, their targets): the most agents a config
  // accepts is what bounds it, so every checkpoint a config trains reads back.
  constexpr uint32_t kMaxNetworks = 4 * kMaxConfigAgents;
  if (count > kMaxNetworks) {
    r.Fail(fmt::format("declares {} networks (at most {})", count, kMaxNetworks));
    return false;
  }
  for (uint32_t k = 0; k < count && !r.failed(); ++k) {
    NetworkState network;
    network.shape.input = r.Get<int32_t>("a network shape");
    network.shape.hidden_width = r.Get<int32_t>("a network shape");
    network.shape.hidden_layers = r.Get<int32_t>("a network shape");
    network.shape.output = r.Get<int32_t>("a network shape");
    const int32_t activation = r.Get<int32_t>("a network shape");
    if (!r.failed() && activation != static_cast<int32_t>(nn::OutputActivation::kIdentity) &&
        activation != static_cast<int32_t>(nn::OutputActivation::kSoftmax)) {
      r.Fail(fmt::format("network {} has output activation {}, which is neither identity nor softmax", k,
                         activation));
    }
    network.shape.output_activation = static_cast<nn::OutputActivation>(activation);
    network.parameters = r.GetVector("a network's parameters");
    networks->push_back(std::move(network));
  }
  return !r.failed();
}

}  // namespace

namespace {

// The bytes WriteCheckpoint writes, to within the fixed-size fields
// (reserved as slack): one allocation for a file built in memory.
size_t SerializedSizeBound(const CheckpointView& c) {
  const TrainerStateView& t = c.trainer;
  size_t floats = 0;
  for (const NetworkStateView& network : t.networks) floats += network.parameters.size();
  for (const OptimizerStateView& adam : t.optimizers) floats += adam.first_moment.size() + adam.second_moment.size();
  for (const MatrixView& m : t.replay.matrices()) floats += static_cast<size_t>(m.size());
  const size_t doubles = t.episode_returns.size() + t.lambdas.size() + c.log.train_returns.size();
  const size_t fields = 64 * (t.networks.size() + t.optimizers.size()) + 4096;  // Shapes, counts, section frames.
  return floats * sizeof(float) + doubles * sizeof(double) + c.config_toml.size() + t.environments.size() +
         c.log.metrics_csv.size() + c.log.last_check.size() + fields;
}

// Everything but the closing checksum.
void WriteCheckpoint(const CheckpointView& c, ByteWriter& w) {
  w.PutBytes(kCheckpointMagic, sizeof(kCheckpointMagic));
  w.Put<uint32_t>(kCheckpointVersion);
  const TrainerStateView& t = c.trainer;

  w.PutSection("CONF", [&](ByteWriter& s) { s.PutString(c.config_toml); });

  w.PutSection("NETS", [&](ByteWriter& s) {
    s.Put<uint32_t>(static_cast<uint32_t>(t.networks.size()));
    for (const NetworkStateView& network : t.networks) {
      s.Put<int32_t>(network.shape.input);
      s.Put<int32_t>(network.shape.hidden_width);
      s.Put<int32_t>(network.shape.hidden_layers);
      s.Put<int32_t>(network.shape.output);
      s.Put<int32_t>(static_cast<int32_t>(network.shape.output_activation));
      s.PutFloats(network.parameters);
    }
  });

  w.PutSection("OPTM", [&](ByteWriter& s) {
    s.Put<uint32_t>(static_cast<uint32_t>(t.optimizers.size()));
    for (const OptimizerStateView& adam : t.optimizers) {
      s.Put<int64_t>(adam.step);
      s.PutFloats(adam.first_moment);
      s.PutFloats(adam.second_moment);
    }
  });

  w.PutSection("RPLY", [&](ByteWriter& s) {
    s.Put<int32_t>(t.replay.capacity);
    s.Put<int32_t>(t.replay.size);
    s.Put<int32_t>(t.replay.next);
    for (const MatrixView& m : t.replay.matrices()) s.PutMatrix(m.data, m.rows, m.cols);
  });

  w.PutSection("RNGS", [&](ByteWriter& s) {
    s.PutRng(t.noise_rng);
    s.PutRng(t.sample_rng);
  });

  w.PutSection("ENVS", [&](ByteWriter& s) {
    s.PutString(t.env_kind);
    s.PutBytes(t.environments.data(), t.environments.size());
  });

  w.PutSection("LOOP", [&](ByteWriter& s) {
    s.Put<int64_t>(t.iteration);
    s.Put<int64_t>(t.env_steps);
    s.Put<int64_t>(t.episodes);
    s.PutDoubles(t.episode_returns);
    s.PutDoubles(t.lambdas);
  });

  w.PutSection("RLOG", [&](ByteWriter& s) {
    const RunLog& log = c.log;
    s.PutString(log.metrics_csv);
    s.PutDoubles(log.train_returns);
    s.Put<double>(log.last_test_return);
    s.Put<double>(log.rollout_seconds);
    s.Put<double>(log.update_seconds);
    s.Put<double>(log.wall_seconds);
    s.Put<int64_t>(log.sessions);
    s.Put<int64_t>(log.checks);
    s.Put<int64_t>(log.passing_checks);
    s.Put<int64_t>(log.stopped_at);
    s.Put<double>(log.check_seconds);
    s.PutString(log.last_check);
    s.PutString(log.matmul_kernel);
  });
}

CheckpointView ViewOfCheckpoint(const Checkpoint& c) { return {c.config_toml, ViewOf(c.trainer), c.log}; }

}  // namespace

std::string SerializeCheckpoint(const Checkpoint& checkpoint) {
  const CheckpointView c = ViewOfCheckpoint(checkpoint);
  ByteWriter w;
  w.Reserve(SerializedSizeBound(c));
  WriteCheckpoint(c, w);
  w.Put<uint64_t>(HashBytes(w.bytes()));
  return std::move(w.bytes());
}

Status SaveCheckpoint(const std::string& path, const CheckpointView& checkpoint, size_t chunk_bytes) {
  StatusOr<std::unique_ptr<AtomicFileWriter>> file = AtomicFileWriter::Create(path);
  if (!file.ok()) return file.status();
  // XXH3's streaming digest equals the one-shot HashBytes of the same bytes.
  XXH3_state_t hash;
  XXH3_64bits_reset(&hash);
  ByteWriter w(
      [&](std::string_view piece) {
        XXH3_64bits_update(&hash, piece.data(), piece.size());
        (*file)->Append(piece);
      },
      chunk_bytes);
  WriteCheckpoint(checkpoint, w);
  w.Flush();
  const uint64_t digest = XXH3_64bits_digest(&hash);
  (*file)->Append({reinterpret_cast<const char*>(&digest), sizeof(digest)});
  return (*file)->Commit();
}

Status ParseCheckpoint(std::string_view bytes, Checkpoint* c, bool verify_checksum) {
  constexpr size_t kMinimum = kHeaderBytes + kNumSections * kSectionFrameBytes + kHashBytes;
  if (bytes.size() < kMinimum) {
    return Status::Error(fmt::format("truncated: {} bytes, a checkpoint has at least {}", bytes.size(), kMinimum));
  }
  if (std::memcmp(bytes.data(), kCheckpointMagic, sizeof(kCheckpointMagic)) != 0) {
    return Status::Error("wrong magic at byte 0: not an imbue checkpoint");
  }
  uint32_t version = 0;
  std::memcpy(&version, bytes.data() + sizeof(kCheckpointMagic), sizeof(version));
  if (version < kOldestReadableCheckpointVersion || version > kCheckpointVersion) {
    return Status::Error(fmt::format("unsupported format version {} at byte 8 (this build reads versions {} to {}{})",
                                     version, kOldestReadableCheckpointVersion, kCheckpointVersion,
                                     version == 1 ? "; version 1 held only the networks: retrain the run" : ""));
  }
  c->format_version = version;

  // The frame: every section in order, each inside the bytes before the checksum.
  const size_t body_end = bytes.size() - kHashBytes;
  std::string_view payloads[kNumSections];
  c->sections.clear();
  size_t offset = kHeaderBytes;
  for (size_t s = 0; s < kNumSections; ++s) {
    if (body_end - offset < kSectionFrameBytes) {
      return Status::Error(fmt::format("truncated: section {} should start at byte {}, but the file ends at byte {}",
                           kSectionTags[s], offset, bytes.size()));
    }
    if (std::memcmp(bytes.data() + offset, kSectionTags[s], 4) != 0) {
      uint32_t found = 0;
      std::memcpy(&found, bytes.data() + offset, sizeof(found));
      return Status::Error(fmt::format("corrupt: byte {} should start section {}, but holds {:08x}", offset, kSectionTags[s],
                           found));
    }
    uint64_t length = 0;
    std::memcpy(&length, bytes.data() + offset + 4, sizeof(length));
    const size_t payload_at = offset + kSectionFrameBytes;
    if (length > body_end - payload_at) {
      return Status::Error(fmt::format(
          "truncated or corrupt: section {} at byte {} declares {} bytes, {} remain before the checksum",
          kSectionTags[s], offset, length, body_end - payload_at));
    }
    payloads[s] = bytes.substr(payload_at, length);
    c->sections.push_back({kSectionTags[s], offset, length, HashBytes(payloads[s])});
    offset = payload_at + length;
  }
  if (offset != body_end) {
    return Status::Error(fmt::format("corrupt: {} unexpected bytes at byte {}, after the last section", body_end - offset,
                         offset));
  }
  uint64_t stored_hash = 0;
  std::memcpy(&stored_hash, bytes.data() + body_end, sizeof(stored_hash));
  const uint64_t actual_hash = HashBytes(bytes.substr(0, body_end));
  if (verify_checksum && stored_hash != actual_hash) {
    return Status::Error(fmt::format("checksum mismatch at byte {} (stored {:016x}, computed {:016x}): the file is corrupt",
                         body_end, stored_hash, actual_hash));
  }

  auto reader = [&](size_t s) {
    return ByteReader(payloads[s], c->sections[s].offset + kSectionFrameBytes, fmt::format("section {}", kSectionTags[s]));
  };
  TrainerState& t = c->trainer;
  {
    ByteReader r = reader(0);
    c->config_toml = r.GetString("the config text");
    IMBUE_RETURN_IF_ERROR(r.Finish());
  }
  {
    ByteReader r = reader(1);
    t.networks.clear();
    ParseNetworks(r, &t.networks);
    IMBUE_RETURN_IF_ERROR(r.Finish());
  }
  {
    ByteReader r = reader(2);
    const uint32_t count = r.Get<uint32_t>("the optimizer count");
    t.optimizers.clear();
    for (uint32_t k = 0; k < count && !r.failed(); ++k) {
      OptimizerState adam;
      adam.step = r.Get<int64_t>("an optimizer step count");
      adam.first_moment = r.GetVector("an optimizer's first moment");
      adam.second_moment = r.GetVector("an optimizer's second moment");
      t.optimizers.push_back(std::move(adam));
    }
    IMBUE_RETURN_IF_ERROR(r.Finish());
  }
  {
    ByteReader r = reader(3);
    t.replay.capacity = r.Get<int32_t>("the replay capacity");
    t.replay.size = r.Get<int32_t>("the replay size");
    t.replay.next = r.Get<int32_t>("the replay's next slot");
    for (Eigen::MatrixXf* m : {&t.replay.observations, &t.replay.actions, &t.replay.rewards,
                               &t.replay.next_observations, &t.replay.next_arrived}) {
      *m = r.GetMatrix("a replay matrix");
    }
    IMBUE_RETURN_IF_ERROR(r.Finish());
  }
  {
    ByteReader r = reader(4);
    t.noise_rng = r.GetRng("the exploration generator");
    t.sample_rng = r.GetRng("the sampling generator");
    IMBUE_RETURN_IF_ERROR(r.Finish());
  }
  {
    // The environments' bytes are theirs to read (Trainer::RestoreState).
    // Format 2 held only grid environments, without a kind.
    ByteReader r = reader(5);
    t.env_kind = version >= 3 ? r.GetString("the environment kind") : "grid";
    t.environments_offset = r.offset();
    t.environments = std::string(r.GetRest());
    IMBUE_RETURN_IF_ERROR(r.Finish());
  }
  {
    ByteReader r = reader(6);
    t.iteration = r.Get<int64_t>("the iteration counter");
    t.env_steps = r.Get<int64_t>("the step counter");
    t.episodes = r.Get<int64_t>("the episode counter");
    t.episode_returns = r.GetDoubles("the running returns");
    t.lambdas.clear();
    if (version >= 6) t.lambdas = r.GetDoubles("the agents' lambdas");
    IMBUE_RETURN_IF_ERROR(r.Finish());
  }
  {
    ByteReader r = reader(7);
    c->log.metrics_csv = r.GetString("the metrics text");
    c->log.train_returns = r.GetDoubles("the train returns");
    c->log.last_test_return = r.Get<double>("the last test return");
    c->log.rollout_seconds = r.Get<double>("the rollout seconds");
    c->log.update_seconds = r.Get<double>("the update seconds");
    c->log.wall_seconds = r.Get<double>("the wall seconds");
    c->log.sessions = r.Get<int64_t>("the session count");
    if (version >= 4) {
      c->log.checks = r.Get<int64_t>("the stopping rule's check count");
      c->log.passing_checks = r.Get<int64_t>("the stopping rule's passing checks");
      c->log.stopped_at = r.Get<int64_t>("the iteration the stopping rule ended the run at");
      c->log.check_seconds = r.Get<double>("the stopping rule's seconds");
      c->log.last_check = r.GetString("the stopping rule's last check");
    } else {
      // No earlier format had the rule: no checks, never stopped by it.
      c->log.checks = c->log.passing_checks = c->log.stopped_at = 0;
      c->log.check_seconds = 0;
      c->log.last_check.clear();
    }
    c->log.matmul_kernel.clear();
    if (version >= 5) {
      c->log.matmul_kernel = r.GetString("the products' kernel");
      const std::string& kernel = c->log.matmul_kernel;
      // Empty: a log read from an older format and written again before a resume recorded one.
      if (!r.failed() && !kernel.empty() && kernel != kMixedMatmulKernels && !nn::IsMatmulKernelName(kernel)) {
        std::vector<std::string> known;
        for (nn::MatmulKernel k : nn::kMatmulKernels) known.emplace_back(nn::MatmulKernelName(k));
        r.Fail(fmt::format("names the products' kernel \"{}\", which is none of {} or {}", kernel.substr(0, 40),
                           fmt::join(known, ", "), kMixedMatmulKernels));
      }
    }
    IMBUE_RETURN_IF_ERROR(r.Finish());
  }
  return OkStatus();
}

Status SaveCheckpoint(const std::string& path, const Checkpoint& checkpoint) {
  return SaveCheckpoint(path, ViewOfCheckpoint(checkpoint));
}

Status LoadCheckpoint(const std::string& path, Checkpoint* checkpoint) {
  StatusOr<std::string> bytes = ReadFile(path);
  if (!bytes.ok()) return bytes.status();
  return ParseCheckpoint(*bytes, checkpoint).Prefixed(path);
}

Status LoadCheckpointModel(const std::string& path, Maddpg& maddpg) {
  Checkpoint checkpoint;
  IMBUE_RETURN_IF_ERROR(LoadCheckpoint(path, &checkpoint));
  return RestoreCheckpointModel(checkpoint, maddpg).Prefixed(path);
}

Status RestoreCheckpointModel(const Checkpoint& checkpoint, Maddpg& maddpg) {
  std::vector<nn::Mlp*> networks = maddpg.Networks();
  const std::vector<NetworkState>& stored = checkpoint.trainer.networks;
  IMBUE_RETURN_IF_ERROR(CheckNetworksFit(ViewOf(stored), networks));
  for (size_t k = 0; k < networks.size(); ++k) networks[k]->parameters() = stored[k].parameters;
  return OkStatus();
}

}  // namespace imbue
