#pragma once
// The training checkpoint: everything a run needs to continue bit-exactly
// (train/state.h), in a versioned, checksummed binary file written atomically.
//
// Layout (little-endian):
//   "IMBUECKP" | u32 format version |
//   sections, each: char[4] tag | u64 payload length | payload
//     CONF  the resolved config TOML the run was trained with
//     NETS  u32 count; per network: i32 input, hidden_width, hidden_layers,
//           output, output_activation | f32 vector of parameters
//     OPTM  u32 count; per Adam: i64 step | f32 vector m | f32 vector v
//     RPLY  i32 capacity, size, next | five f32 matrices (filled columns)
//     RNGS  exploration and sampling generators
//     ENVS  string environment kind | the training, then the testing
//           environment, each as its MultiAgentEnv::Save writes it
//     LOOP  i64 iteration, env_steps, episodes | f64 vector of running returns
//           | f64 vector of the agents' lambdas (an automatic one's dual value)
//     RLOG  metrics.csv text | f64 vector of train returns | f64 last test
//           return, rollout, update and wall seconds | i64 sessions |
//           the stopping rule's: i64 checks, passing checks, stopped-at
//           iteration | f64 check seconds | string last check (JSON) |
//           string the products' kernel ("eigen", "blocked", "bf16", "mixed")
//   u64 XXH3-64 of every preceding byte
// Vectors, matrices, strings and generators are coded as io/coding.h says.
//
// Format 5 differs only in LOOP, which ends at the running returns (every
// lambda was the config's). Format 4 differs from 5 only in RLOG, which ends at the last check (it does not
// say which kernel computed). Format 3 differs from 4 only in RLOG, which
// ends at the sessions (no run of it had a stopping rule). Format 2 differs
// from 3 only in ENVS: it has no kind (every format-2 run trained on the
// grid) and holds the two grid states, which the grid reads unchanged.

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "imbue/algo/maddpg.h"
#include "imbue/core/status.h"
#include "imbue/train/state.h"

namespace imbue {

inline constexpr char kCheckpointMagic[8] = {'I', 'M', 'B', 'U', 'E', 'C', 'K', 'P'};
inline constexpr uint32_t kCheckpointVersion = 6;  // What this build writes.
inline constexpr uint32_t kOldestReadableCheckpointVersion = 2;

// Where each section lies in a parsed file, for `imbue inspect`.
struct CheckpointSection {
  std::string tag;
  size_t offset = 0;  // Of the tag.
  size_t length = 0;  // Of the payload.
  uint64_t digest = 0;  // XXH3-64 of the payload: equal digests, equal contents.
};

struct Checkpoint {
  std::string config_toml;  // RunConfigToToml of the config it was trained with.
  TrainerState trainer;
  RunLog log;
  std::vector<CheckpointSection> sections;  // Filled by ParseCheckpoint; ignored when writing.
  uint32_t format_version = kCheckpointVersion;  // As read; always kCheckpointVersion when writing.
};

// A checkpoint to write, borrowed from whoever holds its parts: a live
// trainer's state is written without being copied first.
struct CheckpointView {
  std::string_view config_toml;
  TrainerStateView trainer;
  const RunLog& log;
};

// How much SaveCheckpoint gathers before each write(2). Arrays at least this
// large are written straight from where they lie.
inline constexpr size_t kCheckpointChunkBytes = size_t{1} << 20;

std::string SerializeCheckpoint(const Checkpoint& checkpoint);

// Reads every byte of the structure with bounds checks: on failure the Status
// says what is wrong and at which byte offset, and *checkpoint is unspecified.
// Whether the contents fit a config is Trainer::RestoreState's to check.
// verify_checksum = false exists for the fuzzer, to reach the parsing behind it.
Status ParseCheckpoint(std::string_view bytes, Checkpoint* checkpoint, bool verify_checksum = true);

// Writes the bytes SerializeCheckpoint would make, streamed through a
// kCheckpointChunkBytes buffer (chunk_bytes, for tests) rather than built whole
// in memory, atomically (io/files.h). On failure the Status names the file,
// which keeps its old contents.
Status SaveCheckpoint(const std::string& path, const CheckpointView& checkpoint,
                      size_t chunk_bytes = kCheckpointChunkBytes);
Status SaveCheckpoint(const std::string& path, const Checkpoint& checkpoint);
// Errors are prefixed with the path.
Status LoadCheckpoint(const std::string& path, Checkpoint* checkpoint);

// For evaluation: the networks of the checkpoint at path, checked against
// maddpg's architecture before any parameter is copied.
Status LoadCheckpointModel(const std::string& path, Maddpg& maddpg);
// The same from a checkpoint already read.
Status RestoreCheckpointModel(const Checkpoint& checkpoint, Maddpg& maddpg);

}  // namespace imbue
