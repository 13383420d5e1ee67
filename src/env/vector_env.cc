#include "imbue/env/vector_env.h"

#include <algorithm>
#include <stdexcept>

#include <fmt/format.h>

#include "imbue/core/rng.h"

namespace imbue {

VectorEnv::VectorEnv(const EnvDefinition& definition, int num_envs) {
  if (num_envs < 1) throw std::invalid_argument(fmt::format("a vector environment needs at least one copy, got {}", num_envs));
  envs_.reserve(static_cast<size_t>(num_envs));
  for (int k = 0; k < num_envs; ++k) envs_.push_back(definition.Make());
  num_agents_ = spec().num_agents;
  observation_size_ = spec().total_observation_size();
  const size_t n = static_cast<size_t>(num_envs);
  observations_.assign(n * observation_size_, 0.0f);
  rewards_.assign(n * num_agents_, 0.0f);
  terminated_.assign(n * num_agents_, 0);
  truncated_.assign(n, 0);
  done_.assign(n, 0);
  episode_steps_.assign(n, 0);
  Reset(0);
}

void VectorEnv::CopyObservations(int k, std::vector<float>& into) const {
  const std::span<const float> obs = envs_[k]->observations();
  std::copy(obs.begin(), obs.end(), into.begin() + static_cast<ptrdiff_t>(k) * observation_size_);
}

std::vector<uint64_t> VectorEnvSeeds(uint64_t seed, int num_envs) {
  Rng forks(seed);
  std::vector<uint64_t> seeds(static_cast<size_t>(std::max(num_envs, 0)));
  for (uint64_t& s : seeds) s = forks.Fork();
  return seeds;
}

void VectorEnv::Reset(uint64_t seed) {
  const std::vector<uint64_t> seeds = VectorEnvSeeds(seed, num_envs());
  for (int k = 0; k < num_envs(); ++k) {
    envs_[k]->Reset(seeds[k]);
    CopyObservations(k, observations_);
    episode_steps_[k] = 0;
  }
  final_observations_ = observations_;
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
  // all copies as they were.
  const int num_actions = spec().num_actions;
  for (size_t j = 0; j < expected; ++j) {
    if (static_cast<unsigned>(actions[j]) >= static_cast<unsigned>(num_actions)) {
      throw std::out_of_range(fmt::format("vector environment: copy {}'s agent {} has action {}, not in 0..{}",
                                          j / num_agents_, j % num_agents_, actions[j], num_actions - 1));
    }
  }
  // Each copy's results are read once (one virtual call per array) and
  // copied with plain loops: these are a few floats, where a library copy's
  // call costs more than the copy.
  const size_t agents = static_cast<size_t>(num_agents_);
  const size_t size = static_cast<size_t>(observation_size_);
  for (int k = 0; k < num_envs(); ++k) {
    MultiAgentEnv& env = *envs_[k];
    const size_t first = static_cast<size_t>(k) * agents;
    env.Step(actions.subspan(first, agents));
    const float* rewards = env.rewards().data();
    const uint8_t* terminated = env.terminated().data();
    bool all_terminated = true;
    for (size_t i = 0; i < agents; ++i) {
      rewards_[first + i] = rewards[i];
      terminated_[first + i] = terminated[i];
      all_terminated = all_terminated && terminated[i] != 0;
    }
    const bool truncated = env.truncated();
    const bool done = all_terminated || truncated;
    truncated_[k] = truncated && !all_terminated;
    done_[k] = done;
    ++episode_steps_[k];
    float* out = observations_.data() + static_cast<size_t>(k) * size;
    if (done) {
      const float* last = env.observations().data();
      float* final_out = final_observations_.data() + static_cast<size_t>(k) * size;
      for (size_t j = 0; j < size; ++j) final_out[j] = last[j];
      env.ResetNext();
      episode_steps_[k] = 0;
    }
    const float* obs = env.observations().data();
    for (size_t j = 0; j < size; ++j) out[j] = obs[j];
  }
}

}  // namespace imbue
