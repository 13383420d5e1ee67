// The FIFO replay ring: overwriting, consistent samples, seeding, uniformity.

#include "imbue/replay/replay_buffer.h"

#include <cmath>
#include <map>
#include <set>

#include <gtest/gtest.h>

namespace imbue {
namespace {

// Transition k of a single agent (obs 2, M 3), every field a function of k.
struct Transition {
  Eigen::MatrixXf obs, actions, next_obs;
  float reward;
  uint8_t arrived;
  explicit Transition(int k) : obs(2, 1), actions(3, 1), next_obs(2, 1) {
    obs << k, 10.0f * k;
    actions << k + 0.5f, k + 0.25f, -k;
    next_obs << k + 1.0f, 100.0f * k;
    reward = -2.0f * k;
    arrived = k % 3 == 0;
  }
  void AddTo(ReplayBuffer& buffer) const { buffer.Add(obs, actions, &reward, next_obs, &arrived); }
};

// The transition index a sampled column holds, checking every field agrees with it.
int CheckColumn(const ReplayBatch& batch, int b) {
  const int k = static_cast<int>(std::lround(batch.observations(0, b)));
  const Transition t(k);
  EXPECT_EQ(batch.observations.col(b), t.obs.col(0)) << "sample " << b;
  EXPECT_EQ(batch.actions.col(b), t.actions.col(0)) << "sample " << b;
  EXPECT_EQ(batch.next_observations.col(b), t.next_obs.col(0)) << "sample " << b;
  EXPECT_EQ(batch.rewards(0, b), t.reward) << "sample " << b;
  EXPECT_EQ(batch.next_arrived(0, b), t.arrived ? 1.0f : 0.0f) << "sample " << b;
  return k;
}

TEST(ReplayBuffer, SizeGrowsToCapacityAndStops) {
  ReplayBuffer buffer(4, 1, 2, 3);
  EXPECT_EQ(buffer.size(), 0);
  EXPECT_EQ(buffer.capacity(), 4);
  for (int k = 0; k < 10; ++k) {
    Transition(k).AddTo(buffer);
    EXPECT_EQ(buffer.size(), std::min(k + 1, 4));
  }
}

TEST(ReplayBuffer, OverwritesTheOldestOnceFull) {
  ReplayBuffer buffer(4, 1, 2, 3);
  for (int k = 0; k < 6; ++k) Transition(k).AddTo(buffer);
  // Held now: 2, 3, 4, 5. 0 and 1, the oldest, are gone.
  std::multiset<int> stored;
  for (int slot = 0; slot < 4; ++slot) stored.insert(static_cast<int>(buffer.observations()(0, slot)));
  EXPECT_EQ(stored, (std::multiset<int>{2, 3, 4, 5}));

  Rng rng(1);
  ReplayBatch batch;
  std::set<int> sampled;
  for (int draw = 0; draw < 50; ++draw) {
    buffer.Sample(16, rng, &batch);
    for (int b = 0; b < 16; ++b) sampled.insert(CheckColumn(batch, b));
  }
  EXPECT_EQ(sampled, (std::set<int>{2, 3, 4, 5}));

  // One more: 2 is now the oldest and goes.
  Transition(6).AddTo(buffer);
  stored.clear();
  for (int slot = 0; slot < 4; ++slot) stored.insert(static_cast<int>(buffer.observations()(0, slot)));
  EXPECT_EQ(stored, (std::multiset<int>{3, 4, 5, 6}));
}

TEST(ReplayBuffer, SamplesOnlyFilledSlotsBeforeItIsFull) {
  ReplayBuffer buffer(100, 1, 2, 3);
  for (int k = 1; k <= 3; ++k) Transition(k).AddTo(buffer);
  Rng rng(2);
  ReplayBatch batch;
  buffer.Sample(300, rng, &batch);
  std::set<int> sampled;
  for (int b = 0; b < 300; ++b) sampled.insert(CheckColumn(batch, b));
  EXPECT_EQ(sampled, (std::set<int>{1, 2, 3}));
}

TEST(ReplayBuffer, BatchShapes) {
  ReplayBuffer buffer(8, 2, 6, 3);
  Eigen::MatrixXf obs = Eigen::MatrixXf::Ones(6, 2), actions = Eigen::MatrixXf::Ones(3, 2);
  const float rewards[2] = {0, 0};
  const uint8_t arrived[2] = {0, 0};
  buffer.Add(obs, actions, rewards, obs, arrived);
  Rng rng(3);
  ReplayBatch batch;
  buffer.Sample(5, rng, &batch);
  EXPECT_EQ(batch.observations.rows(), 12);
  EXPECT_EQ(batch.observations.cols(), 5);
  EXPECT_EQ(batch.actions.rows(), 6);
  EXPECT_EQ(batch.rewards.rows(), 2);
  EXPECT_EQ(batch.next_observations.rows(), 12);
  EXPECT_EQ(batch.next_arrived.rows(), 2);
  EXPECT_EQ(batch.next_arrived.cols(), 5);
}

TEST(ReplayBuffer, TwoAgentsAreStackedAgentByAgent) {
  ReplayBuffer buffer(16, 2, 2, 3);
  for (int k = 0; k < 10; ++k) {
    Eigen::MatrixXf obs(2, 2), actions(3, 2), next_obs(2, 2);
    obs << k, 100 + k,
           -k, -100 - k;  // Column i is agent i.
    actions << 0.1f * k, 1 + 0.1f * k,
               0.2f * k, 1 + 0.2f * k,
               0.3f * k, 1 + 0.3f * k;
    next_obs = obs.array() + 0.5f;
    const float rewards[2] = {-1.0f * k, -1000.0f - k};
    const uint8_t arrived[2] = {0, 1};
    buffer.Add(obs, actions, rewards, next_obs, arrived);
  }
  Rng rng(4);
  ReplayBatch batch;
  buffer.Sample(64, rng, &batch);
  for (int b = 0; b < 64; ++b) {
    const float k = batch.observations(0, b);
    // Rows [0, 2): agent 0's observation; rows [2, 4): agent 1's.
    EXPECT_EQ(batch.observations(1, b), -k);
    EXPECT_EQ(batch.observations(2, b), 100 + k);
    EXPECT_EQ(batch.observations(3, b), -100 - k);
    // Rows [0, 3): agent 0's action; rows [3, 6): agent 1's.
    EXPECT_FLOAT_EQ(batch.actions(0, b), 0.1f * k);
    EXPECT_FLOAT_EQ(batch.actions(2, b), 0.3f * k);
    EXPECT_FLOAT_EQ(batch.actions(3, b), 1 + 0.1f * k);
    EXPECT_FLOAT_EQ(batch.actions(5, b), 1 + 0.3f * k);
    EXPECT_EQ(batch.rewards(0, b), -k);
    EXPECT_EQ(batch.rewards(1, b), -1000.0f - k);
    EXPECT_EQ(batch.next_observations(0, b), k + 0.5f);
    EXPECT_EQ(batch.next_observations(2, b), 100 + k + 0.5f);
    EXPECT_EQ(batch.next_arrived(0, b), 0.0f);
    EXPECT_EQ(batch.next_arrived(1, b), 1.0f);
  }
}

TEST(ReplayBuffer, SameSeedSameBatch) {
  ReplayBuffer buffer(32, 1, 2, 3);
  for (int k = 0; k < 40; ++k) Transition(k).AddTo(buffer);
  Rng a(77), b(77), c(78);
  ReplayBatch ba, bb, bc;
  buffer.Sample(64, a, &ba);
  buffer.Sample(64, b, &bb);
  buffer.Sample(64, c, &bc);
  EXPECT_EQ(ba.observations, bb.observations);
  EXPECT_EQ(ba.actions, bb.actions);
  EXPECT_EQ(ba.rewards, bb.rewards);
  EXPECT_NE(ba.observations, bc.observations);
}

TEST(ReplayBuffer, EverySlotIsSampledUniformly) {
  const int capacity = 8;
  ReplayBuffer buffer(capacity, 1, 2, 3);
  for (int k = 0; k < 13; ++k) Transition(k).AddTo(buffer);  // Wrapped around: holds 5..12.
  Rng rng(5);
  ReplayBatch batch;
  std::map<int, int> counts;
  const int draws = 16000;
  buffer.Sample(draws, rng, &batch);
  for (int b = 0; b < draws; ++b) ++counts[CheckColumn(batch, b)];
  ASSERT_EQ(counts.size(), 8u);
  EXPECT_EQ(counts.begin()->first, 5);
  EXPECT_EQ(counts.rbegin()->first, 12);
  const double expected = draws / 8.0;
  double chi2 = 0;
  for (const auto& [k, count] : counts) chi2 += (count - expected) * (count - expected) / expected;
  EXPECT_LT(chi2, 40.0);  // 7 degrees of freedom; the 0.9999 quantile is about 29.9.
}

TEST(ReplayBuffer, SampleFromEmptyThrowsAndZeroCapacityIsRejected) {
  ReplayBuffer buffer(4, 1, 2, 3);
  Rng rng(6);
  ReplayBatch batch;
  EXPECT_THROW(buffer.Sample(1, rng, &batch), std::logic_error);
  EXPECT_THROW(ReplayBuffer(0, 1, 2, 3), std::invalid_argument);
}

}  // namespace
}  // namespace imbue
