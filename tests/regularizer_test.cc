// The action regularizers: penalties by hand on a tiny batch, gradients against
// finite differences, and the properties that tell the kinds apart.

#include "imbue/algo/regularizer.h"

#include <cmath>

#include <gtest/gtest.h>

#include "test_util.h"

namespace imbue {
namespace {

using Md = nn::Matrix<double>;
using Vd = nn::Vector<double>;
using imbue::testing::GradientsMatch;
using imbue::testing::NumericGradient;

constexpr RegularizerKind kKinds[] = {RegularizerKind::kBatchMeanL2, RegularizerKind::kPerStateL2,
                                      RegularizerKind::kPerStateKl, RegularizerKind::kEntropy,
                                      RegularizerKind::kMasking};

// Two states, columns [0.2, 0.5, 0.3] and [0.4, 0.3, 0.3]; prior [0, 0.6, 0.4].
Md TinyBatch() {
  Md mu(3, 2);
  mu << 0.2, 0.4,
        0.5, 0.3,
        0.3, 0.3;
  return mu;
}

Vd Prior() {
  Vd prior(3);
  prior << 0.0, 0.6, 0.4;
  return prior;
}

double Penalty(RegularizerKind kind, const Md& mu, const Vd& prior, Md* gradient = nullptr) {
  return RegularizerPenalty<double>(kind, mu, prior, 1e-3, gradient);
}

TEST(Regularizer, NamesRoundTrip) {
  EXPECT_STREQ(RegularizerKindName(RegularizerKind::kBatchMeanL2), "batch_mean_l2");
  EXPECT_STREQ(RegularizerKindName(RegularizerKind::kPerStateL2), "per_state_l2");
  EXPECT_STREQ(RegularizerKindName(RegularizerKind::kPerStateKl), "per_state_kl");
  for (RegularizerKind kind : kKinds) {
    RegularizerKind parsed;
    ASSERT_TRUE(ParseRegularizerKind(RegularizerKindName(kind), &parsed));
    EXPECT_EQ(parsed, kind);
  }
  RegularizerKind unused;
  EXPECT_FALSE(ParseRegularizerKind("l2", &unused));
}

TEST(Regularizer, BatchMeanL2ByHand) {
  // Batch mean [0.3, 0.4, 0.3]; minus prior [0.3, -0.2, -0.1]; squares 0.09 + 0.04 + 0.01 = 0.14; / M = 3.
  EXPECT_NEAR(Penalty(RegularizerKind::kBatchMeanL2, TinyBatch(), Prior()), 0.14 / 3, 1e-15);
}

TEST(Regularizer, PerStateL2ByHand) {
  // State 0: [0.2, -0.1, -0.1] -> 0.06. State 1: [0.4, -0.3, -0.1] -> 0.26. / (M B) = 6.
  EXPECT_NEAR(Penalty(RegularizerKind::kPerStateL2, TinyBatch(), Prior()), 0.32 / 6, 1e-15);
}

TEST(Regularizer, PerStateKlByHand) {
  // KL(mu || max(prior, 1e-3)) with q = [0.001, 0.6, 0.4], averaged over the two states.
  const double state0 = 0.2 * std::log(0.2 / 0.001) + 0.5 * std::log(0.5 / 0.6) + 0.3 * std::log(0.3 / 0.4);
  const double state1 = 0.4 * std::log(0.4 / 0.001) + 0.3 * std::log(0.3 / 0.6) + 0.3 * std::log(0.3 / 0.4);
  EXPECT_NEAR(Penalty(RegularizerKind::kPerStateKl, TinyBatch(), Prior()), (state0 + state1) / 2, 1e-12);
  EXPECT_NEAR((state0 + state1) / 2, 1.4922676, 1e-6);  // The same, as a number worked out on paper.
}

TEST(Regularizer, KlFloorIsAParameter) {
  Md mu(3, 1);
  mu << 0.5, 0.25, 0.25;
  const double with_floor_01 = RegularizerPenalty<double>(RegularizerKind::kPerStateKl, mu, Prior(), 0.1, nullptr);
  EXPECT_NEAR(with_floor_01, 0.5 * std::log(5.0) + 0.25 * std::log(0.25 / 0.6) + 0.25 * std::log(0.25 / 0.4), 1e-12);
}

TEST(Regularizer, GradientsMatchFiniteDifferences) {
  for (RegularizerKind kind : kKinds) {
    Md mu = TinyBatch();
    const Vd prior = Prior();
    Md gradient;
    Penalty(kind, mu, prior, &gradient);
    ASSERT_EQ(gradient.rows(), 3);
    ASSERT_EQ(gradient.cols(), 2);
    auto f = [&] { return Penalty(kind, mu, prior); };
    const Eigen::VectorXd numeric = NumericGradient(f, mu.data(), mu.size());
    EXPECT_TRUE(GradientsMatch(Eigen::Map<const Eigen::VectorXd>(gradient.data(), gradient.size()), numeric))
        << RegularizerKindName(kind);
  }
}

TEST(Regularizer, GradientsByHand) {
  Md gradient;
  Penalty(RegularizerKind::kBatchMeanL2, TinyBatch(), Prior(), &gradient);
  // (2 / (M B)) (mean - prior), the same in both columns.
  EXPECT_NEAR(gradient(0, 0), 2.0 / 6 * 0.3, 1e-15);
  EXPECT_NEAR(gradient(1, 1), 2.0 / 6 * -0.2, 1e-15);
  EXPECT_NEAR(gradient(2, 0), 2.0 / 6 * -0.1, 1e-15);
  Penalty(RegularizerKind::kPerStateL2, TinyBatch(), Prior(), &gradient);
  EXPECT_NEAR(gradient(0, 1), 2.0 / 6 * 0.4, 1e-15);
  EXPECT_NEAR(gradient(1, 0), 2.0 / 6 * -0.1, 1e-15);
  Penalty(RegularizerKind::kPerStateKl, TinyBatch(), Prior(), &gradient);
  EXPECT_NEAR(gradient(0, 0), 0.5 * (std::log(0.2 / 0.001) + 1), 1e-12);
  EXPECT_NEAR(gradient(1, 1), 0.5 * (std::log(0.3 / 0.6) + 1), 1e-12);
}

TEST(Regularizer, BatchMeanIsBlindToPerStateDeviationsThatAverageOut) {
  // Each state is far from the prior, but the batch mean equals it.
  Md mu(3, 2);
  mu << 0.0, 0.0,
        1.0, 0.2,
        0.0, 0.8;
  Md gradient;
  EXPECT_NEAR(Penalty(RegularizerKind::kBatchMeanL2, mu, Prior(), &gradient), 0.0, 1e-15);
  EXPECT_LT(gradient.cwiseAbs().maxCoeff(), 1e-15);
  // Per state: [0, 0.4, -0.4] and [0, -0.4, 0.4], 0.32 each, / 6.
  EXPECT_NEAR(Penalty(RegularizerKind::kPerStateL2, mu, Prior()), 0.64 / 6, 1e-15);
  EXPECT_GT(Penalty(RegularizerKind::kPerStateKl, mu, Prior()), 0.1);
}

TEST(Regularizer, AllKindsVanishAtThePrior) {
  Md mu(3, 3);
  mu.colwise() = Prior();
  EXPECT_NEAR(Penalty(RegularizerKind::kBatchMeanL2, mu, Prior()), 0.0, 1e-15);
  EXPECT_NEAR(Penalty(RegularizerKind::kPerStateL2, mu, Prior()), 0.0, 1e-15);
  // KL: the zero-prior action has mu = 0, which contributes 0 log 0 = 0.
  EXPECT_NEAR(Penalty(RegularizerKind::kPerStateKl, mu, Prior()), 0.0, 1e-15);
}

TEST(Regularizer, KlOnAZeroPriorActionIsLargeButFinite) {
  Md mu(3, 1);
  mu << 1.0, 0.0, 0.0;  // All mass on the forbidden action; exact zeros elsewhere.
  Md gradient;
  const double penalty = Penalty(RegularizerKind::kPerStateKl, mu, Prior(), &gradient);
  EXPECT_TRUE(std::isfinite(penalty));
  EXPECT_NEAR(penalty, std::log(1.0 / 1e-3), 1e-12);  // 1 * log(1 / floor); 0 log 0 terms vanish.
  EXPECT_TRUE(gradient.allFinite());
  // Much more than the L2 kinds charge for the same mistake.
  EXPECT_GT(penalty, 10 * Penalty(RegularizerKind::kPerStateL2, mu, Prior()));
  // And more than moving the same mass onto an allowed action.
  Md allowed(3, 1);
  allowed << 0.0, 1.0, 0.0;
  EXPECT_GT(penalty, 5 * Penalty(RegularizerKind::kPerStateKl, allowed, Prior()));
}

TEST(Regularizer, FloatKlWithUnderflowedProbabilityIsFinite) {
  nn::Matrix<float> mu(3, 1);
  mu << 0.0f, 1.0f, 0.0f;
  nn::Vector<float> prior(3);
  prior << 0.0f, 0.6f, 0.4f;
  nn::Matrix<float> gradient;
  const float penalty = RegularizerPenalty<float>(RegularizerKind::kPerStateKl, mu, prior, 1e-3f, &gradient);
  EXPECT_TRUE(std::isfinite(penalty));
  EXPECT_NEAR(penalty, std::log(1.0 / 0.6), 1e-5);
  EXPECT_TRUE(gradient.allFinite());
}

}  // namespace
// The entropy bonus is minus the mean entropy, whatever the prior: uniform
// distributions are its minimum, -log M.
TEST(Regularizer, EntropyIsMinusTheMeanEntropyAndIgnoresThePrior) {
  const Md mu = TinyBatch();
  double expected = 0;
  for (int b = 0; b < 2; ++b) {
    for (int j = 0; j < 3; ++j) expected += mu(j, b) * std::log(mu(j, b));
  }
  EXPECT_NEAR(Penalty(RegularizerKind::kEntropy, mu, Prior()), expected / 2, 1e-12);
  Vd other(3);
  other << 0.5, 0.5, 0.0;
  EXPECT_EQ(Penalty(RegularizerKind::kEntropy, mu, Prior()), Penalty(RegularizerKind::kEntropy, mu, other));
  Md uniform = Md::Constant(3, 4, 1.0 / 3);
  EXPECT_NEAR(Penalty(RegularizerKind::kEntropy, uniform, Prior()), -std::log(3.0), 1e-12);
  EXPECT_LT(Penalty(RegularizerKind::kEntropy, uniform, Prior()), Penalty(RegularizerKind::kEntropy, mu, Prior()));
  EXPECT_STREQ(RegularizerKindName(RegularizerKind::kEntropy), "entropy");
}

}  // namespace imbue
