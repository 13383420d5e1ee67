// The bf16 matrix kernel of nn/matmul.h against a double-precision reference
// with bf16's error bound, at every edge of its tiling (rows around 16 and 32,
// columns around 12, depths odd and even around its 512-step blocks), in all
// four transpose forms, assigning and accumulating, inside larger storage; the
// bound's sharpness (the kernel does round to bf16); and nn::Multiply's
// dispatch by product role.

#include <cstring>
#include <thread>

#include <gtest/gtest.h>

#include "imbue/nn/matmul.h"
#include "matmul_test_support.h"

namespace imbue::nn {
namespace {

using Eigen::Index;
using Eigen::MatrixXf;

using testing::ErrorBound;
using testing::KernelGuard;
using testing::OperandOf;
using testing::RandomMatrix;

const ErrorBound kBf16Bound = [](Index depth, bool accumulate, double products, double c0) {
  // The add into an accumulated C rounds once more in fp32.
  return testing::Bf16Bound(depth) * products + (accumulate ? testing::Fp32Gamma(1) * (products + c0) : 0.0);
};

TEST(Bf16Matmul, MatchesTheExactProductWithinBf16sBoundAtEveryTileEdge) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  // Sizes kept small where they do not cross an edge: the suite runs under the sanitizers too.
  const testing::TileEdges edges = {.rows = {1, 15, 16, 17, 33, 129},
                                    .cols = {1, 8, 11, 12, 13, 20, 40},
                                    .depths = {1, 2, 3, 31, 32, 33, 511, 512, 513, 1030}};
  const double largest_relative = testing::ExpectExactAtEveryTileEdge(
      [](const MatmulOperand& a, const MatmulOperand& b, float* c, Index ldc, bool accumulate) {
        Bf16Matmul(a, b, c, ldc, accumulate);
      },
      kBf16Bound, edges);
  // The bound is sharp to within a small factor, and far above fp32's: the
  // kernel really rounds its operands to bf16 (an fp32 kernel would pass the
  // check above too, and fail this one).
  EXPECT_GT(largest_relative, 0.25 * testing::kBf16UnitRoundoff);
}

TEST(Bf16Matmul, AColumnIsTheSameBitsWhateverTheColumnsBesideIt) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  // The last column panel runs on a tile of 4, 8 or 12 columns, whichever holds it.
  testing::ExpectColumnsIndependentOfTheirNeighbours(
      [](const MatmulOperand& a, const MatmulOperand& b, float* c, Index ldc, bool accumulate) {
        Bf16Matmul(a, b, c, ldc, accumulate);
      });
}

TEST(Bf16Matmul, RoundsEachOperandToNearestBf16) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  // 1 + 2^-8 lies halfway between the bf16 values 1 and 1 + 2^-7: to even, 1.
  // 1 + 3 * 2^-8 lies halfway between 1 + 2^-7 and 1 + 2^-6: to even, 1 + 2^-6.
  // With B all ones and depth 1, C shows A's rounding directly.
  MatrixXf a(16, 1), b = MatrixXf::Ones(1, 4);
  for (Index i = 0; i < 16; ++i) a(i, 0) = i % 2 == 0 ? 1.0f + 1.0f / 256 : 1.0f + 3.0f / 256;
  MatrixXf c(16, 4);
  Bf16Matmul(OperandOf(a, 16, 1, false), OperandOf(b, 1, 4, false), c.data(), 16, false);
  for (Index i = 0; i < 16; ++i) {
    EXPECT_EQ(c(i, 0), i % 2 == 0 ? 1.0f : 1.0f + 1.0f / 64) << "row " << i;
  }
}

TEST(Bf16Matmul, ZeroDepthAndMismatchedShapes) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  const MatrixXf a(20, 0), b(0, 13);
  MatrixXf c = RandomMatrix(20, 13, 4);
  const MatrixXf before = c;
  Bf16Matmul(OperandOf(a, 20, 0, false), OperandOf(b, 0, 13, false), c.data(), 20, /*accumulate=*/true);
  EXPECT_EQ(c, before);
  Bf16Matmul(OperandOf(a, 20, 0, false), OperandOf(b, 0, 13, false), c.data(), 20, /*accumulate=*/false);
  EXPECT_TRUE(c.isZero(0));
  const MatrixXf x = RandomMatrix(32, 20, 1), y = RandomMatrix(21, 12, 2);
  MatrixXf z(32, 12);
  EXPECT_THROW(Bf16Matmul(OperandOf(x, 32, 20, false), OperandOf(y, 21, 12, false), z.data(), 32, false),
               std::invalid_argument);
}

TEST(Bf16Matmul, RepeatsBitForBitOnAnyThread) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  const MatrixXf a = RandomMatrix(700, 700, 5), b = RandomMatrix(256, 700, 6);
  MatrixXf first(700, 256), again(700, 256), elsewhere(700, 256);
  const auto run = [&](MatrixXf& out) {
    Bf16Matmul(OperandOf(a, 700, 700, true), OperandOf(b, 256, 700, true), out.data(), 700, false);
  };
  run(first);
  run(again);
  std::thread other([&] { run(elsewhere); });
  other.join();
  EXPECT_EQ(std::memcmp(first.data(), again.data(), first.size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(first.data(), elsewhere.data(), first.size() * sizeof(float)), 0);
}

// Under kBf16, Multiply computes the roles the thread's settings name on the
// bf16 kernel and every other product (other roles, one plain column) on the
// blocked fp32 kernel, bit for bit as calling each directly.
TEST(Multiply, Bf16KernelTakesOnlyTheNamedRoles) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kBf16);
  const MatrixXf a = RandomMatrix(200, 300, 7), b = RandomMatrix(300, 64, 8);
  MatrixXf bf16(200, 64), fp32(200, 64);
  Bf16Matmul(OperandOf(a, 200, 300, false), OperandOf(b, 300, 64, false), bf16.data(), 200, false);
  BlockedMatmul(OperandOf(a, 200, 300, false), OperandOf(b, 300, 64, false), fp32.data(), 200, false);
  ASSERT_NE(std::memcmp(bf16.data(), fp32.data(), bf16.size() * sizeof(float)), 0);
  const auto same = [](const MatrixXf& x, const MatrixXf& y) {
    return x.size() == y.size() && std::memcmp(x.data(), y.data(), x.size() * sizeof(float)) == 0;
  };
  for (ProductRoles roles : {ProductRoles(1), ProductRoles(2), ProductRoles(4), ProductRoles(3), kAllProductRoles}) {
    SetBf16Roles(roles);
    for (ProductRole role : {ProductRole::kForward, ProductRole::kInputGradient, ProductRole::kWeightGradient}) {
      MatrixXf c;
      Multiply(a, Op::kPlain, b, Op::kPlain, c, false, role);
      EXPECT_TRUE(same(c, Includes(roles, role) ? bf16 : fp32))
          << "roles " << roles << ", " << ProductRoleName(role);
    }
  }
  // A rollout's single column stays on the fp32 matrix-vector path.
  SetBf16Roles(kAllProductRoles);
  const MatrixXf x = b.col(0);
  MatrixXf column, expected(200, 1);
  Multiply(a, Op::kPlain, x, Op::kPlain, column, false);
  BlockedMatmul(OperandOf(a, 200, 300, false), OperandOf(x, 300, 1, false), expected.data(), 200, false);
  EXPECT_TRUE(same(column, expected));
}

TEST(SetMatmulKernel, RefusesTheBf16KernelWhereTheBuildLacksIt) {
  KernelGuard guard;
  if (Bf16MatmulAvailable()) {
    SetMatmulKernel(MatmulKernel::kBf16);
    EXPECT_EQ(CurrentMatmulKernel(), MatmulKernel::kBf16);
  } else {
    const MatmulKernel before = CurrentMatmulKernel();
    EXPECT_THROW(SetMatmulKernel(MatmulKernel::kBf16), std::invalid_argument);
    EXPECT_EQ(CurrentMatmulKernel(), before);
  }
}

TEST(ProductRole, NamesReadBack) {
  for (ProductRole role : {ProductRole::kForward, ProductRole::kInputGradient, ProductRole::kWeightGradient}) {
    ProductRole parsed = ProductRole::kForward;
    ASSERT_TRUE(ParseProductRole(ProductRoleName(role), &parsed));
    EXPECT_EQ(parsed, role);
  }
  ProductRole unused;
  EXPECT_FALSE(ParseProductRole("backward", &unused));
}

}  // namespace
}  // namespace imbue::nn
