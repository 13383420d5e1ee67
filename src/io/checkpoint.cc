#include "imbue/io/checkpoint.h"

#include <array>
#include <cstring>
#include <vector>

#include <fmt/format.h>

#include "imbue/io/files.h"

namespace imbue {
namespace {

template <class T>
void Put(std::string& out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
}

class Cursor {
 public:
  explicit Cursor(std::string_view bytes) : bytes_(bytes) {}
  template <class T>
  bool Get(T* value) {
    if (bytes_.size() - offset_ < sizeof(T)) return false;
    std::memcpy(value, bytes_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return true;
  }
  bool Skip(size_t count) {
    if (bytes_.size() - offset_ < count) return false;
    offset_ += count;
    return true;
  }
  size_t offset() const { return offset_; }

 private:
  std::string_view bytes_;
  size_t offset_ = 0;
};

struct NetworkHeader {
  int32_t input, hidden_width, hidden_layers, output, output_activation;
  uint64_t count;
};

}  // namespace

uint32_t Crc32(std::string_view bytes) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t crc = 0xFFFFFFFFu;
  for (unsigned char byte : bytes) crc = table[(crc ^ byte) & 0xFF] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFu;
}

std::string SerializeCheckpoint(Maddpg& maddpg) {
  std::string out(kCheckpointMagic, sizeof(kCheckpointMagic));
  Put<uint32_t>(out, kCheckpointVersion);
  const std::vector<nn::Mlp*> networks = maddpg.Networks();
  Put<uint32_t>(out, static_cast<uint32_t>(networks.size()));
  for (nn::Mlp* network : networks) {
    const nn::MlpShape& shape = network->shape();
    Put<int32_t>(out, shape.input);
    Put<int32_t>(out, shape.hidden_width);
    Put<int32_t>(out, shape.hidden_layers);
    Put<int32_t>(out, shape.output);
    Put<int32_t>(out, static_cast<int32_t>(shape.output_activation));
    Put<uint64_t>(out, static_cast<uint64_t>(network->num_parameters()));
    out.append(reinterpret_cast<const char*>(network->parameters().data()),
               sizeof(float) * static_cast<size_t>(network->num_parameters()));
  }
  Put<uint32_t>(out, Crc32(out));
  return out;
}

bool DeserializeCheckpoint(std::string_view bytes, Maddpg& maddpg, std::string* error) {
  constexpr size_t kMinimum = sizeof(kCheckpointMagic) + 2 * sizeof(uint32_t) + sizeof(uint32_t);
  if (bytes.size() < kMinimum) {
    *error = fmt::format("truncated: {} bytes, a checkpoint has at least {}", bytes.size(), kMinimum);
    return false;
  }
  if (std::memcmp(bytes.data(), kCheckpointMagic, sizeof(kCheckpointMagic)) != 0) {
    *error = "wrong magic at byte 0: not an imbue checkpoint";
    return false;
  }
  Cursor cursor(bytes);
  cursor.Skip(sizeof(kCheckpointMagic));
  uint32_t version = 0, count = 0;
  cursor.Get(&version);
  if (version != kCheckpointVersion) {
    *error = fmt::format("unsupported version {} at byte 8 (this build reads version {})", version,
                         kCheckpointVersion);
    return false;
  }
  cursor.Get(&count);
  std::vector<nn::Mlp*> networks = maddpg.Networks();
  if (count != networks.size()) {
    *error = fmt::format("holds {} networks at byte 12, the config describes {} ({} agents)", count,
                         networks.size(), maddpg.num_agents());
    return false;
  }
  std::vector<size_t> parameter_offsets;
  for (size_t k = 0; k < networks.size(); ++k) {
    NetworkHeader header{};
    const size_t header_offset = cursor.offset();
    if (!cursor.Get(&header.input) || !cursor.Get(&header.hidden_width) || !cursor.Get(&header.hidden_layers) ||
        !cursor.Get(&header.output) || !cursor.Get(&header.output_activation) || !cursor.Get(&header.count)) {
      *error = fmt::format("truncated in the header of network {} at byte {}", k, header_offset);
      return false;
    }
    const nn::MlpShape& shape = networks[k]->shape();
    const nn::MlpShape stored = {header.input, header.hidden_width, header.hidden_layers, header.output,
                                 static_cast<nn::OutputActivation>(header.output_activation)};
    if (!(stored == shape) || header.count != static_cast<uint64_t>(networks[k]->num_parameters())) {
      *error = fmt::format(
          "network {} at byte {} has architecture {}->{}x{}->{} ({} parameters), the config describes "
          "{}->{}x{}->{} ({} parameters)",
          k, header_offset, header.input, header.hidden_layers, header.hidden_width, header.output, header.count,
          shape.input, shape.hidden_layers, shape.hidden_width, shape.output, networks[k]->num_parameters());
      return false;
    }
    parameter_offsets.push_back(cursor.offset());
    if (!cursor.Skip(sizeof(float) * header.count)) {
      *error = fmt::format("truncated in the parameters of network {} (from byte {}; file has {} bytes)", k,
                           cursor.offset(), bytes.size());
      return false;
    }
  }
  const size_t crc_offset = cursor.offset();
  uint32_t stored_crc = 0;
  if (!cursor.Get(&stored_crc)) {
    *error = fmt::format("truncated before the checksum at byte {}", crc_offset);
    return false;
  }
  if (cursor.offset() != bytes.size()) {
    *error = fmt::format("{} unexpected bytes after the checksum at byte {}", bytes.size() - cursor.offset(),
                         cursor.offset());
    return false;
  }
  const uint32_t actual_crc = Crc32(bytes.substr(0, crc_offset));
  if (actual_crc != stored_crc) {
    *error = fmt::format("checksum mismatch (stored {:08x}, computed {:08x}): the file is corrupt", stored_crc,
                         actual_crc);
    return false;
  }
  for (size_t k = 0; k < networks.size(); ++k) {
    std::memcpy(networks[k]->parameters().data(), bytes.data() + parameter_offsets[k],
                sizeof(float) * static_cast<size_t>(networks[k]->num_parameters()));
  }
  return true;
}

bool SaveCheckpoint(const std::string& path, Maddpg& maddpg, std::string* error) {
  return WriteFileAtomically(path, SerializeCheckpoint(maddpg), error);
}

bool LoadCheckpoint(const std::string& path, Maddpg& maddpg, std::string* error) {
  std::string bytes;
  if (!ReadFile(path, &bytes, error)) return false;
  if (!DeserializeCheckpoint(bytes, maddpg, error)) {
    *error = path + ": " + *error;
    return false;
  }
  return true;
}

}  // namespace imbue
