// The free-function layers of nn/layers.h: hand-computed forward values and
// finite-difference checks of every backward formula, in double precision.

#include "imbue/nn/layers.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"

namespace imbue::nn {
namespace {

using Md = Matrix<double>;
using Vd = Vector<double>;
using imbue::testing::GradientsMatch;
using imbue::testing::NumericGradient;

Md RandomMatrix(int rows, int cols, unsigned seed) {
  std::srand(seed);
  return Md::Random(rows, cols);
}

Eigen::VectorXd Flat(const Md& m) { return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size()); }

TEST(Linear, ForwardByHand) {
  Md w(2, 3);
  w << 1, 2, 3,
       -1, 0, 0.5;
  Vd b(2);
  b << 0.5, -1;
  Md x(3, 2);
  x << 1, 0,
       -1, 2,
       2, -2;
  Md y(2, 2);
  LinearForward(w, b, x, y);
  Md expected(2, 2);
  // Column 0: [1 - 2 + 6 + 0.5, -1 + 0 + 1 - 1]; column 1: [0 + 4 - 6 + 0.5, 0 + 0 - 1 - 1].
  expected << 5.5, -1.5,
              -1, -2;
  EXPECT_TRUE(y.isApprox(expected, 1e-15)) << y;
}

TEST(Relu, ForwardByHand) {
  Md x(2, 3);
  x << -1, 0, 2,
       3.5, -0.25, 1e-9;
  Md y(2, 3);
  ReluForward(x, y);
  Md expected(2, 3);
  expected << 0, 0, 2,
              3.5, 0, 1e-9;
  EXPECT_EQ(y, expected);
}

TEST(Softmax, ForwardByHand) {
  Md x(3, 2);
  x << 0, 1000,
       std::log(2.0), 1000,
       std::log(3.0), -1000;
  Md y(3, 2);
  SoftmaxForward(x, y);
  // exp: 1, 2, 3 -> /6. Second column: huge inputs must not overflow.
  EXPECT_NEAR(y(0, 0), 1.0 / 6, 1e-15);
  EXPECT_NEAR(y(1, 0), 2.0 / 6, 1e-15);
  EXPECT_NEAR(y(2, 0), 3.0 / 6, 1e-15);
  EXPECT_NEAR(y(0, 1), 0.5, 1e-15);
  EXPECT_NEAR(y(1, 1), 0.5, 1e-15);
  EXPECT_NEAR(y(2, 1), 0.0, 1e-15);
  EXPECT_TRUE(std::isfinite(y(2, 1)));
}

TEST(Softmax, FloatForwardSurvivesLargeInputs) {
  Matrix<float> x(2, 1);
  x << 500.0f, 499.0f;
  Matrix<float> y(2, 1);
  SoftmaxForward(x, y);
  EXPECT_NEAR(y(0, 0), 1.0 / (1.0 + std::exp(-1.0)), 1e-6);
  EXPECT_NEAR(y(1, 0), std::exp(-1.0) / (1.0 + std::exp(-1.0)), 1e-6);
}

// Loss L = sum(G .* y) for a fixed G, so dL/dy = G.
TEST(Linear, BackwardParamsMatchesFiniteDifferences) {
  Md w = RandomMatrix(3, 4, 1), x = RandomMatrix(4, 5, 2), g = RandomMatrix(3, 5, 3);
  Vd b = RandomMatrix(3, 1, 4);
  auto loss = [&] {
    Md y(3, 5);
    LinearForward(w, b, x, y);
    return (g.array() * y.array()).sum();
  };
  Md dw = Md::Zero(3, 4);
  Vd db = Vd::Zero(3);
  LinearBackwardParams(g, x, dw, db);
  EXPECT_TRUE(GradientsMatch(Flat(dw), NumericGradient(loss, w.data(), w.size())));
  EXPECT_TRUE(GradientsMatch(db, NumericGradient(loss, b.data(), b.size())));
}

TEST(Linear, BackwardParamsAccumulates) {
  Md x = RandomMatrix(2, 3, 5), g = RandomMatrix(2, 3, 6);
  Md dw = Md::Constant(2, 2, 1.0);
  Vd db = Vd::Constant(2, -1.0);
  LinearBackwardParams(g, x, dw, db);
  LinearBackwardParams(g, x, dw, db);
  const Md expected_dw = Md::Constant(2, 2, 1.0) + 2 * g * x.transpose();
  const Vd expected_db = Vd::Constant(2, -1.0) + 2 * g.rowwise().sum();
  EXPECT_TRUE(dw.isApprox(expected_dw, 1e-14));
  EXPECT_TRUE(db.isApprox(expected_db, 1e-14));
}

TEST(Linear, BackwardInputMatchesFiniteDifferences) {
  Md w = RandomMatrix(3, 4, 7), x = RandomMatrix(4, 2, 8), g = RandomMatrix(3, 2, 9);
  Vd b = RandomMatrix(3, 1, 10);
  auto loss = [&] {
    Md y(3, 2);
    LinearForward(w, b, x, y);
    return (g.array() * y.array()).sum();
  };
  Md dx(4, 2);
  LinearBackwardInput(w, g, dx);
  EXPECT_TRUE(GradientsMatch(Flat(dx), NumericGradient(loss, x.data(), x.size())));
}

TEST(Relu, BackwardMatchesFiniteDifferencesAwayFromTheKink) {
  Md x(2, 3);
  x << -1.5, 0.7, 2.0,
       0.3, -0.2, -3.0;  // No entry within eps of 0.
  Md g = RandomMatrix(2, 3, 11);
  auto loss = [&] {
    Md y(2, 3);
    ReluForward(x, y);
    return (g.array() * y.array()).sum();
  };
  Md y(2, 3);
  ReluForward(x, y);
  Md dx(2, 3);
  ReluBackward(y, g, dx);
  EXPECT_TRUE(GradientsMatch(Flat(dx), NumericGradient(loss, x.data(), x.size())));
  // By hand: the gradient passes where x > 0 and is 0 elsewhere.
  EXPECT_EQ(dx(0, 0), 0.0);
  EXPECT_EQ(dx(0, 1), g(0, 1));
  EXPECT_EQ(dx(1, 2), 0.0);
}

TEST(Relu, BackwardInPlace) {
  Md y(1, 3);
  y << 0, 1, 2;
  Md d(1, 3);
  d << 5, 6, 7;
  ReluBackward(y, d, d);
  Md expected(1, 3);
  expected << 0, 6, 7;
  EXPECT_EQ(d, expected);
}

TEST(Softmax, BackwardMatchesFiniteDifferences) {
  Md x = 2.0 * RandomMatrix(4, 3, 12), g = RandomMatrix(4, 3, 13);
  auto loss = [&] {
    Md y(4, 3);
    SoftmaxForward(x, y);
    return (g.array() * y.array()).sum();
  };
  Md y(4, 3);
  SoftmaxForward(x, y);
  Md dx(4, 3);
  SoftmaxBackward(y, g, dx);
  EXPECT_TRUE(GradientsMatch(Flat(dx), NumericGradient(loss, x.data(), x.size())));
}

TEST(Softmax, BackwardOfAConstantUpstreamIsZero) {
  // Softmax outputs sum to 1, so a uniform upstream gradient has no effect.
  Md x = RandomMatrix(3, 2, 14);
  Md y(3, 2);
  SoftmaxForward(x, y);
  Md dx(3, 2);
  SoftmaxBackward(y, Md::Constant(3, 2, 4.0), dx);
  EXPECT_LT(dx.cwiseAbs().maxCoeff(), 1e-14);
}

TEST(AllFinite, FindsEveryNonFiniteEntryAndNoFiniteOne) {
  for (const Eigen::Index size : {0, 1, 7, 16, 45001}) {
    Eigen::VectorXf x = Eigen::VectorXf::Constant(size, 3.0e38f);  // Near FLT_MAX: a plain sum would overflow.
    EXPECT_TRUE(AllFinite(x)) << size;
    for (const Eigen::Index at : {Eigen::Index{0}, size / 2, size - 1}) {
      if (size == 0) continue;
      for (const float bad : {std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                              std::numeric_limits<float>::quiet_NaN()}) {
        Eigen::VectorXf y = x;
        y(at) = bad;
        EXPECT_FALSE(AllFinite(y)) << "size " << size << ", entry " << at << " = " << bad;
        EXPECT_EQ(AllFinite(y), static_cast<bool>(y.allFinite()));
      }
    }
  }
  Eigen::MatrixXd m = Eigen::MatrixXd::Random(5, 9);
  EXPECT_TRUE(AllFinite(m));
  m(4, 8) = std::nan("");
  EXPECT_FALSE(AllFinite(m.block(1, 1, 4, 8)));
  EXPECT_TRUE(AllFinite(m.block(0, 0, 4, 8)));
}

}  // namespace
}  // namespace imbue::nn

namespace imbue::nn {
namespace {

// The fused layers (bias and ReLU in the product's store, the ReLU mask in
// the input gradient's) against the separate passes they replace, on every
// kernel the build has, at shapes that take the tiles (one depth block and
// several), the matrix-vector path, and Eigen's path below the tiles' sizes:
// the same bits, NaN included, since checkpoints and golden runs rely on it.
TEST(FusedLayers, GiveTheSeparatePassesBitsOnEveryKernel) {
  std::vector<MatmulKernel> kernels = {MatmulKernel::kEigen};
  if (BlockedMatmulAvailable()) kernels.push_back(MatmulKernel::kBlocked);
  if (Bf16MatmulAvailable()) kernels.push_back(MatmulKernel::kBf16);
  const MatmulKernel previous = CurrentMatmulKernel();
  const int shapes[][3] = {{200, 8, 256}, {200, 200, 256}, {700, 700, 64}, {700, 300, 1}, {3, 200, 256}, {40, 3, 5}};
  unsigned seed = 40;
  for (MatmulKernel kernel : kernels) {
    SetMatmulKernel(kernel);
    for (const auto& shape : shapes) {
      const int out = shape[0], in = shape[1], batch = shape[2];
      std::srand(++seed);
      const Eigen::MatrixXf w = Eigen::MatrixXf::Random(out, in);
      const Eigen::VectorXf b = Eigen::VectorXf::Random(out);
      Eigen::MatrixXf x = Eigen::MatrixXf::Random(in, batch);
      x(0, 0) = std::numeric_limits<float>::quiet_NaN();  // kept by both, through the ReLU
      Eigen::MatrixXf separate, fused;
      LinearForward(w, b, x, separate);
      ReluForward(separate, separate);
      LinearReluForward(w, b, x, fused);
      const std::string what = ::testing::PrintToString(std::make_tuple(static_cast<int>(kernel), out, in, batch));
      ASSERT_EQ(fused.rows(), out) << what;
      EXPECT_EQ(std::memcmp(fused.data(), separate.data(), fused.size() * sizeof(float)), 0) << what;
      EXPECT_TRUE(std::isnan(fused(0, 0))) << what;

      // The input gradient below a ReLU layer whose output is x (zeros where clamped).
      const Eigen::MatrixXf y = x.cwiseMax(0.0f);
      const Eigen::MatrixXf dy = Eigen::MatrixXf::Random(out, batch);
      Eigen::MatrixXf dx_separate, dx_fused;
      LinearBackwardInput(w, dy, dx_separate);
      ReluBackward(y, dx_separate, dx_separate);
      LinearBackwardInputRelu(w, dy, y, dx_fused);
      ASSERT_EQ(dx_fused.rows(), in) << what;
      EXPECT_EQ(std::memcmp(dx_fused.data(), dx_separate.data(), dx_fused.size() * sizeof(float)), 0) << what;
      EXPECT_GT((dx_fused.array() == 0).count(), 0) << what;  // the mask did zero entries
    }
  }
  SetMatmulKernel(previous);
}

}  // namespace
}  // namespace imbue::nn
