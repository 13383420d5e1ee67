// One Maddpg update against Algorithm 1 assembled by hand from the pieces the
// other tests check: TD target with the arrival mask, critic step, actor step on
// the updated critic, soft target updates.

#include "imbue/algo/maddpg.h"

#include <cmath>
#include <string>

#include <gtest/gtest.h>

namespace imbue {
namespace {

MaddpgConfig Config() {
  MaddpgConfig config;
  config.gamma = 0.9;
  config.tau = 0.1;
  config.hidden_width = 8;
  config.hidden_layers = 2;
  config.actor_optimizer = {0.01};
  config.critic_optimizer = {0.02};
  config.batch_size = 16;
  config.reward_scale = 0.5;
  config.regularizer = RegularizerKind::kPerStateL2;
  return config;
}

ReplayBatch Batch(int agents, int obs, int batch, unsigned seed) {
  std::srand(seed);
  ReplayBatch b;
  b.observations = 3.0f * Eigen::MatrixXf::Random(agents * obs, batch);
  b.actions = Eigen::MatrixXf::Random(agents * 3, batch).cwiseAbs();
  b.rewards = -3.0f * Eigen::MatrixXf::Random(agents, batch).cwiseAbs();
  b.next_observations = 3.0f * Eigen::MatrixXf::Random(agents * obs, batch);
  b.next_arrived = Eigen::MatrixXf::Zero(agents, batch);
  for (int k = 0; k < batch; k += 3) b.next_arrived(0, k) = 1.0f;
  return b;
}

void ExpectClose(const Eigen::VectorXf& actual, const Eigen::VectorXf& expected, const char* what) {
  ASSERT_EQ(actual.size(), expected.size()) << what;
  const float scale = std::max(1.0f, expected.cwiseAbs().maxCoeff());
  EXPECT_LE((actual - expected).cwiseAbs().maxCoeff(), 1e-5f * scale) << what;
}

TEST(Maddpg, NetworkShapesFollowTheSpec) {
  Maddpg maddpg(Config(), {AgentSpec{{0.0, 0.6, 0.4}, 2.0}, AgentSpec{{0.4, 0.6, 0.0}, 2.0}}, 6, 3, 1);
  for (int i = 0; i < 2; ++i) {
    const nn::MlpShape& actor = maddpg.agent(i).actor.shape();
    EXPECT_EQ(actor.input, 6);
    EXPECT_EQ(actor.output, 3);
    EXPECT_EQ(actor.output_activation, nn::OutputActivation::kSoftmax);
    const nn::MlpShape& critic = maddpg.agent(i).critic.shape();
    EXPECT_EQ(critic.input, 2 * 6 + 2 * 3);  // All observations and all actions.
    EXPECT_EQ(critic.output, 1);
    EXPECT_EQ(critic.output_activation, nn::OutputActivation::kIdentity);
    // Targets start as copies.
    EXPECT_EQ(maddpg.agent(i).target_actor.parameters(), maddpg.agent(i).actor.parameters());
    EXPECT_EQ(maddpg.agent(i).target_critic.parameters(), maddpg.agent(i).critic.parameters());
  }
  EXPECT_NE(maddpg.agent(0).actor.parameters(), maddpg.agent(1).actor.parameters());
  EXPECT_THROW(Maddpg(Config(), {AgentSpec{{0.5, 0.5}, 2.0}}, 2, 3, 1), std::invalid_argument);
}

TEST(Maddpg, ActGivesEachAgentsDistribution) {
  Maddpg maddpg(Config(), {AgentSpec{{0.0, 0.6, 0.4}, 2.0}, AgentSpec{{0.4, 0.6, 0.0}, 2.0}}, 2, 3, 1);
  Eigen::MatrixXf obs(2, 2);
  obs << 1, -2,
         3, 0.5;
  Eigen::MatrixXf distributions;
  maddpg.Act(obs, distributions);
  ASSERT_EQ(distributions.rows(), 3);
  ASSERT_EQ(distributions.cols(), 2);
  for (int i = 0; i < 2; ++i) {
    const Eigen::MatrixXf expected = maddpg.agent(i).actor.Forward(obs.col(i));
    EXPECT_TRUE(distributions.col(i).isApprox(expected.col(0), 1e-6f));
    EXPECT_NEAR(distributions.col(i).sum(), 1.0f, 1e-6f);
  }
}

TEST(Maddpg, SingleAgentUpdateIsAlgorithmOne) {
  const MaddpgConfig config = Config();
  const AgentSpec spec{{0.0, 0.6, 0.4}, 1.5};
  Maddpg maddpg(config, {spec}, 2, 3, 7);
  // Make the targets differ from the online networks, as they do mid-run.
  maddpg.agent(0).target_actor.parameters().array() += 0.05f;
  maddpg.agent(0).target_critic.parameters().array() -= 0.05f;
  const ReplayBatch batch = Batch(1, 2, 16, 3);

  // The expectation, on copies of agent 0's networks and optimizers.
  MaddpgAgent a = maddpg.agent(0);
  const Eigen::MatrixXf& next_mu = a.target_actor.Forward(batch.next_observations);
  Eigen::MatrixXf next_input(5, 16);
  next_input << batch.next_observations, next_mu;
  const Eigen::MatrixXf next_q = a.target_critic.Forward(next_input);
  Eigen::MatrixXf y(1, 16);
  for (int b = 0; b < 16; ++b) {
    y(0, b) = 0.5f * batch.rewards(0, b) + 0.9f * (1.0f - batch.next_arrived(0, b)) * next_q(0, b);
  }
  Eigen::MatrixXf input(5, 16);
  input << batch.observations, batch.actions;
  LossScratch<float> scratch;
  a.critic.ZeroGradients();
  const float critic_loss = CriticTdLoss(a.critic, input, y, scratch);
  a.critic_optimizer.Step(a.critic.parameters(), a.critic.gradients());
  a.actor.ZeroGradients();
  Eigen::MatrixXf actor_input = input;
  const ActorLossValue actor_loss = ActorLoss(a.actor, a.critic, batch.observations, actor_input, 2,
                                              config.regularizer, a.prior, 1.5f, 1e-3f, scratch);
  const Eigen::VectorXf mean_action = a.actor.output().rowwise().mean();
  a.actor_optimizer.Step(a.actor.parameters(), a.actor.gradients());
  const Eigen::VectorXf target_actor = 0.1f * a.actor.parameters() + 0.9f * a.target_actor.parameters();
  const Eigen::VectorXf target_critic = 0.1f * a.critic.parameters() + 0.9f * a.target_critic.parameters();

  std::vector<AgentUpdateStats> stats;
  maddpg.Update(batch, stats);
  ASSERT_EQ(stats.size(), 1u);
  const MaddpgAgent& got = maddpg.agent(0);
  ExpectClose(got.critic.parameters(), a.critic.parameters(), "critic");
  ExpectClose(got.actor.parameters(), a.actor.parameters(), "actor");
  ExpectClose(got.target_actor.parameters(), target_actor, "target actor");
  ExpectClose(got.target_critic.parameters(), target_critic, "target critic");
  EXPECT_EQ(got.critic_optimizer.step(), 1);
  EXPECT_EQ(got.actor_optimizer.step(), 1);
  EXPECT_NEAR(stats[0].critic_loss, critic_loss, 1e-5 * std::max(1.0f, critic_loss));
  EXPECT_NEAR(stats[0].actor_loss, actor_loss.total, 1e-5 * std::max(1.0, std::abs(actor_loss.total)));
  EXPECT_NEAR(stats[0].regularizer_loss, actor_loss.penalty, 1e-6);
  ExpectClose(stats[0].mean_action, mean_action, "mean action");
}

TEST(Maddpg, ArrivedTransitionsDoNotBootstrap) {
  // With every next state arrived, y = s r whatever the target networks say:
  // two models that differ only in their target critics update their critics alike.
  const MaddpgConfig config = Config();
  Maddpg a(config, {AgentSpec{{0.0, 0.6, 0.4}, 2.0}}, 2, 3, 11);
  Maddpg b = a;
  b.agent(0).target_critic.parameters().setRandom();
  b.agent(0).target_actor.parameters().setRandom();
  ReplayBatch batch = Batch(1, 2, 16, 4);
  batch.next_arrived.setOnes();
  std::vector<AgentUpdateStats> sa, sb;
  a.Update(batch, sa);
  b.Update(batch, sb);
  EXPECT_EQ(a.agent(0).critic.parameters(), b.agent(0).critic.parameters());
  EXPECT_EQ(sa[0].critic_loss, sb[0].critic_loss);

  // Not arrived: now the target critic matters.
  Maddpg c(config, {AgentSpec{{0.0, 0.6, 0.4}, 2.0}}, 2, 3, 11);
  Maddpg d = c;
  d.agent(0).target_critic.parameters().setRandom();
  batch.next_arrived.setZero();
  c.Update(batch, sa);
  d.Update(batch, sb);
  EXPECT_NE(c.agent(0).critic.parameters(), d.agent(0).critic.parameters());
}

// Two agents, by hand: agent i's critic sees o, a from the batch and mu'(o');
// its actor step sees the other agent's action from the batch ("replay") or
// from the other's actor before this update ("current"), on one or two threads.
TEST(Maddpg, TwoAgentUpdateIsAlgorithmOneForEachAgent) {
  for (const OtherActions other : {OtherActions::kCurrentPolicies, OtherActions::kReplay}) {
    for (const int threads : {1, 2}) {
      MaddpgConfig config = Config();
      config.other_actions = other;
      config.agent_threads = threads;
      const std::vector<AgentSpec> specs = {AgentSpec{{0.0, 0.6, 0.4}, 2.0}, AgentSpec{{0.4, 0.6, 0.0}, 0.5}};
      Maddpg maddpg(config, specs, 2, 3, 21);
      for (int i = 0; i < 2; ++i) maddpg.agent(i).target_critic.parameters().array() += 0.03f * (i + 1);
      const ReplayBatch batch = Batch(2, 2, 16, 22);
      const std::string label = std::string(OtherActionsName(other)) + ", threads " + std::to_string(threads);

      MaddpgAgent a[2] = {maddpg.agent(0), maddpg.agent(1)};
      Eigen::MatrixXf next_input(10, 16), input(10, 16), actor_input(10, 16);
      next_input.topRows(4) = batch.next_observations;
      input << batch.observations, batch.actions;
      actor_input = input;
      for (int j = 0; j < 2; ++j) {
        next_input.middleRows(4 + 3 * j, 3) = a[j].target_actor.Forward(batch.next_observations.middleRows(2 * j, 2));
        if (other == OtherActions::kCurrentPolicies) {
          actor_input.middleRows(4 + 3 * j, 3) = a[j].actor.Forward(batch.observations.middleRows(2 * j, 2));
        }
      }
      std::vector<AgentUpdateStats> stats;
      maddpg.Update(batch, stats);
      ASSERT_EQ(stats.size(), 2u);
      for (int i = 0; i < 2; ++i) {
        const Eigen::MatrixXf next_q = a[i].target_critic.Forward(next_input);
        Eigen::MatrixXf y(1, 16);
        for (int b = 0; b < 16; ++b) {
          y(0, b) = 0.5f * batch.rewards(i, b) + 0.9f * (1.0f - batch.next_arrived(i, b)) * next_q(0, b);
        }
        LossScratch<float> scratch;
        a[i].critic.ZeroGradients();
        const float critic_loss = CriticTdLoss(a[i].critic, input, y, scratch);
        a[i].critic_optimizer.Step(a[i].critic.parameters(), a[i].critic.gradients());
        a[i].actor.ZeroGradients();
        Eigen::MatrixXf own_input = actor_input;
        const ActorLossValue actor_loss =
            ActorLoss(a[i].actor, a[i].critic, batch.observations.middleRows(2 * i, 2), own_input, 4 + 3 * i,
                      config.regularizer, a[i].prior, static_cast<float>(specs[i].lambda), 1e-3f, scratch);
        a[i].actor_optimizer.Step(a[i].actor.parameters(), a[i].actor.gradients());

        const MaddpgAgent& got = maddpg.agent(i);
        SCOPED_TRACE(label + ", agent " + std::to_string(i));
        ExpectClose(got.critic.parameters(), a[i].critic.parameters(), "critic");
        ExpectClose(got.actor.parameters(), a[i].actor.parameters(), "actor");
        EXPECT_NEAR(stats[i].critic_loss, critic_loss, 1e-5 * std::max(1.0f, critic_loss));
        EXPECT_NEAR(stats[i].actor_loss, actor_loss.total, 1e-5 * std::max(1.0, std::abs(actor_loss.total)));
      }
    }
  }
}

// Splitting the batch over threads (batch_threads) sums the same per-sample
// terms in another order: the parameters, losses and mean actions must match
// the whole-batch update to float rounding, for uneven parts, clipping, one
// and two agents and every regularizer (batch_mean_l2 needs the whole batch's
// mean in each part).
TEST(Maddpg, SplitBatchUpdateMatchesTheWholeBatch) {
  for (const RegularizerKind regularizer :
       {RegularizerKind::kBatchMeanL2, RegularizerKind::kPerStateL2, RegularizerKind::kPerStateKl,
        RegularizerKind::kEntropy, RegularizerKind::kMaskedKl}) {
    for (const int agents : {1, 2}) {
      for (const int threads : {2, 3}) {
        for (const double clip : {0.0, 0.05}) {
          MaddpgConfig config = Config();
          config.regularizer = regularizer;
          config.gradient_clip = clip;
          std::vector<AgentSpec> specs = {AgentSpec{{0.0, 0.6, 0.4}, 2.0}};
          if (agents == 2) specs.push_back(AgentSpec{{0.4, 0.6, 0.0}, 0.5});
          Maddpg whole(config, specs, 2, 3, 31);
          config.batch_threads = threads;
          Maddpg split(config, specs, 2, 3, 31);
          ASSERT_EQ(whole.agent(0).actor.parameters(), split.agent(0).actor.parameters());
          std::vector<AgentUpdateStats> whole_stats, split_stats;
          for (int k = 0; k < 3; ++k) {
            const ReplayBatch batch = Batch(agents, 2, 16, 40 + k);
            whole.Update(batch, whole_stats);
            split.Update(batch, split_stats);
          }
          SCOPED_TRACE(std::string(RegularizerKindName(regularizer)) + ", " + std::to_string(agents) +
                       " agent(s), " + std::to_string(threads) + " threads, clip " + std::to_string(clip));
          ASSERT_EQ(split_stats.size(), static_cast<size_t>(agents));
          for (int i = 0; i < agents; ++i) {
            ExpectClose(split.agent(i).actor.parameters(), whole.agent(i).actor.parameters(), "actor");
            ExpectClose(split.agent(i).critic.parameters(), whole.agent(i).critic.parameters(), "critic");
            ExpectClose(split.agent(i).target_actor.parameters(), whole.agent(i).target_actor.parameters(),
                        "target actor");
            ExpectClose(split.agent(i).target_critic.parameters(), whole.agent(i).target_critic.parameters(),
                        "target critic");
            EXPECT_EQ(split.agent(i).actor_optimizer.step(), 3);
            EXPECT_EQ(split.agent(i).critic_optimizer.step(), 3);
            EXPECT_NEAR(split_stats[i].critic_loss, whole_stats[i].critic_loss,
                        1e-5 * std::max(1.0, whole_stats[i].critic_loss));
            EXPECT_NEAR(split_stats[i].actor_loss, whole_stats[i].actor_loss,
                        1e-5 * std::max(1.0, std::abs(whole_stats[i].actor_loss)));
            EXPECT_NEAR(split_stats[i].regularizer_loss, whole_stats[i].regularizer_loss,
                        1e-5 * std::max(1.0, whole_stats[i].regularizer_loss));
            ExpectClose(split_stats[i].mean_action, whole_stats[i].mean_action, "mean action");
            EXPECT_TRUE(split_stats[i].divergence.empty()) << split_stats[i].divergence;
          }
          // The split changes the last bits only: it must not be the identity
          // on the update (a split that skipped a part would also differ).
          EXPECT_NE(split.agent(0).critic.parameters(), Maddpg(config, specs, 2, 3, 31).agent(0).critic.parameters());
        }
      }
    }
  }
}

TEST(Maddpg, SplitBatchAndAgentThreadsAreExclusive) {
  MaddpgConfig config = Config();
  config.batch_threads = 2;
  config.agent_threads = 2;
  EXPECT_THROW(Maddpg(config, {AgentSpec{{0.0, 0.6, 0.4}, 2.0}}, 2, 3, 1), std::invalid_argument);
}

TEST(Maddpg, TwoAgentUpdateTouchesBothAndStaysFinite) {
  const MaddpgConfig config = Config();
  Maddpg maddpg(config, {AgentSpec{{0.0, 0.6, 0.4}, 2.0}, AgentSpec{{0.4, 0.6, 0.0}, 2.0}}, 2, 3, 5);
  const Maddpg before = maddpg;
  const ReplayBatch batch = Batch(2, 2, 16, 6);
  std::vector<AgentUpdateStats> stats;
  for (int k = 0; k < 3; ++k) maddpg.Update(batch, stats);
  ASSERT_EQ(stats.size(), 2u);
  for (int i = 0; i < 2; ++i) {
    EXPECT_NE(maddpg.agent(i).actor.parameters(), before.agent(i).actor.parameters());
    EXPECT_NE(maddpg.agent(i).critic.parameters(), before.agent(i).critic.parameters());
    EXPECT_TRUE(maddpg.agent(i).actor.parameters().allFinite());
    EXPECT_TRUE(maddpg.agent(i).critic.parameters().allFinite());
    EXPECT_TRUE(std::isfinite(stats[i].critic_loss));
    EXPECT_NEAR(stats[i].mean_action.sum(), 1.0f, 1e-5f);
  }
}

}  // namespace
// The masking regularizer: each agent's forbidden actions (prior 0) have
// probability exactly 0 from its actor and its target actor, before and
// after updates, also in a split update and in a copy of the model.
TEST(Maddpg, MaskingRemovesForbiddenActionsFromEveryActor) {
  for (const int batch_threads : {1, 2}) {
    MaddpgConfig config = Config();
    config.regularizer = RegularizerKind::kMasking;
    config.batch_threads = batch_threads;
    Maddpg maddpg(config, {AgentSpec{{0.0, 0.6, 0.4}, 2.0}, AgentSpec{{0.4, 0.6, 0.0}, 2.0}}, 2, 3, 5);
    const ReplayBatch batch = Batch(2, 2, 16, 4);
    std::vector<AgentUpdateStats> stats;
    for (int u = 0; u < 20; ++u) maddpg.Update(batch, stats);
    EXPECT_EQ(stats[0].regularizer_loss, 0.0);
    const Eigen::MatrixXf x = 3.0f * Eigen::MatrixXf::Random(4, 64);
    for (int i = 0; i < 2; ++i) {
      const int forbidden = i == 0 ? 0 : 2;
      const Eigen::MatrixXf own = x.middleRows(2 * i, 2);
      const Eigen::MatrixXf mu = maddpg.agent(i).actor.Forward(own);
      const Eigen::MatrixXf target = maddpg.agent(i).target_actor.Forward(own);
      EXPECT_EQ(mu.row(forbidden).cwiseAbs().maxCoeff(), 0.0f);
      EXPECT_EQ(target.row(forbidden).cwiseAbs().maxCoeff(), 0.0f);
      EXPECT_GT(mu.row(1).minCoeff(), 0.0f);
      EXPECT_EQ(stats[i].mean_action(forbidden), 0.0f);
    }
    // Without masking the same model gives the forbidden actions mass.
    config.regularizer = RegularizerKind::kPerStateL2;
    Maddpg plain(config, {AgentSpec{{0.0, 0.6, 0.4}, 2.0}, AgentSpec{{0.4, 0.6, 0.0}, 2.0}}, 2, 3, 5);
    EXPECT_GT(plain.agent(0).actor.Forward(x.topRows(2)).row(0).minCoeff(), 0.0f);
  }
}

// masked_kl: the mask of masking, and the per-state KL's pull among the
// allowed actions, which masking alone does not have: with a prior of 0.9
// and 0.1 on the allowed two, the policy comes to favour the first in every
// state, and the forbidden one stays at exactly 0.
TEST(Maddpg, MaskedKlForbidsExactlyAndPullsTheRestTowardThePrior) {
  for (const RegularizerKind kind : {RegularizerKind::kMaskedKl, RegularizerKind::kMasking}) {
    MaddpgConfig config = Config();
    config.regularizer = kind;
    Maddpg maddpg(config, {AgentSpec{{0.0, 0.9, 0.1}, 50.0}}, 2, 3, 5);
    const ReplayBatch batch = Batch(1, 2, 16, 4);
    std::vector<AgentUpdateStats> stats;
    for (int u = 0; u < 300; ++u) maddpg.Update(batch, stats);
    const Eigen::MatrixXf x = 3.0f * Eigen::MatrixXf::Random(2, 64);
    const Eigen::MatrixXf mu = maddpg.agent(0).actor.Forward(x);
    EXPECT_EQ(mu.row(0).cwiseAbs().maxCoeff(), 0.0f);
    if (kind == RegularizerKind::kMaskedKl) {
      EXPECT_GT(stats[0].regularizer_loss, 0.0);
      EXPECT_GT((mu.row(1) - mu.row(2)).minCoeff(), 0.3f) << mu;
      EXPECT_NEAR(mu.row(1).mean(), 0.9f, 0.1f);
    } else {
      EXPECT_EQ(stats[0].regularizer_loss, 0.0);
    }
  }
}

}  // namespace imbue
