// nn::StepAndSoftUpdate against the separate passes it replaces: the same
// parameters, moments and targets bit for bit over several chunks, with and
// without clipping, and the same verdicts on non-finite gradients.

#include "imbue/nn/fused_step.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "imbue/core/rng.h"

namespace imbue::nn {
namespace {

// 40 x 300 x 300 x 3: about 103 000 parameters, 13 of the step's chunks and a partial one.
Mlp Network(uint64_t seed) {
  Rng rng(seed);
  return Mlp({40, 300, 2, 3, OutputActivation::kSoftmax}, rng);
}

void FillGradients(Mlp& network, uint64_t seed) {
  Rng rng(seed);
  for (Eigen::Index p = 0; p < network.num_parameters(); ++p) {
    network.gradients()[p] = static_cast<float>(rng.Uniform() - 0.5);
  }
}

TEST(FusedStep, GivesTheSeparatePassesBits) {
  for (double clip : {0.0, 0.5}) {
    Mlp fused = Network(1), separate = Network(1);
    Mlp fused_target = Network(2), separate_target = Network(2);
    Adam fused_adam({1e-3}, fused.num_parameters()), separate_adam({1e-3}, separate.num_parameters());
    for (int step = 0; step < 3; ++step) {
      FillGradients(fused, 10 + step);
      FillGradients(separate, 10 + step);
      const StepChecks checks = StepAndSoftUpdate(fused, fused_adam, clip, 0.06f, fused_target);
      EXPECT_TRUE(checks.gradients_finite && checks.parameters_finite);
      EXPECT_TRUE(AllFinite(separate.gradients()));
      ClipGradientNorm(separate.gradients(), clip);
      separate_adam.Step(separate.parameters(), separate.gradients());
      EXPECT_TRUE(AllFinite(separate.parameters()));
      SoftUpdate(separate, 0.06f, separate_target);
      // Bit for bit: memcmp-equal vectors, not merely close ones.
      ASSERT_EQ(fused.parameters(), separate.parameters()) << "clip " << clip << ", step " << step;
      ASSERT_EQ(fused_target.parameters(), separate_target.parameters()) << "clip " << clip << ", step " << step;
      ASSERT_EQ(fused_adam.first_moment(), separate_adam.first_moment());
      ASSERT_EQ(fused_adam.second_moment(), separate_adam.second_moment());
      EXPECT_EQ(fused_adam.step(), separate_adam.step());
    }
  }
}

TEST(FusedStep, NamesANonFiniteGradientInAnyChunk) {
  const float kInfinity = std::numeric_limits<float>::infinity();
  for (double clip : {0.0, 0.5}) {
    for (Eigen::Index where : {Eigen::Index{0}, Eigen::Index{50000}, Eigen::Index{-1}}) {
      for (float bad : {kInfinity, -kInfinity, std::numeric_limits<float>::quiet_NaN()}) {
        Mlp network = Network(3), target = Network(4);
        Adam adam({1e-3}, network.num_parameters());
        FillGradients(network, 5);
        const Eigen::Index index = where < 0 ? network.num_parameters() - 1 : where;
        network.gradients()[index] = bad;
        const StepChecks checks = StepAndSoftUpdate(network, adam, clip, 0.06f, target);
        EXPECT_FALSE(checks.gradients_finite) << "clip " << clip << ", gradient " << index << " = " << bad;
        // Adam turns a non-finite gradient into a NaN step, without clipping;
        // a clipped one becomes a NaN gradient too (inf * 0).
        EXPECT_FALSE(checks.parameters_finite) << "clip " << clip << ", gradient " << index << " = " << bad;
      }
    }
  }
}

TEST(FusedStep, NonFiniteParametersDoNotBlameFiniteGradients) {
  // The gradients are checked only in chunks whose parameters came out non-finite;
  // a parameter that was already infinite, or a finite gradient whose square
  // overflows the second moment, must not flag them.
  for (double clip : {0.0, 0.5}) {
    Mlp network = Network(3), target = Network(4);
    Adam adam({1e-3}, network.num_parameters());
    FillGradients(network, 5);
    network.parameters()[50000] = std::numeric_limits<float>::infinity();
    network.gradients()[70000] = 3e38f;
    const StepChecks checks = StepAndSoftUpdate(network, adam, clip, 0.06f, target);
    EXPECT_TRUE(checks.gradients_finite) << "clip " << clip;
    EXPECT_FALSE(checks.parameters_finite) << "clip " << clip;
    // Unclipped, that huge gradient's step is NaN too (Eigen's vectorized square
    // root of the overflowed moment), so a second chunk's gradients are read
    // and found finite; clipped, the infinite norm scales every gradient to 0.
    if (clip == 0.0) EXPECT_FALSE(std::isfinite(network.parameters()[70000]));
  }
}

TEST(FusedStep, TheStepGivesTheNetworkANewVersion) {
  Mlp network = Network(6), target = Network(7);
  Adam adam({1e-3}, network.num_parameters());
  FillGradients(network, 8);
  const uint64_t before = network.parameter_version(), target_before = target.parameter_version();
  StepAndSoftUpdate(network, adam, 0.0, 0.06f, target);
  EXPECT_NE(network.parameter_version(), before);
  EXPECT_NE(target.parameter_version(), target_before);
}

}  // namespace
}  // namespace imbue::nn
