#include "imbue/env/grid/grid_batch.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

namespace imbue {
namespace {

class GridBatch;

// Copy k of a grid batch seen as an environment, read from the batch's
// arrays and blocks as they stand; the batch alone moves it.
class GridBatchCopy final : public MultiAgentEnv {
 public:
  GridBatchCopy(const GridBatch* batch, int k) : batch_(batch), k_(k) {}
  const EnvSpec& spec() const override;
  void Reset(uint64_t) override { ReadOnly(); }
  void ResetNext() override { ReadOnly(); }
  void Step(std::span<const int>) override { ReadOnly(); }
  std::span<const float> observations() const override;
  std::span<const float> rewards() const override;
  std::span<const uint8_t> terminated() const override;
  bool truncated() const override;
  int step_count() const override;
  void Save(ByteWriter& out) const override;
  Status Load(ByteReader&) override {
    ReadOnly();
    return OkStatus();
  }

 private:
  [[noreturn]] static void ReadOnly() {
    throw std::logic_error("a copy of a vector environment is stepped and reset by the vector environment alone");
  }
  const GridBatch* batch_;
  int k_;
};

class GridBatch final : public EnvBatch {
 public:
  GridBatch(const GridConfig& config, const EnvBatchBlocks& blocks)
      : config_(config),
        spec_(GridSpec(config)),
        blocks_(blocks),
        agents_(static_cast<size_t>(config.num_agents)),
        size_(static_cast<size_t>(config.num_agents) * ObservationSize(config.observation)),
        rngs_(static_cast<size_t>(blocks.copies)),
        poses_(static_cast<size_t>(blocks.copies) * agents_),
        destinations_(poses_.size()),
        arrived_(poses_.size(), 0),
        zero_rewards_(agents_, 0.0f) {
    if (config.num_agents < 1) throw std::invalid_argument("GridNavigation: num_agents < 1");
    if (config.width * config.height < 2) throw std::invalid_argument("GridNavigation: grid < 2 cells");
    const size_t copies = static_cast<size_t>(blocks.copies);
    if (blocks.copies < 1 || blocks.observations.size() != copies * size_ ||
        blocks.final_observations.size() != copies * size_ || blocks.rewards.size() != copies * agents_ ||
        blocks.terminated.size() != copies * agents_ || blocks.truncated.size() != copies ||
        blocks.done.size() != copies || blocks.episode_steps.size() != copies) {
      throw std::invalid_argument(fmt::format("grid batch: blocks not sized for {} copies", blocks.copies));
    }
    copies_.reserve(copies);
    for (int k = 0; k < blocks.copies; ++k) copies_.emplace_back(this, k);
  }

  void Reset(std::span<const uint64_t> seeds) override {
    for (size_t k = 0; k < rngs_.size(); ++k) {
      rngs_[k].Seed(seeds[k]);
      const size_t first = k * agents_;
      StartGridEpisode(config_, rngs_[k], &poses_[first], &destinations_[first], &arrived_[first]);
      WriteGridObservations(config_.observation, config_.num_agents, &poses_[first], &destinations_[first],
                            &blocks_.observations[k * size_]);
      blocks_.episode_steps[k] = 0;
    }
  }

  void Step(std::span<const int> actions) override {
    switch (config_.observation) {
      case ObservationMode::kDisplacement: StepWith<ObservationMode::kDisplacement>(actions.data()); break;
      case ObservationMode::kHeading: StepWith<ObservationMode::kHeading>(actions.data()); break;
      case ObservationMode::kFull: StepWith<ObservationMode::kFull>(actions.data()); break;
    }
  }

  const MultiAgentEnv& copy(int k) const override { return copies_[static_cast<size_t>(k)]; }

 private:
  friend class GridBatchCopy;

  // The loop over the copies for one observation mode and, for one and two
  // agents (the papers' settings), a constant agent count (0: any).
  template <ObservationMode kMode>
  void StepWith(const int* actions) {
    if (config_.num_agents == 1) {
      StepAs<kMode, 1>(actions);
    } else if (config_.num_agents == 2) {
      StepAs<kMode, 2>(actions);
    } else {
      StepAs<kMode, 0>(actions);
    }
  }

  template <ObservationMode kMode, int kAgents>
  void StepAs(const int* actions) {
    // Locals, not members: the blocks' byte stores could otherwise alias
    // them, and the compiler would read them again after every store.
    const GridConfig config = config_;
    const int n = kAgents > 0 ? kAgents : config.num_agents;
    const size_t agents = static_cast<size_t>(n);
    constexpr size_t size = static_cast<size_t>(ObservationSize(kMode));  // Per agent.
    const size_t copies = rngs_.size();
    const int max_steps = config.max_steps;
    Pose* poses = poses_.data();
    Cell* destinations = destinations_.data();
    uint8_t* arrived = arrived_.data();
    float* observations = blocks_.observations.data();
    float* rewards = blocks_.rewards.data();
    uint8_t* terminated = blocks_.terminated.data();
    uint8_t* truncated = blocks_.truncated.data();
    uint8_t* done = blocks_.done.data();
    int* episode_steps = blocks_.episode_steps.data();
    for (size_t k = 0; k < copies; ++k) {
      const size_t first = k * agents;
      Pose* p = poses + first;
      const Cell* d = destinations + first;
      uint8_t* a = arrived + first;
      StepGridAgents<kMode>(config, n, actions + first, p, d, a, rewards + first, observations + first * size);
      bool all_arrived = true;
      for (size_t i = 0; i < agents; ++i) {
        terminated[first + i] = a[i];
        all_arrived = all_arrived & (a[i] != 0);
      }
      const int steps = episode_steps[k] + 1;
      const bool limit = steps >= max_steps;
      // As GridNavigation::truncated(): the limit with agents still running.
      truncated[k] = limit & !all_arrived;
      const bool ended = all_arrived | limit;
      done[k] = ended;
      episode_steps[k] = ended ? 0 : steps;
    }
    // The copies whose episode ended (a few in a hundred), apart: the loop
    // above makes no call, and keeps its values in registers. Eight flags
    // are read at a time.
    size_t k = 0;
    for (; k + 8 <= copies; k += 8) {
      uint64_t flags;
      std::memcpy(&flags, done + k, sizeof(flags));
      if (flags == 0) continue;
      for (size_t j = k; j < k + 8; ++j) {
        if (done[j]) EndEpisode(j);
      }
    }
    for (; k < copies; ++k) {
      if (done[k]) EndEpisode(k);
    }
  }

  // Copy k's episode has ended: the observation the step wrote is its final
  // one; then its next episode, and that episode's first observation.
  [[gnu::noinline]] void EndEpisode(size_t k) {
    const size_t first = k * agents_;
    float* observation = &blocks_.observations[k * size_];
    std::copy(observation, observation + size_, &blocks_.final_observations[k * size_]);
    StartGridEpisode(config_, rngs_[k], &poses_[first], &destinations_[first], &arrived_[first]);
    WriteGridObservations(config_.observation, config_.num_agents, &poses_[first], &destinations_[first],
                          observation);
  }

  GridConfig config_;
  EnvSpec spec_;
  EnvBatchBlocks blocks_;
  size_t agents_;
  size_t size_;  // Every agent's observation floats, per copy.
  std::vector<Rng> rngs_;
  std::vector<Pose> poses_;        // copies x agents
  std::vector<Cell> destinations_;  // copies x agents
  std::vector<uint8_t> arrived_;   // copies x agents: of the running episode (terminated() of the copy)
  std::vector<float> zero_rewards_;
  std::vector<GridBatchCopy> copies_;
};

const EnvSpec& GridBatchCopy::spec() const { return batch_->spec_; }

std::span<const float> GridBatchCopy::observations() const {
  return std::span<const float>(batch_->blocks_.observations).subspan(k_ * batch_->size_, batch_->size_);
}

// The rewards block holds the last step's; a copy that has just started an
// episode shows zeros, as a reset environment does.
std::span<const float> GridBatchCopy::rewards() const {
  if (step_count() == 0) return batch_->zero_rewards_;
  return std::span<const float>(batch_->blocks_.rewards).subspan(k_ * batch_->agents_, batch_->agents_);
}

std::span<const uint8_t> GridBatchCopy::terminated() const {
  return std::span<const uint8_t>(batch_->arrived_).subspan(k_ * batch_->agents_, batch_->agents_);
}

bool GridBatchCopy::truncated() const { return !all_terminated() && step_count() >= batch_->config_.max_steps; }

int GridBatchCopy::step_count() const { return batch_->blocks_.episode_steps[static_cast<size_t>(k_)]; }

void GridBatchCopy::Save(ByteWriter& out) const {
  const size_t first = static_cast<size_t>(k_) * batch_->agents_;
  const auto poses = batch_->poses_.begin() + static_cast<ptrdiff_t>(first);
  const auto destinations = batch_->destinations_.begin() + static_cast<ptrdiff_t>(first);
  const std::span<const uint8_t> arrived = terminated();
  const std::span<const float> last_rewards = rewards();
  GridState state;
  state.rng = batch_->rngs_[static_cast<size_t>(k_)].state();
  state.poses.assign(poses, poses + static_cast<ptrdiff_t>(batch_->agents_));
  state.destinations.assign(destinations, destinations + static_cast<ptrdiff_t>(batch_->agents_));
  state.arrived.assign(arrived.begin(), arrived.end());
  state.rewards.assign(last_rewards.begin(), last_rewards.end());
  state.step_count = step_count();
  WriteGridState(state, out);
}

}  // namespace

std::unique_ptr<EnvBatch> MakeGridBatch(const GridConfig& config, const EnvBatchBlocks& blocks) {
  return std::make_unique<GridBatch>(config, blocks);
}

}  // namespace imbue
