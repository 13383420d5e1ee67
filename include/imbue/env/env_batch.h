#pragma once
// Many copies of one environment that step straight into blocks their caller
// owns: what VectorEnv (env/vector_env.h) runs on. An environment kind may
// offer one of its own (EnvDefinition::MakeBatch) that keeps its copies'
// state side by side and writes the blocks itself; every other kind gets the
// generic batch, K environments from Make() whose results are copied out.
//
// A batch gives every copy exactly what one environment of the kind gives
// with that copy's seed, reset to its next episode whenever one ends.
#include <cstdint>
#include <memory>
#include <span>

#include "imbue/env/env.h"

namespace imbue {

// The caller's blocks, copy by copy (K copies, n agents, O = the spec's
// total observation size). They must outlive the batch and never move.
struct EnvBatchBlocks {
  int copies = 0;
  std::span<float> observations;        // K x O: each copy's current observation (a reset copy's first).
  std::span<float> final_observations;  // K x O: where done, the observation the episode ended on.
  std::span<float> rewards;             // K x n: of the last step.
  std::span<uint8_t> terminated;        // K x n: of the last step.
  std::span<uint8_t> truncated;         // K: the last step ended the episode by truncation.
  std::span<uint8_t> done;              // K: the last step ended the episode (the copy was reset).
  std::span<int> episode_steps;         // K: steps taken in the current episode.
};

class EnvBatch {
 public:
  virtual ~EnvBatch() = default;
  // Reseeds copy k with seeds[k] (one per copy) and starts its episode:
  // writes its observation and sets its episode_steps to 0. The other
  // blocks are the caller's to clear.
  virtual void Reset(std::span<const uint64_t> seeds) = 0;
  // actions: K x n, copy by copy, every one already checked to be in
  // [0, num_actions). Steps every copy and writes every block; a copy whose
  // episode ended gets its final observation written and starts its next
  // episode (from its own generator, as ResetNext).
  virtual void Step(std::span<const int> actions) = 0;
  // Copy k as an environment, read-only: what one environment stepped with
  // the same actions would show (after an ended episode, the next one's
  // start). Valid as long as the batch.
  virtual const MultiAgentEnv& copy(int k) const = 0;
};

// The generic batch: blocks.copies environments from definition.Make(),
// stepped one by one and their results copied into the blocks.
std::unique_ptr<EnvBatch> MakeGenericEnvBatch(const EnvDefinition& definition, const EnvBatchBlocks& blocks);

}  // namespace imbue
