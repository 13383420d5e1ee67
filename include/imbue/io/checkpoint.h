#pragma once
// The model checkpoint: every network's shape and flat parameters, checked by a
// CRC-32, written atomically.
//
// Layout (little-endian):
//   "IMBUECKP" | u32 version | u32 network count |
//   per network: i32 input, hidden_width, hidden_layers, output, output_activation,
//                u64 parameter count, f32[count] |
//   u32 CRC-32 of every preceding byte

#include <cstdint>
#include <string>
#include <string_view>

#include "imbue/algo/maddpg.h"

namespace imbue {

inline constexpr char kCheckpointMagic[8] = {'I', 'M', 'B', 'U', 'E', 'C', 'K', 'P'};
inline constexpr uint32_t kCheckpointVersion = 1;

uint32_t Crc32(std::string_view bytes);

std::string SerializeCheckpoint(Maddpg& maddpg);
// Verifies everything before touching maddpg: on failure it is left unchanged
// and *error says what is wrong (with the byte offset where it applies).
bool DeserializeCheckpoint(std::string_view bytes, Maddpg& maddpg, std::string* error);

bool SaveCheckpoint(const std::string& path, Maddpg& maddpg, std::string* error);
bool LoadCheckpoint(const std::string& path, Maddpg& maddpg, std::string* error);

}  // namespace imbue
