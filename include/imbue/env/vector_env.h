#pragma once
// Many copies of one environment stepped by one call, for callers that pay a
// fixed price per call (Python, above all): one Step moves every copy, and
// every copy's observations, rewards and flags sit in one contiguous block
// each, so that a caller can view them without copying.
//
// Copies whose episode ends in a step are reset at once (the next episode
// of their own stream), in the manner of gymnasium's vector environments:
// observations() then shows the new episode's first observation, and
// final_observations() the observation the episode ended on.
//
// The copies run as the environment's batch (EnvDefinition::MakeBatch, in
// env/env_batch.h), which writes these blocks itself: the grid's keeps its
// copies' state side by side; other kinds step K environments one by one.
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "imbue/env/env.h"
#include "imbue/env/env_batch.h"

namespace imbue {

// The seeds VectorEnv::Reset(seed) gives its num_envs copies: the first
// num_envs forks of an imbue::Rng seeded with `seed`.
std::vector<uint64_t> VectorEnvSeeds(uint64_t seed, int num_envs);

class VectorEnv {
 public:
  // num_envs copies of definition's environment (at least one).
  VectorEnv(const EnvDefinition& definition, int num_envs);

  const EnvSpec& spec() const { return spec_; }
  int num_envs() const { return num_envs_; }
  // Reseeds copy k with the k-th seed forked from `seed` (one stream per
  // copy: the same seed gives the same copies), then starts their episodes.
  void Reset(uint64_t seed);
  // actions: num_envs x num_agents, copy by copy. Steps every copy, records
  // its rewards and flags, and resets the copies whose episode ended.
  void Step(std::span<const int> actions);

  // num_envs x total_observation_size, copy by copy: each copy's current
  // observation (a reset copy's first).
  std::span<const float> observations() const { return observations_; }
  // The same layout: where done()[k], the observation copy k's episode ended
  // on (written only for such copies: elsewhere it holds an older episode's).
  std::span<const float> final_observations() const { return final_observations_; }
  // Of the last step: num_envs x num_agents.
  std::span<const float> rewards() const { return rewards_; }
  std::span<const uint8_t> terminated() const { return terminated_; }
  // Per copy: the last step ended its episode by truncation / at all (then
  // the copy was reset).
  std::span<const uint8_t> truncated() const { return truncated_; }
  std::span<const uint8_t> done() const { return done_; }
  // Per copy: steps taken in its current episode.
  std::span<const int> episode_steps() const { return episode_steps_; }

  // Copy k as an environment, read-only (EnvBatch::copy).
  const MultiAgentEnv& env(int k) const { return batch_->copy(k); }

 private:
  EnvSpec spec_;
  int num_envs_ = 0;
  int num_agents_ = 0;
  int observation_size_ = 0;  // All agents', per copy.
  std::vector<float> observations_;
  std::vector<float> final_observations_;
  std::vector<float> rewards_;
  std::vector<uint8_t> terminated_;
  std::vector<uint8_t> truncated_;
  std::vector<uint8_t> done_;
  std::vector<int> episode_steps_;
  std::unique_ptr<EnvBatch> batch_;  // Writes the blocks above; declared after them.
};

}  // namespace imbue
