#include "imbue/env/env_batch.h"

#include <vector>

namespace imbue {
namespace {

// K environments from Make(), stepped one by one; each copy's results are
// read once (one virtual call per array) and copied with plain loops: these
// are a few floats, where a library copy's call costs more than the copy.
class GenericEnvBatch final : public EnvBatch {
 public:
  GenericEnvBatch(const EnvDefinition& definition, const EnvBatchBlocks& blocks) : blocks_(blocks) {
    envs_.reserve(static_cast<size_t>(blocks.copies));
    for (int k = 0; k < blocks.copies; ++k) envs_.push_back(definition.Make());
    agents_ = static_cast<size_t>(envs_.front()->spec().num_agents);
    size_ = static_cast<size_t>(envs_.front()->spec().total_observation_size());
  }

  void Reset(std::span<const uint64_t> seeds) override {
    for (size_t k = 0; k < envs_.size(); ++k) {
      envs_[k]->Reset(seeds[k]);
      Copy(envs_[k]->observations().data(), blocks_.observations.data() + k * size_, size_);
      blocks_.episode_steps[k] = 0;
    }
  }

  void Step(std::span<const int> actions) override {
    for (size_t k = 0; k < envs_.size(); ++k) {
      MultiAgentEnv& env = *envs_[k];
      const size_t first = k * agents_;
      env.Step(actions.subspan(first, agents_));
      const float* rewards = env.rewards().data();
      const uint8_t* terminated = env.terminated().data();
      bool all_terminated = true;
      for (size_t i = 0; i < agents_; ++i) {
        blocks_.rewards[first + i] = rewards[i];
        blocks_.terminated[first + i] = terminated[i];
        all_terminated = all_terminated && terminated[i] != 0;
      }
      const bool truncated = env.truncated();
      const bool done = all_terminated || truncated;
      blocks_.truncated[k] = truncated && !all_terminated;
      blocks_.done[k] = done;
      ++blocks_.episode_steps[k];
      if (done) {
        Copy(env.observations().data(), blocks_.final_observations.data() + k * size_, size_);
        env.ResetNext();
        blocks_.episode_steps[k] = 0;
      }
      Copy(env.observations().data(), blocks_.observations.data() + k * size_, size_);
    }
  }

  const MultiAgentEnv& copy(int k) const override { return *envs_[k]; }

 private:
  static void Copy(const float* from, float* to, size_t n) {
    for (size_t j = 0; j < n; ++j) to[j] = from[j];
  }

  EnvBatchBlocks blocks_;
  std::vector<std::unique_ptr<MultiAgentEnv>> envs_;
  size_t agents_ = 0;
  size_t size_ = 0;
};

}  // namespace

std::unique_ptr<EnvBatch> MakeGenericEnvBatch(const EnvDefinition& definition, const EnvBatchBlocks& blocks) {
  return std::make_unique<GenericEnvBatch>(definition, blocks);
}

std::unique_ptr<EnvBatch> EnvDefinition::MakeBatch(const EnvBatchBlocks& blocks) const {
  return MakeGenericEnvBatch(*this, blocks);
}

}  // namespace imbue
