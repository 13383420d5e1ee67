// BasicMlp<double>: the flat parameter views, forward against the layers
// composed by hand, and the whole Backward against finite differences.

#include "imbue/nn/mlp.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <utility>

#include <gtest/gtest.h>

#include "test_util.h"

namespace imbue::nn {
namespace {

using Md = Matrix<double>;
using MlpD = BasicMlp<double>;
using imbue::testing::GradientsMatch;
using imbue::testing::NumericGradient;

Md RandomMatrix(int rows, int cols, unsigned seed) {
  std::srand(seed);
  return Md::Random(rows, cols);
}

TEST(Mlp, ParameterCountAndLayerShapes) {
  Rng rng(1);
  MlpD mlp({3, 5, 2, 4, OutputActivation::kIdentity}, rng);
  EXPECT_EQ(mlp.num_layers(), 3);
  EXPECT_EQ(mlp.num_parameters(), (3 * 5 + 5) + (5 * 5 + 5) + (5 * 4 + 4));
  EXPECT_EQ(mlp.gradients().size(), mlp.num_parameters());
  EXPECT_EQ(mlp.weights(0).rows(), 5);
  EXPECT_EQ(mlp.weights(0).cols(), 3);
  EXPECT_EQ(mlp.weights(2).rows(), 4);
  EXPECT_EQ(mlp.weights(2).cols(), 5);
  EXPECT_EQ(mlp.bias(2).size(), 4);
  EXPECT_EQ(mlp.gradients(), Eigen::VectorXd::Zero(mlp.num_parameters()));
}

TEST(Mlp, InitializationIsBoundedByFanInAndSeeded) {
  Rng rng(3);
  MlpD mlp({4, 9, 1, 2, OutputActivation::kIdentity}, rng);
  EXPECT_LE(mlp.weights(0).cwiseAbs().maxCoeff(), 1.0 / std::sqrt(4.0));
  EXPECT_LE(mlp.bias(0).cwiseAbs().maxCoeff(), 1.0 / std::sqrt(4.0));
  EXPECT_LE(mlp.weights(1).cwiseAbs().maxCoeff(), 1.0 / std::sqrt(9.0));
  EXPECT_GT(mlp.weights(0).cwiseAbs().maxCoeff(), 0.25);  // Not all tiny: spread over the range.
  Rng same(3), other(4);
  EXPECT_EQ(MlpD({4, 9, 1, 2, OutputActivation::kIdentity}, same).parameters(), mlp.parameters());
  EXPECT_NE(MlpD({4, 9, 1, 2, OutputActivation::kIdentity}, other).parameters(), mlp.parameters());
}

TEST(Mlp, RejectsNonPositiveSizes) {
  Rng rng(1);
  EXPECT_THROW(MlpD({0, 4, 2, 1, OutputActivation::kIdentity}, rng), std::invalid_argument);
  EXPECT_THROW(MlpD({2, 0, 2, 1, OutputActivation::kIdentity}, rng), std::invalid_argument);
  EXPECT_THROW(MlpD({2, 4, 2, 0, OutputActivation::kIdentity}, rng), std::invalid_argument);
}

TEST(Mlp, WeightAndBiasViewsAliasTheFlatParametersAndCoverThemExactlyOnce) {
  Rng rng(2);
  MlpD mlp({2, 3, 2, 2, OutputActivation::kIdentity}, rng);
  const Eigen::Index n = mlp.num_parameters();
  // Write a distinct value through every view entry.
  double next = 1.0;
  for (int k = 0; k < mlp.num_layers(); ++k) {
    auto w = mlp.weights(k);
    for (Eigen::Index c = 0; c < w.cols(); ++c)
      for (Eigen::Index r = 0; r < w.rows(); ++r) w(r, c) = next++;
    auto b = mlp.bias(k);
    for (Eigen::Index r = 0; r < b.size(); ++r) b(r) = next++;
  }
  ASSERT_EQ(next - 1, static_cast<double>(n));
  // The flat vector holds every value exactly once: the views are disjoint and cover it.
  std::set<double> values(mlp.parameters().data(), mlp.parameters().data() + n);
  EXPECT_EQ(values.size(), static_cast<size_t>(n));
  EXPECT_EQ(*values.begin(), 1.0);
  EXPECT_EQ(*values.rbegin(), static_cast<double>(n));

  // And the other way: writing the flat vector shows through the views.
  Eigen::VectorXd flat = Eigen::VectorXd::LinSpaced(n, -1.0, 1.0);
  mlp.parameters() = flat;
  double sum = 0;
  for (int k = 0; k < mlp.num_layers(); ++k) sum += mlp.weights(k).sum() + mlp.bias(k).sum();
  EXPECT_NEAR(sum, flat.sum(), 1e-12);
  mlp.parameters()(0) = 42.0;
  bool found = false;
  for (int k = 0; k < mlp.num_layers(); ++k) {
    found = found || (mlp.weights(k).array() == 42.0).any() || (mlp.bias(k).array() == 42.0).any();
  }
  EXPECT_TRUE(found);

  // Gradient views alias gradients() in the same places.
  for (int k = 0; k < mlp.num_layers(); ++k) {
    mlp.ZeroGradients();
    mlp.weight_gradients(k)(0, 0) = 7.0;
    mlp.bias_gradients(k)(0) = 9.0;
    mlp.parameters().setZero();
    mlp.weights(k)(0, 0) = 7.0;
    mlp.bias(k)(0) = 9.0;
    EXPECT_EQ(mlp.gradients(), mlp.parameters()) << "layer " << k;
  }
}

TEST(Mlp, ForwardComposesLinearReluAndTheOutputActivation) {
  Rng rng(5);
  for (OutputActivation activation : {OutputActivation::kIdentity, OutputActivation::kSoftmax}) {
    MlpD mlp({3, 4, 2, 3, activation}, rng);
    const Md x = RandomMatrix(3, 5, 21);
    // By hand from the views: y = out(W2 relu(W1 relu(W0 x + b0) + b1) + b2).
    Md h0 = ((mlp.weights(0) * x).colwise() + mlp.bias(0)).cwiseMax(0.0);
    Md h1 = ((mlp.weights(1) * h0).colwise() + mlp.bias(1)).cwiseMax(0.0);
    Md z = (mlp.weights(2) * h1).colwise() + mlp.bias(2);
    if (activation == OutputActivation::kSoftmax) {
      for (Eigen::Index b = 0; b < z.cols(); ++b) {
        z.col(b) = z.col(b).array().exp().matrix();
        z.col(b) /= z.col(b).sum();
      }
    }
    const Md& y = mlp.Forward(x);
    EXPECT_TRUE(y.isApprox(z, 1e-12));
    EXPECT_TRUE(mlp.output().isApprox(z, 1e-12));
    if (activation == OutputActivation::kSoftmax) {
      for (Eigen::Index b = 0; b < y.cols(); ++b) EXPECT_NEAR(y.col(b).sum(), 1.0, 1e-12);
    }
    Md inferred, scratch_a, scratch_b;
    mlp.Infer(x, inferred, scratch_a, scratch_b);
    EXPECT_TRUE(inferred.isApprox(z, 1e-12));
  }
}

TEST(Mlp, ZeroHiddenLayersIsOneLinearLayer) {
  Rng rng(6);
  MlpD mlp({2, 7, 0, 3, OutputActivation::kIdentity}, rng);
  EXPECT_EQ(mlp.num_layers(), 1);
  EXPECT_EQ(mlp.num_parameters(), 2 * 3 + 3);
  const Md x = RandomMatrix(2, 4, 22);
  const Md expected = (mlp.weights(0) * x).colwise() + mlp.bias(0);
  EXPECT_TRUE(mlp.Forward(x).isApprox(expected, 1e-12));
}

// L = sum(G .* mlp(x)); its gradient w.r.t. every parameter and input entry.
void CheckBackward(OutputActivation activation, int hidden_layers, unsigned seed) {
  Rng rng(seed);
  MlpD mlp({3, 6, hidden_layers, 4, activation}, rng);
  Md x = RandomMatrix(3, 5, seed + 100);
  const Md g = RandomMatrix(4, 5, seed + 200);
  auto loss = [&] { return (g.array() * mlp.Forward(x).array()).sum(); };

  mlp.ZeroGradients();
  mlp.Forward(x);
  Md dx;
  mlp.Backward(g, /*accumulate_parameter_gradients=*/true, &dx);
  const Eigen::VectorXd analytic_params = mlp.gradients();
  const Eigen::VectorXd analytic_input = Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size());
  ASSERT_EQ(dx.rows(), 3);
  ASSERT_EQ(dx.cols(), 5);

  const Eigen::VectorXd numeric_params = NumericGradient(loss, mlp.parameters().data(), mlp.num_parameters());
  const Eigen::VectorXd numeric_input = NumericGradient(loss, x.data(), x.size());
  EXPECT_TRUE(GradientsMatch(analytic_params, numeric_params));
  EXPECT_TRUE(GradientsMatch(analytic_input, numeric_input));
  EXPECT_GT(analytic_params.cwiseAbs().maxCoeff(), 1e-3);  // Not a vacuous zero.
}

TEST(Mlp, BackwardIdentityOutputMatchesFiniteDifferences) { CheckBackward(OutputActivation::kIdentity, 2, 31); }
TEST(Mlp, BackwardSoftmaxOutputMatchesFiniteDifferences) { CheckBackward(OutputActivation::kSoftmax, 2, 32); }
TEST(Mlp, BackwardThreeHiddenLayersMatchesFiniteDifferences) {
  CheckBackward(OutputActivation::kSoftmax, 3, 33);
  CheckBackward(OutputActivation::kIdentity, 1, 34);
}

TEST(Mlp, BackwardAccumulatesAndCanSkipParameterGradients) {
  Rng rng(7);
  MlpD mlp({2, 4, 2, 1, OutputActivation::kIdentity}, rng);
  const Md x = RandomMatrix(2, 3, 41);
  const Md g = RandomMatrix(1, 3, 42);
  mlp.Forward(x);
  mlp.Backward(g, true, nullptr);
  const Eigen::VectorXd once = mlp.gradients();
  mlp.Forward(x);
  mlp.Backward(g, true, nullptr);
  EXPECT_TRUE(mlp.gradients().isApprox(2 * once, 1e-14));

  mlp.ZeroGradients();
  Md dx;
  mlp.Forward(x);
  mlp.Backward(g, /*accumulate_parameter_gradients=*/false, &dx);
  EXPECT_EQ(mlp.gradients(), Eigen::VectorXd::Zero(mlp.num_parameters()));
  EXPECT_GT(dx.cwiseAbs().maxCoeff(), 0.0);
}

// ZeroGradients is deferred to the next Backward that computes parameter
// gradients, which writes them; every way of looking at the gradients in
// between still sees zeros, and what is written there first is added to.
TEST(Mlp, DeferredZeroingReadsAsZeroedWhateverComesNext) {
  Rng rng(9);
  MlpD mlp({2, 4, 2, 1, OutputActivation::kIdentity}, rng);
  const Md x = RandomMatrix(2, 3, 43);
  const Md g = RandomMatrix(1, 3, 44);
  mlp.Forward(x);
  mlp.Backward(g, true, nullptr);
  const Eigen::VectorXd once = mlp.gradients();
  ASSERT_GT(once.cwiseAbs().maxCoeff(), 0.0);

  // Read before any Backward: zeros, through each accessor.
  mlp.Forward(x);
  mlp.Backward(g, true, nullptr);
  mlp.ZeroGradients();
  EXPECT_EQ(std::as_const(mlp).gradients(), Eigen::VectorXd::Zero(mlp.num_parameters()));
  mlp.ZeroGradients();
  EXPECT_EQ(mlp.weight_gradients(0).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(mlp.bias_gradients(1).cwiseAbs().maxCoeff(), 0.0);

  // Zeroed, then one Backward: exactly its gradients, though earlier ones were there.
  mlp.Forward(x);
  mlp.Backward(g, true, nullptr);
  mlp.ZeroGradients();
  mlp.Forward(x);
  mlp.Backward(g, true, nullptr);
  EXPECT_EQ(mlp.gradients(), once);

  // Zeroed, then written through an accessor, then a Backward: added to what was written.
  mlp.ZeroGradients();
  mlp.gradients()(0) = 5.0;
  mlp.Forward(x);
  mlp.Backward(g, true, nullptr);
  EXPECT_EQ(mlp.gradients()(0), 5.0 + once(0));
  EXPECT_EQ(mlp.gradients().tail(mlp.num_parameters() - 1), once.tail(mlp.num_parameters() - 1));

  // Zeroed, then a Backward without parameter gradients, then one with: its gradients alone.
  mlp.ZeroGradients();
  Md dx;
  mlp.Forward(x);
  mlp.Backward(g, false, &dx);
  mlp.Forward(x);
  mlp.Backward(g, true, nullptr);
  EXPECT_EQ(mlp.gradients(), once);

  // A copy made while zeroing is pending is zeroed too.
  mlp.ZeroGradients();
  const MlpD copy = mlp;
  EXPECT_EQ(copy.gradients(), Eigen::VectorXd::Zero(mlp.num_parameters()));
}

TEST(SoftUpdate, MixesSourceIntoTarget) {
  Rng rng(8);
  MlpD source({2, 3, 1, 1, OutputActivation::kIdentity}, rng);
  MlpD target({2, 3, 1, 1, OutputActivation::kIdentity}, rng);
  const Eigen::VectorXd before = target.parameters();
  SoftUpdate(source, 0.25, target);
  EXPECT_TRUE(target.parameters().isApprox(0.25 * source.parameters() + 0.75 * before, 1e-15));
  SoftUpdate(source, 1.0, target);
  EXPECT_EQ(target.parameters(), source.parameters());
}

}  // namespace
// The masking regularizer's softmax: masked outputs exactly 0, the others
// the softmax over the allowed logits, and gradients that match finite
// differences with nothing flowing through a masked output.
TEST(Mlp, MaskedSoftmaxOutputIsTheSoftmaxOverTheAllowedOutputs) {
  Rng rng(41);
  MlpD mlp({3, 6, 2, 4, OutputActivation::kSoftmax}, rng);
  MlpD plain = mlp;
  mlp.SetOutputMask({1, 0, 1, 1});
  Md x = RandomMatrix(3, 5, 141);
  const Md y = mlp.Forward(x);
  const Md logits_softmax = plain.Forward(x);
  for (int b = 0; b < 5; ++b) {
    EXPECT_EQ(y(1, b), 0.0);
    const double allowed = logits_softmax(0, b) + logits_softmax(2, b) + logits_softmax(3, b);
    for (int j : {0, 2, 3}) EXPECT_NEAR(y(j, b), logits_softmax(j, b) / allowed, 1e-12);
  }
  const Md g = RandomMatrix(4, 5, 241);
  auto loss = [&] { return (g.array() * mlp.Forward(x).array()).sum(); };
  mlp.ZeroGradients();
  mlp.Forward(x);
  Md dx;
  mlp.Backward(g, true, &dx);
  const Eigen::VectorXd analytic = mlp.gradients();
  EXPECT_TRUE(GradientsMatch(analytic, NumericGradient(loss, mlp.parameters().data(), mlp.num_parameters())));
  EXPECT_TRUE(GradientsMatch(Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size()),
                             NumericGradient(loss, x.data(), x.size())));
  // The masked output's bias gets no gradient at all.
  EXPECT_EQ(mlp.bias_gradients(mlp.num_layers() - 1)(1), 0.0);
  EXPECT_THROW(mlp.SetOutputMask({0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(mlp.SetOutputMask({1, 1}), std::invalid_argument);
}


// The contract's ball (the "within_contract" regularizer): every column a
// distribution within total variation `radius` of the center, exactly 0 where
// masked, the center itself at z = 0, and gradients that match finite
// differences through both softmaxes.
TEST(Mlp, OutputBallStaysWithinItsRadiusAndMatchesFiniteDifferences) {
  Rng rng(43);
  MlpD mlp({3, 6, 2, 5, OutputActivation::kSoftmax}, rng);
  const std::vector<double> center = {0.1, 0.3, 0.2, 0.4, 0.0};
  mlp.SetOutputMask({1, 1, 1, 1, 0});
  mlp.SetOutputBall(center, 0.05);
  // Large inputs drive the logits far apart: the output reaches the ball's edge.
  Md x = 40.0 * RandomMatrix(3, 64, 143);
  const Md y = mlp.Forward(x);
  double widest = 0;
  for (int b = 0; b < y.cols(); ++b) {
    EXPECT_NEAR(y.col(b).sum(), 1.0, 1e-12);
    EXPECT_EQ(y(4, b), 0.0);
    double tv = 0;
    for (int j = 0; j < 5; ++j) {
      EXPECT_GE(y(j, b), center[j] - 0.05 - 1e-12);
      tv += 0.5 * std::abs(y(j, b) - center[j]);
    }
    EXPECT_LE(tv, 0.05 + 1e-12);
    widest = std::max(widest, tv);
  }
  EXPECT_GT(widest, 0.04);  // The edge is reachable: the ball is not collapsed to its center.
  // All weights 0: z = 0, and the output is the center.
  MlpD zero = mlp;
  zero.parameters().setZero();
  const Md at_center = zero.Forward(x);
  for (int j = 0; j < 5; ++j) EXPECT_NEAR(at_center(j, 0), center[j], 1e-15);

  Md small = RandomMatrix(3, 5, 144);
  const Md g = RandomMatrix(5, 5, 244);
  auto loss = [&] { return (g.array() * mlp.Forward(small).array()).sum(); };
  mlp.ZeroGradients();
  mlp.Forward(small);
  Md dx;
  mlp.Backward(g, true, &dx);
  const Eigen::VectorXd analytic = mlp.gradients();
  EXPECT_TRUE(GradientsMatch(analytic, NumericGradient(loss, mlp.parameters().data(), mlp.num_parameters())));
  EXPECT_TRUE(GradientsMatch(Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size()),
                             NumericGradient(loss, small.data(), small.size())));
  EXPECT_EQ(mlp.bias_gradients(mlp.num_layers() - 1)(4), 0.0);

  // Inference (no cache) gives the bits Forward gives.
  Md inferred, scratch_a, scratch_b;
  mlp.Infer(small, inferred, scratch_a, scratch_b);
  EXPECT_EQ(inferred, mlp.Forward(small));

  // A radius above an allowed entry could drive it below 0; a masked entry must be 0.
  MlpD refused = mlp;
  EXPECT_THROW(refused.SetOutputBall({0.01, 0.29, 0.2, 0.5, 0.0}, 0.05), std::invalid_argument);
  EXPECT_THROW(refused.SetOutputBall({0.1, 0.3, 0.2, 0.3, 0.1}, 0.05), std::invalid_argument);
  EXPECT_THROW(refused.SetOutputBall({0.1, 0.3, 0.6}, 0.05), std::invalid_argument);
  MlpD identity({3, 6, 2, 5, OutputActivation::kIdentity}, rng);
  EXPECT_THROW(identity.SetOutputBall(center, 0.05), std::invalid_argument);
}

}  // namespace imbue::nn
