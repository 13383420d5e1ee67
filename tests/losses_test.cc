// The critic TD loss and the regularized actor loss of Algorithm 1, in double
// precision, against finite differences of the loss written out independently.

#include "imbue/algo/losses.h"

#include <cmath>

#include <gtest/gtest.h>

#include "test_util.h"

namespace imbue {
namespace {

using Md = nn::Matrix<double>;
using Vd = nn::Vector<double>;
using MlpD = nn::BasicMlp<double>;
using imbue::testing::GradientsMatch;
using imbue::testing::NumericGradient;

Md RandomMatrix(int rows, int cols, unsigned seed) {
  std::srand(seed);
  return Md::Random(rows, cols);
}

TEST(CriticTdLoss, ValueAndGradientMatchFiniteDifferences) {
  Rng rng(1);
  MlpD critic({5, 8, 2, 1, nn::OutputActivation::kIdentity}, rng);
  const Md x = RandomMatrix(5, 7, 2);
  const Md y = 3.0 * RandomMatrix(1, 7, 3);
  // The loss by definition: (1/B) sum_b (Q(x_b) - y_b)^2.
  auto loss = [&] { return (critic.Forward(x) - y).squaredNorm() / 7.0; };
  const double expected = loss();

  LossScratch<double> scratch;
  critic.ZeroGradients();
  const double value = CriticTdLoss(critic, x, y, scratch);
  EXPECT_NEAR(value, expected, 1e-12);
  const Eigen::VectorXd analytic = critic.gradients();
  const Eigen::VectorXd numeric = NumericGradient(loss, critic.parameters().data(), critic.num_parameters());
  EXPECT_TRUE(GradientsMatch(analytic, numeric));
  EXPECT_GT(analytic.cwiseAbs().maxCoeff(), 1e-3);
}

TEST(CriticTdLoss, ZeroWhenTheTargetIsTheCriticsOutput) {
  Rng rng(4);
  MlpD critic({3, 4, 2, 1, nn::OutputActivation::kIdentity}, rng);
  const Md x = RandomMatrix(3, 5, 5);
  const Md y = critic.Forward(x);
  LossScratch<double> scratch;
  critic.ZeroGradients();
  EXPECT_NEAR(CriticTdLoss(critic, x, y, scratch), 0.0, 1e-24);
  EXPECT_LT(critic.gradients().cwiseAbs().maxCoeff(), 1e-12);
}

// Independent penalties, straight from the formulas of the spec and regularizer.h.
double PenaltyByDefinition(RegularizerKind kind, const Md& mu, const Vd& prior, double floor) {
  const double m = mu.rows(), b = mu.cols();
  double total = 0;
  switch (kind) {
    case RegularizerKind::kBatchMeanL2:
      for (int j = 0; j < mu.rows(); ++j) {
        const double mean = mu.row(j).sum() / b;
        total += (mean - prior(j)) * (mean - prior(j));
      }
      return total / m;
    case RegularizerKind::kPerStateL2:
      for (int s = 0; s < mu.cols(); ++s)
        for (int j = 0; j < mu.rows(); ++j) total += (mu(j, s) - prior(j)) * (mu(j, s) - prior(j));
      return total / (m * b);
    case RegularizerKind::kPerStateKl:
      for (int s = 0; s < mu.cols(); ++s)
        for (int j = 0; j < mu.rows(); ++j) total += mu(j, s) * std::log(mu(j, s) / std::max(prior(j), floor));
      return total / b;
    case RegularizerKind::kMaskedKl:
      // The per-state KL over what the mask leaves (a masked mu is exactly 0: 0 log 0 = 0).
      for (int s = 0; s < mu.cols(); ++s)
        for (int j = 0; j < mu.rows(); ++j)
          if (mu(j, s) > 0) total += mu(j, s) * std::log(mu(j, s) / std::max(prior(j), floor));
      return total / b;
    case RegularizerKind::kMasking:
      return 0;  // Masking removes actions from the softmax; it has no penalty.
    case RegularizerKind::kEntropy:
      for (int s = 0; s < mu.cols(); ++s)
        for (int j = 0; j < mu.rows(); ++j) total += mu(j, s) * std::log(mu(j, s));
      return total / b;
  }
  return 0;
}

struct ActorSetup {
  static constexpr int kObs = 2, kActions = 3, kAgents = 2, kBatch = 6;
  static constexpr int kCriticInput = kAgents * (kObs + kActions);  // 10
  MlpD actor, critic;
  Md observations;   // [N * obs, B]
  Md other_actions;  // [M, B] of the agent that is not updated.
  Vd prior;
  explicit ActorSetup(unsigned seed) {
    Rng rng(seed);
    actor = MlpD({kObs, 6, 2, kActions, nn::OutputActivation::kSoftmax}, rng);
    critic = MlpD({kCriticInput, 7, 2, 1, nn::OutputActivation::kIdentity}, rng);
    // Larger actor weights keep mu away from uniform, so the penalties are not flat.
    actor.parameters() *= 3.0;
    observations = 2.0 * RandomMatrix(kAgents * kObs, kBatch, seed + 1);
    Md softmax_input = RandomMatrix(kActions, kBatch, seed + 2);
    other_actions = softmax_input.array().exp().matrix();
    for (int b = 0; b < kBatch; ++b) other_actions.col(b) /= other_actions.col(b).sum();
    prior.resize(3);
    prior << 0.0, 0.6, 0.4;
  }
  // The critic input for agent `agent` being updated: all observations, the
  // other agent's actions in its rows; the updated agent's rows are filled later.
  Md CriticInput(int agent) const {
    Md input = Md::Constant(kCriticInput, kBatch, -99.0);
    input.topRows(kAgents * kObs) = observations;
    const int other = 1 - agent;
    input.middleRows(kAgents * kObs + other * kActions, kActions) = other_actions;
    return input;
  }
  Md AgentObservation(int agent) const { return observations.middleRows(agent * kObs, kObs); }
};

void CheckActorLoss(RegularizerKind kind, int agent, double lambda, unsigned seed) {
  SCOPED_TRACE(::testing::Message() << RegularizerKindName(kind) << ", agent " << agent << ", lambda " << lambda);
  ActorSetup s(seed);
  // The masking kinds' actors give the prior's forbidden action exactly 0.
  if (kind == RegularizerKind::kMaskedKl || kind == RegularizerKind::kMasking) s.actor.SetOutputMask({0, 1, 1});
  const Eigen::Index action_row = ActorSetup::kAgents * ActorSetup::kObs + agent * ActorSetup::kActions;
  const Md observation = s.AgentObservation(agent);
  const double floor = 1e-3;

  // The total loss by definition: -mean_B Q(o, .., mu_i(o_i), ..) + lambda * penalty(mu_i).
  auto total_loss = [&](double* q_mean_out, double* penalty_out) {
    Md mu = s.actor.Forward(observation);
    Md input = s.CriticInput(agent);
    input.middleRows(action_row, ActorSetup::kActions) = mu;
    const double q_mean = s.critic.Forward(input).mean();
    const double penalty = PenaltyByDefinition(kind, mu, s.prior, floor);
    if (q_mean_out) *q_mean_out = q_mean;
    if (penalty_out) *penalty_out = penalty;
    return -q_mean + lambda * penalty;
  };
  double expected_q = 0, expected_penalty = 0;
  const double expected_total = total_loss(&expected_q, &expected_penalty);

  Md critic_input = s.CriticInput(agent);
  const Md critic_input_before = critic_input;
  const Eigen::VectorXd critic_parameters = s.critic.parameters();
  LossScratch<double> scratch;
  s.actor.ZeroGradients();
  s.critic.ZeroGradients();
  const ActorLossValue value = ActorLoss(s.actor, s.critic, observation, critic_input, action_row, kind, s.prior,
                                         lambda, floor, scratch);
  EXPECT_NEAR(value.q_mean, expected_q, 1e-12);
  EXPECT_NEAR(value.penalty, expected_penalty, 1e-12);
  EXPECT_NEAR(value.total, expected_total, 1e-12);

  // Only the actor receives gradient; the critic's stay exactly zero and its parameters untouched.
  EXPECT_EQ(s.critic.gradients(), Eigen::VectorXd::Zero(s.critic.num_parameters()));
  EXPECT_EQ(s.critic.parameters(), critic_parameters);
  // The rows outside agent i's action rows are left as they were.
  Md outside = critic_input;
  outside.middleRows(action_row, ActorSetup::kActions) = critic_input_before.middleRows(action_row, 3);
  EXPECT_EQ(outside, critic_input_before);
  // ... and agent i's rows hold mu_i(o_i).
  EXPECT_TRUE(critic_input.middleRows(action_row, 3).isApprox(s.actor.Forward(observation), 1e-14));

  const Eigen::VectorXd analytic = s.actor.gradients();
  auto f = [&] { return total_loss(nullptr, nullptr); };
  const Eigen::VectorXd numeric = NumericGradient(f, s.actor.parameters().data(), s.actor.num_parameters());
  EXPECT_TRUE(GradientsMatch(analytic, numeric));
  EXPECT_GT(analytic.cwiseAbs().maxCoeff(), 1e-4);
}

TEST(ActorLoss, BatchMeanL2GradientMatchesFiniteDifferences) {
  CheckActorLoss(RegularizerKind::kBatchMeanL2, 1, 2.0, 10);
  CheckActorLoss(RegularizerKind::kBatchMeanL2, 0, 2.0, 11);
}

TEST(ActorLoss, PerStateL2GradientMatchesFiniteDifferences) {
  CheckActorLoss(RegularizerKind::kPerStateL2, 1, 2.0, 12);
  CheckActorLoss(RegularizerKind::kPerStateL2, 0, 20.0, 13);
}

TEST(ActorLoss, PerStateKlGradientMatchesFiniteDifferences) {
  CheckActorLoss(RegularizerKind::kPerStateKl, 1, 2.0, 14);
  CheckActorLoss(RegularizerKind::kPerStateKl, 0, 0.5, 15);
}

TEST(ActorLoss, MaskedKlGradientMatchesFiniteDifferences) {
  CheckActorLoss(RegularizerKind::kMaskedKl, 1, 2.0, 19);
  CheckActorLoss(RegularizerKind::kMaskedKl, 0, 0.5, 20);
}

TEST(ActorLoss, EntropyGradientMatchesFiniteDifferences) {
  CheckActorLoss(RegularizerKind::kEntropy, 1, 2.0, 17);
  CheckActorLoss(RegularizerKind::kEntropy, 0, 0.5, 18);
}

TEST(ActorLoss, LambdaZeroIsPlainPolicyGradient) {
  CheckActorLoss(RegularizerKind::kPerStateKl, 1, 0.0, 16);
}

TEST(ActorLoss, RegularizerTermScalesWithLambda) {
  // The gradient is linear in lambda: g(lambda) = g(0) + lambda * g_R.
  auto gradient = [](double lambda) {
    ActorSetup s(20);
    Md critic_input = s.CriticInput(1);
    LossScratch<double> scratch;
    s.actor.ZeroGradients();
    ActorLoss(s.actor, s.critic, s.AgentObservation(1), critic_input, 7, RegularizerKind::kPerStateL2, s.prior,
              lambda, 1e-3, scratch);
    return Eigen::VectorXd(s.actor.gradients());
  };
  const Eigen::VectorXd g0 = gradient(0.0), g1 = gradient(1.0), g3 = gradient(3.0);
  EXPECT_TRUE((g3 - g0).isApprox(3.0 * (g1 - g0), 1e-10));
  EXPECT_GT((g1 - g0).norm(), 1e-6);
}

}  // namespace
}  // namespace imbue
