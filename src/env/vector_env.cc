#include "imbue/env/vector_env.h"

#include <algorithm>
#include <stdexcept>

#include <fmt/format.h>

#include "imbue/core/rng.h"

namespace imbue {

VectorEnv::VectorEnv(const EnvDefinition& definition, int num_envs) {
  if (num_envs < 1) throw std::invalid_argument(fmt::format("a vector environment needs at least one copy, got {}", num_envs));
  spec_ = definition.spec();
  num_envs_ = num_envs;
  num_agents_ = spec_.num_agents;
  observation_size_ = spec_.total_observation_size();
  const size_t n = static_cast<size_t>(num_envs);
  observations_.assign(n * observation_size_, 0.0f);
  final_observations_.assign(n * observation_size_, 0.0f);
  rewards_.assign(n * num_agents_, 0.0f);
  terminated_.assign(n * num_agents_, 0);
  truncated_.assign(n, 0);
  done_.assign(n, 0);
  episode_steps_.assign(n, 0);
  EnvBatchBlocks blocks;
  blocks.copies = num_envs;
  blocks.observations = observations_;
  blocks.final_observations = final_observations_;
  blocks.rewards = rewards_;
  blocks.terminated = terminated_;
  blocks.truncated = truncated_;
  blocks.done = done_;
  blocks.episode_steps = episode_steps_;
  batch_ = definition.MakeBatch(blocks);
  // The copies' own spec, as VectorEnv has always reported (the blocks were
  // sized by the definition's, which must agree).
  const EnvSpec& made = batch_->copy(0).spec();
  if (made.num_agents != num_agents_ || made.total_observation_size() != observation_size_) {
    throw std::logic_error(fmt::format("vector environment: the definition's spec ({} agents, {} observation floats) "
                                       "differs from its environments' ({}, {})",
                                       num_agents_, observation_size_, made.num_agents, made.total_observation_size()));
  }
  spec_ = made;
  Reset(0);
}

std::vector<uint64_t> VectorEnvSeeds(uint64_t seed, int num_envs) {
  Rng forks(seed);
  std::vector<uint64_t> seeds(static_cast<size_t>(std::max(num_envs, 0)));
  for (uint64_t& s : seeds) s = forks.Fork();
  return seeds;
}

void VectorEnv::Reset(uint64_t seed) {
  const std::vector<uint64_t> seeds = VectorEnvSeeds(seed, num_envs());
  batch_->Reset(seeds);
  std::copy(observations_.begin(), observations_.end(), final_observations_.begin());
  std::fill(rewards_.begin(), rewards_.end(), 0.0f);
  std::fill(terminated_.begin(), terminated_.end(), 0);
  std::fill(truncated_.begin(), truncated_.end(), 0);
  std::fill(done_.begin(), done_.end(), 0);
}

void VectorEnv::Step(std::span<const int> actions) {
  const size_t expected = static_cast<size_t>(num_envs()) * num_agents_;
  if (actions.size() != expected) {
    throw std::invalid_argument(fmt::format("vector environment: Step takes {} actions ({} copies x {} agents), got {}",
                                            expected, num_envs(), num_agents_, actions.size()));
  }
  // Every action is checked before any copy moves, so that a bad one leaves
  // all copies as they were: the largest as unsigned (a negative one is
  // larger than any valid one) in one pass the compiler vectorizes, and a
  // search for the first bad one only if there is one.
  const unsigned num_actions = static_cast<unsigned>(spec_.num_actions);
  const int* data = actions.data();
  unsigned largest = 0;
  for (size_t j = 0; j < expected; ++j) largest = std::max(largest, static_cast<unsigned>(data[j]));
  if (largest >= num_actions) {
    for (size_t j = 0; j < expected; ++j) {
      if (static_cast<unsigned>(actions[j]) >= num_actions) {
        throw std::out_of_range(fmt::format("vector environment: copy {}'s agent {} has action {}, not in 0..{}",
                                            j / num_agents_, j % num_agents_, actions[j], spec_.num_actions - 1));
      }
    }
  }
  batch_->Step(actions);
}

}  // namespace imbue
