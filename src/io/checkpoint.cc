#include "imbue/io/checkpoint.h"

#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>
#define XXH_INLINE_ALL
#include <xxhash.h>

#include "imbue/io/files.h"

namespace imbue {
namespace {

constexpr const char* kSectionTags[] = {"CONF", "NETS", "OPTM", "RPLY", "RNGS", "ENVS", "LOOP", "RLOG"};
constexpr size_t kNumSections = sizeof(kSectionTags) / sizeof(kSectionTags[0]);
constexpr size_t kHeaderBytes = sizeof(kCheckpointMagic) + sizeof(uint32_t);
constexpr size_t kSectionFrameBytes = 4 + sizeof(uint64_t);
constexpr size_t kHashBytes = sizeof(uint64_t);

// ---- Writing ----

class Writer {
 public:
  template <class T>
  void Put(T value) {
    char bytes[sizeof(T)];
    std::memcpy(bytes, &value, sizeof(T));
    out_.append(bytes, sizeof(T));
  }
  void PutBytes(const void* data, size_t count) { out_.append(static_cast<const char*>(data), count); }
  void PutString(std::string_view text) {
    Put<uint64_t>(text.size());
    PutBytes(text.data(), text.size());
  }
  void PutVector(const Eigen::VectorXf& v) {
    Put<uint64_t>(static_cast<uint64_t>(v.size()));
    PutBytes(v.data(), sizeof(float) * static_cast<size_t>(v.size()));
  }
  void PutDoubles(const std::vector<double>& v) {
    Put<uint64_t>(v.size());
    PutBytes(v.data(), sizeof(double) * v.size());
  }
  void PutMatrix(const Eigen::MatrixXf& m) {
    Put<int64_t>(m.rows());
    Put<int64_t>(m.cols());
    PutBytes(m.data(), sizeof(float) * static_cast<size_t>(m.size()));
  }
  void PutRng(const RngState& rng) {
    for (uint64_t word : rng.words) Put<uint64_t>(word);
    Put<double>(rng.spare_normal);
    Put<uint8_t>(rng.has_spare_normal ? 1 : 0);
  }
  void PutEnv(const EnvState& env) {
    PutRng(env.rng);
    Put<int32_t>(env.step_count);
    Put<uint32_t>(static_cast<uint32_t>(env.poses.size()));
    for (size_t i = 0; i < env.poses.size(); ++i) {
      Put<int32_t>(env.poses[i].cell.x);
      Put<int32_t>(env.poses[i].cell.y);
      Put<int32_t>(env.poses[i].heading);
      Put<int32_t>(env.destinations[i].x);
      Put<int32_t>(env.destinations[i].y);
      Put<uint8_t>(env.arrived[i]);
      Put<float>(env.rewards[i]);
    }
  }

  void BeginSection(const char* tag) {
    PutBytes(tag, 4);
    length_at_ = out_.size();
    Put<uint64_t>(0);
  }
  void EndSection() {
    const uint64_t length = out_.size() - length_at_ - sizeof(uint64_t);
    std::memcpy(&out_[length_at_], &length, sizeof(length));
  }
  std::string& bytes() { return out_; }

 private:
  std::string out_;
  size_t length_at_ = 0;
};

// ---- Reading ----

// Reads one section's payload. Every read is bounds-checked; the first failure
// records where (absolute byte offset) and what was being read, and every
// later read fails too, so a parser can read a whole section and check once.
class Reader {
 public:
  Reader(std::string_view payload, size_t base_offset, const char* tag)
      : bytes_(payload), base_(base_offset), tag_(tag) {}

  template <class T>
  T Get(const char* what) {
    T value{};
    if (!Need(sizeof(T), what)) return value;
    std::memcpy(&value, bytes_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return value;
  }
  std::string GetString(const char* what) {
    const uint64_t length = Get<uint64_t>(what);
    if (!Need(length, what)) return {};
    std::string text(bytes_.substr(offset_, length));
    offset_ += length;
    return text;
  }
  Eigen::VectorXf GetVector(const char* what) {
    const uint64_t count = Get<uint64_t>(what);
    Eigen::VectorXf v;
    if (!NeedElements(count, sizeof(float), what)) return v;
    v.resize(static_cast<Eigen::Index>(count));
    CopyOut(v.data(), count * sizeof(float));
    return v;
  }
  std::vector<double> GetDoubles(const char* what) {
    const uint64_t count = Get<uint64_t>(what);
    std::vector<double> v;
    if (!NeedElements(count, sizeof(double), what)) return v;
    v.resize(count);
    CopyOut(v.data(), count * sizeof(double));
    return v;
  }
  Eigen::MatrixXf GetMatrix(const char* what) {
    const int64_t rows = Get<int64_t>(what);
    const int64_t cols = Get<int64_t>(what);
    Eigen::MatrixXf m;
    if (failed()) return m;
    const uint64_t limit = (bytes_.size() - offset_) / sizeof(float);
    // rows * cols <= limit, without overflow; an empty matrix (either 0) needs no bytes.
    if (rows < 0 || cols < 0 || (rows > 0 && static_cast<uint64_t>(cols) > limit / static_cast<uint64_t>(rows))) {
      Fail(fmt::format("{} declares a {}x{} matrix that does not fit the section", what, rows, cols));
      return m;
    }
    m.resize(rows, cols);
    CopyOut(m.data(), static_cast<size_t>(rows * cols) * sizeof(float));
    return m;
  }
  RngState GetRng(const char* what) {
    RngState rng;
    for (uint64_t& word : rng.words) word = Get<uint64_t>(what);
    rng.spare_normal = Get<double>(what);
    const uint8_t has_spare = Get<uint8_t>(what);
    if (!failed() && has_spare > 1) Fail(fmt::format("{} has a spare-normal flag of {}", what, has_spare));
    rng.has_spare_normal = has_spare == 1;
    return rng;
  }
  EnvState GetEnv(const char* what) {
    EnvState env;
    env.rng = GetRng(what);
    env.step_count = Get<int32_t>(what);
    const uint32_t agents = Get<uint32_t>(what);
    constexpr size_t kAgentBytes = 5 * sizeof(int32_t) + sizeof(uint8_t) + sizeof(float);
    if (!NeedElements(agents, kAgentBytes, what)) return env;
    for (uint32_t i = 0; i < agents; ++i) {
      Pose pose;
      pose.cell.x = Get<int32_t>(what);
      pose.cell.y = Get<int32_t>(what);
      pose.heading = Get<int32_t>(what);
      Cell destination;
      destination.x = Get<int32_t>(what);
      destination.y = Get<int32_t>(what);
      env.poses.push_back(pose);
      env.destinations.push_back(destination);
      env.arrived.push_back(Get<uint8_t>(what));
      env.rewards.push_back(Get<float>(what));
    }
    return env;
  }

  // The section must be read exactly to its end.
  bool Finish(std::string* error) {
    if (!failed() && offset_ != bytes_.size()) {
      Fail(fmt::format("{} bytes left unread after its contents", bytes_.size() - offset_));
    }
    if (failed()) *error = error_;
    return !failed();
  }
  bool failed() const { return !error_.empty(); }
  void Fail(const std::string& what) {
    if (error_.empty()) error_ = fmt::format("section {} at byte {}: {}", tag_, base_ + offset_, what);
  }

 private:
  bool Need(uint64_t count, const char* what) {
    if (failed()) return false;
    if (bytes_.size() - offset_ < count) {
      Fail(fmt::format("{} needs {} bytes, {} remain", what, count, bytes_.size() - offset_));
      return false;
    }
    return true;
  }
  // count elements of `size` bytes, checked without overflow before anything is allocated.
  bool NeedElements(uint64_t count, size_t size, const char* what) {
    if (failed()) return false;
    if (count > (bytes_.size() - offset_) / size) {
      Fail(fmt::format("{} declares {} entries of {} bytes, {} bytes remain", what, count, size,
                       bytes_.size() - offset_));
      return false;
    }
    return true;
  }
  void CopyOut(void* to, size_t count) {
    // An empty vector or matrix has a null data(), and memcpy's pointers must not be null even for 0 bytes.
    if (count > 0) std::memcpy(to, bytes_.data() + offset_, count);
    offset_ += count;
  }

  std::string_view bytes_;
  size_t offset_ = 0;
  size_t base_;
  const char* tag_;
  std::string error_;
};

bool ParseNetworks(Reader& r, std::vector<NetworkState>* networks) {
  const uint32_t count = r.Get<uint32_t>("the network count");
  // Each network needs at least its five shape fields and a vector count.
  constexpr uint32_t kMaxNetworks = 4096;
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

uint64_t CheckpointHash(std::string_view bytes) { return XXH3_64bits(bytes.data(), bytes.size()); }

std::string SerializeCheckpoint(const Checkpoint& c) {
  Writer w;
  w.PutBytes(kCheckpointMagic, sizeof(kCheckpointMagic));
  w.Put<uint32_t>(kCheckpointVersion);
  const TrainerState& t = c.trainer;

  w.BeginSection("CONF");
  w.PutString(c.config_toml);
  w.EndSection();

  w.BeginSection("NETS");
  w.Put<uint32_t>(static_cast<uint32_t>(t.networks.size()));
  for (const NetworkState& network : t.networks) {
    w.Put<int32_t>(network.shape.input);
    w.Put<int32_t>(network.shape.hidden_width);
    w.Put<int32_t>(network.shape.hidden_layers);
    w.Put<int32_t>(network.shape.output);
    w.Put<int32_t>(static_cast<int32_t>(network.shape.output_activation));
    w.PutVector(network.parameters);
  }
  w.EndSection();

  w.BeginSection("OPTM");
  w.Put<uint32_t>(static_cast<uint32_t>(t.optimizers.size()));
  for (const OptimizerState& adam : t.optimizers) {
    w.Put<int64_t>(adam.step);
    w.PutVector(adam.first_moment);
    w.PutVector(adam.second_moment);
  }
  w.EndSection();

  w.BeginSection("RPLY");
  w.Put<int32_t>(t.replay.capacity);
  w.Put<int32_t>(t.replay.size);
  w.Put<int32_t>(t.replay.next);
  for (const Eigen::MatrixXf* m : {&t.replay.observations, &t.replay.actions, &t.replay.rewards,
                                   &t.replay.next_observations, &t.replay.next_arrived}) {
    w.PutMatrix(*m);
  }
  w.EndSection();

  w.BeginSection("RNGS");
  w.PutRng(t.noise_rng);
  w.PutRng(t.sample_rng);
  w.EndSection();

  w.BeginSection("ENVS");
  w.PutEnv(t.env);
  w.PutEnv(t.test_env);
  w.EndSection();

  w.BeginSection("LOOP");
  w.Put<int64_t>(t.iteration);
  w.Put<int64_t>(t.env_steps);
  w.Put<int64_t>(t.episodes);
  w.PutDoubles(t.episode_returns);
  w.EndSection();

  w.BeginSection("RLOG");
  w.PutString(c.log.metrics_csv);
  w.PutDoubles(c.log.train_returns);
  w.Put<double>(c.log.last_test_return);
  w.Put<double>(c.log.rollout_seconds);
  w.Put<double>(c.log.update_seconds);
  w.Put<double>(c.log.wall_seconds);
  w.Put<int64_t>(c.log.sessions);
  w.EndSection();

  w.Put<uint64_t>(CheckpointHash(w.bytes()));
  return std::move(w.bytes());
}

bool ParseCheckpoint(std::string_view bytes, Checkpoint* c, std::string* error, bool verify_checksum) {
  constexpr size_t kMinimum = kHeaderBytes + kNumSections * kSectionFrameBytes + kHashBytes;
  if (bytes.size() < kMinimum) {
    *error = fmt::format("truncated: {} bytes, a checkpoint has at least {}", bytes.size(), kMinimum);
    return false;
  }
  if (std::memcmp(bytes.data(), kCheckpointMagic, sizeof(kCheckpointMagic)) != 0) {
    *error = "wrong magic at byte 0: not an imbue checkpoint";
    return false;
  }
  uint32_t version = 0;
  std::memcpy(&version, bytes.data() + sizeof(kCheckpointMagic), sizeof(version));
  if (version != kCheckpointVersion) {
    *error = fmt::format("unsupported format version {} at byte 8 (this build reads version {}{})", version,
                         kCheckpointVersion,
                         version == 1 ? "; version 1 held only the networks: retrain the run" : "");
    return false;
  }

  // The frame: every section in order, each inside the bytes before the checksum.
  const size_t body_end = bytes.size() - kHashBytes;
  std::string_view payloads[kNumSections];
  c->sections.clear();
  size_t offset = kHeaderBytes;
  for (size_t s = 0; s < kNumSections; ++s) {
    if (body_end - offset < kSectionFrameBytes) {
      *error = fmt::format("truncated: section {} should start at byte {}, but the file ends at byte {}",
                           kSectionTags[s], offset, bytes.size());
      return false;
    }
    if (std::memcmp(bytes.data() + offset, kSectionTags[s], 4) != 0) {
      uint32_t found = 0;
      std::memcpy(&found, bytes.data() + offset, sizeof(found));
      *error = fmt::format("corrupt: byte {} should start section {}, but holds {:08x}", offset, kSectionTags[s],
                           found);
      return false;
    }
    uint64_t length = 0;
    std::memcpy(&length, bytes.data() + offset + 4, sizeof(length));
    const size_t payload_at = offset + kSectionFrameBytes;
    if (length > body_end - payload_at) {
      *error = fmt::format(
          "truncated or corrupt: section {} at byte {} declares {} bytes, {} remain before the checksum",
          kSectionTags[s], offset, length, body_end - payload_at);
      return false;
    }
    payloads[s] = bytes.substr(payload_at, length);
    c->sections.push_back({kSectionTags[s], offset, length, CheckpointHash(payloads[s])});
    offset = payload_at + length;
  }
  if (offset != body_end) {
    *error = fmt::format("corrupt: {} unexpected bytes at byte {}, after the last section", body_end - offset,
                         offset);
    return false;
  }
  uint64_t stored_hash = 0;
  std::memcpy(&stored_hash, bytes.data() + body_end, sizeof(stored_hash));
  const uint64_t actual_hash = CheckpointHash(bytes.substr(0, body_end));
  if (verify_checksum && stored_hash != actual_hash) {
    *error = fmt::format("checksum mismatch at byte {} (stored {:016x}, computed {:016x}): the file is corrupt",
                         body_end, stored_hash, actual_hash);
    return false;
  }

  auto reader = [&](size_t s) { return Reader(payloads[s], c->sections[s].offset + kSectionFrameBytes, kSectionTags[s]); };
  TrainerState& t = c->trainer;
  {
    Reader r = reader(0);
    c->config_toml = r.GetString("the config text");
    if (!r.Finish(error)) return false;
  }
  {
    Reader r = reader(1);
    t.networks.clear();
    ParseNetworks(r, &t.networks);
    if (!r.Finish(error)) return false;
  }
  {
    Reader r = reader(2);
    const uint32_t count = r.Get<uint32_t>("the optimizer count");
    t.optimizers.clear();
    for (uint32_t k = 0; k < count && !r.failed(); ++k) {
      OptimizerState adam;
      adam.step = r.Get<int64_t>("an optimizer step count");
      adam.first_moment = r.GetVector("an optimizer's first moment");
      adam.second_moment = r.GetVector("an optimizer's second moment");
      t.optimizers.push_back(std::move(adam));
    }
    if (!r.Finish(error)) return false;
  }
  {
    Reader r = reader(3);
    t.replay.capacity = r.Get<int32_t>("the replay capacity");
    t.replay.size = r.Get<int32_t>("the replay size");
    t.replay.next = r.Get<int32_t>("the replay's next slot");
    for (Eigen::MatrixXf* m : {&t.replay.observations, &t.replay.actions, &t.replay.rewards,
                               &t.replay.next_observations, &t.replay.next_arrived}) {
      *m = r.GetMatrix("a replay matrix");
    }
    if (!r.Finish(error)) return false;
  }
  {
    Reader r = reader(4);
    t.noise_rng = r.GetRng("the exploration generator");
    t.sample_rng = r.GetRng("the sampling generator");
    if (!r.Finish(error)) return false;
  }
  {
    Reader r = reader(5);
    t.env = r.GetEnv("the training environment");
    t.test_env = r.GetEnv("the testing environment");
    if (!r.Finish(error)) return false;
  }
  {
    Reader r = reader(6);
    t.iteration = r.Get<int64_t>("the iteration counter");
    t.env_steps = r.Get<int64_t>("the step counter");
    t.episodes = r.Get<int64_t>("the episode counter");
    t.episode_returns = r.GetDoubles("the running returns");
    if (!r.Finish(error)) return false;
  }
  {
    Reader r = reader(7);
    c->log.metrics_csv = r.GetString("the metrics text");
    c->log.train_returns = r.GetDoubles("the train returns");
    c->log.last_test_return = r.Get<double>("the last test return");
    c->log.rollout_seconds = r.Get<double>("the rollout seconds");
    c->log.update_seconds = r.Get<double>("the update seconds");
    c->log.wall_seconds = r.Get<double>("the wall seconds");
    c->log.sessions = r.Get<int64_t>("the session count");
    if (!r.Finish(error)) return false;
  }
  return true;
}

bool SaveCheckpoint(const std::string& path, const Checkpoint& checkpoint, std::string* error) {
  return WriteFileAtomically(path, SerializeCheckpoint(checkpoint), error);
}

bool LoadCheckpoint(const std::string& path, Checkpoint* checkpoint, std::string* error) {
  std::string bytes;
  if (!ReadFile(path, &bytes, error)) return false;
  if (!ParseCheckpoint(bytes, checkpoint, error)) {
    *error = path + ": " + *error;
    return false;
  }
  return true;
}

bool LoadCheckpointModel(const std::string& path, Maddpg& maddpg, std::string* error) {
  Checkpoint checkpoint;
  if (!LoadCheckpoint(path, &checkpoint, error)) return false;
  std::vector<nn::Mlp*> networks = maddpg.Networks();
  const std::vector<NetworkState>& stored = checkpoint.trainer.networks;
  if (!CheckNetworksFit(stored, networks, error)) {
    *error = path + ": " + *error;
    return false;
  }
  for (size_t k = 0; k < networks.size(); ++k) networks[k]->parameters() = stored[k].parameters;
  return true;
}

}  // namespace imbue
