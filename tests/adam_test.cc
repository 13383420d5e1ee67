// Adam against the formula of Kingma & Ba, computed by hand step by step.

#include "imbue/nn/adam.h"

#include <cmath>

#include <gtest/gtest.h>

namespace imbue::nn {
namespace {

TEST(Adam, FirstStepMovesEachParameterByTheLearningRateAgainstItsGradientSign) {
  // Step 1: m_hat = g, v_hat = g^2, so the update is lr * g / (|g| + eps) ~ lr * sign(g).
  BasicAdam<double> adam({0.1, 0.9, 0.999, 1e-8}, 3);
  Vector<double> p(3), g(3);
  p << 1.0, -2.0, 0.5;
  g << 0.5, -4.0, 1e-3;
  adam.Step(p, g);
  EXPECT_EQ(adam.step(), 1);
  EXPECT_NEAR(p(0), 1.0 - 0.1 * 0.5 / (0.5 + 1e-8), 1e-12);
  EXPECT_NEAR(p(1), -2.0 + 0.1 * 4.0 / (4.0 + 1e-8), 1e-12);
  EXPECT_NEAR(p(2), 0.5 - 0.1 * 1e-3 / (1e-3 + 1e-8), 1e-12);
  EXPECT_NEAR(p(0), 0.9, 1e-6);
  EXPECT_NEAR(p(1), -1.9, 1e-6);
}

TEST(Adam, ThreeStepsMatchTheBiasCorrectedFormula) {
  const double lr = 0.05, b1 = 0.9, b2 = 0.999, eps = 1e-8;
  BasicAdam<double> adam({lr, b1, b2, eps}, 2);
  Vector<double> p(2);
  p << 1.0, -2.0;
  const double grads[3][2] = {{0.5, -1.0}, {0.1, 2.0}, {-0.3, 0.0}};

  // Reference: the formula, written out by hand.
  double ref_p[2] = {1.0, -2.0}, m[2] = {0, 0}, v[2] = {0, 0};
  for (int t = 1; t <= 3; ++t) {
    Vector<double> g(2);
    g << grads[t - 1][0], grads[t - 1][1];
    adam.Step(p, g);
    EXPECT_EQ(adam.step(), t);
    for (int k = 0; k < 2; ++k) {
      m[k] = b1 * m[k] + (1 - b1) * grads[t - 1][k];
      v[k] = b2 * v[k] + (1 - b2) * grads[t - 1][k] * grads[t - 1][k];
      const double m_hat = m[k] / (1 - std::pow(b1, t));
      const double v_hat = v[k] / (1 - std::pow(b2, t));
      ref_p[k] -= lr * m_hat / (std::sqrt(v_hat) + eps);
      EXPECT_NEAR(adam.first_moment()(k), m[k], 1e-15) << "step " << t;
      EXPECT_NEAR(adam.second_moment()(k), v[k], 1e-15) << "step " << t;
      EXPECT_NEAR(p(k), ref_p[k], 1e-10) << "step " << t << " entry " << k;
    }
  }
  // Spot values by hand for step 2 of entry 0: m = 0.09*0.5 + 0.1*0.1 = 0.055,
  // v = 0.999*0.001*0.25 + 0.001*0.01 = 0.00025975.
  BasicAdam<double> two({lr, b1, b2, eps}, 1);
  Vector<double> q(1), g(1);
  q << 1.0;
  g << 0.5;
  two.Step(q, g);
  g << 0.1;
  two.Step(q, g);
  EXPECT_NEAR(two.first_moment()(0), 0.055, 1e-15);
  EXPECT_NEAR(two.second_moment()(0), 0.00025975, 1e-15);
  const double expected = 1.0 - lr * 0.5 / (0.5 + eps) - lr * (0.055 / 0.19) / (std::sqrt(0.00025975 / 0.001999) + eps);
  EXPECT_NEAR(q(0), expected, 1e-12);
}

TEST(Adam, BiasCorrectionUsesTheSingleStepCounter) {
  // The counter, not the moments, sets the correction: resumed at step 10, the
  // next step is t = 11 for every entry.
  const double lr = 0.01, b1 = 0.9, b2 = 0.999, eps = 1e-8;
  BasicAdam<double> adam({lr, b1, b2, eps}, 2);
  adam.set_step(10);
  Vector<double> p(2), g(2);
  p << 0.3, 0.3;
  g << 0.2, -0.7;
  adam.Step(p, g);
  EXPECT_EQ(adam.step(), 11);
  for (int k = 0; k < 2; ++k) {
    const double m_hat = (1 - b1) * g(k) / (1 - std::pow(b1, 11));
    const double v_hat = (1 - b2) * g(k) * g(k) / (1 - std::pow(b2, 11));
    EXPECT_NEAR(p(k), 0.3 - lr * m_hat / (std::sqrt(v_hat) + eps), 1e-12);
  }
  // At t = 11 the step is clearly not the t = 1 step of lr * sign(g).
  EXPECT_GT(std::abs(p(0) - (0.3 - lr)), 1e-3);
}

TEST(Adam, ZeroGradientLeavesParametersUnchanged) {
  BasicAdam<double> adam({0.1, 0.9, 0.999, 1e-8}, 2);
  Vector<double> p(2);
  p << 3.0, -1.0;
  adam.Step(p, Vector<double>::Zero(2));
  EXPECT_EQ(p(0), 3.0);
  EXPECT_EQ(p(1), -1.0);
}

TEST(Adam, FloatMatchesDouble) {
  Adam adam_f({0.04, 0.9, 0.999, 1e-8}, 3);
  BasicAdam<double> adam_d({0.04, 0.9, 0.999, 1e-8}, 3);
  Vector<float> pf(3);
  Vector<double> pd(3);
  pf << 0.1f, 0.2f, -0.3f;
  pd = pf.cast<double>();
  for (int t = 0; t < 10; ++t) {
    Vector<double> g(3);
    g << std::sin(t), std::cos(t), 0.5 - 0.1 * t;
    Vector<float> gf = g.cast<float>();
    adam_d.Step(pd, gf.cast<double>());
    adam_f.Step(pf, gf);
  }
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(pf(k), pd(k), 1e-5);
}

}  // namespace
}  // namespace imbue::nn
