// The blocked matrix kernel of nn/matmul.h against a double-precision
// reference, at every edge its tiling has (rows around 16 and 32, columns
// around 12, depths around its 256-step blocks), in all four transpose forms,
// assigning and accumulating, inside larger storage; and the dispatch of
// nn::Multiply between it and Eigen.

#include "imbue/nn/matmul.h"

#include <cstring>
#include <string>
#include <thread>
#include <tuple>

#include <gtest/gtest.h>

#include "matmul_test_support.h"

namespace imbue::nn {
namespace {

using Eigen::Index;
using Eigen::MatrixXf;

using testing::ErrorBound;
using testing::KernelGuard;
using testing::OperandOf;
using testing::RandomMatrix;

// Any fp32 summation's bound (testing::Fp32Gamma), over the products and the accumulated C.
const ErrorBound kFp32Bound = [](Index depth, bool, double products, double c0) {
  return testing::Fp32Gamma(depth) * (products + c0);
};

// c against op(a) op(b) (+ c0) within that bound.
void ExpectProductNear(const MatrixXf& a, bool ta, const MatrixXf& b, bool tb, const MatrixXf& c0, bool accumulate,
                       const float* c, Index ldc, const std::string& what) {
  testing::ExpectProductWithin(kFp32Bound, a, ta, b, tb, c0, accumulate, c, ldc, what);
}

TEST(BlockedMatmul, MatchesTheExactProductAtEveryTileEdge) {
  if (!BlockedMatmulAvailable()) GTEST_SKIP() << "this build has no blocked kernel";
  const testing::TileEdges edges = {.rows = {1, 15, 16, 17, 31, 32, 33, 129, 200},
                                    .cols = {1, 8, 11, 12, 13, 20, 25, 256},
                                    .depths = {1, 17, 255, 256, 257, 700}};
  testing::ExpectExactAtEveryTileEdge(
      [](const MatmulOperand& a, const MatmulOperand& b, float* c, Index ldc, bool accumulate) {
        BlockedMatmul(a, b, c, ldc, accumulate);
      },
      kFp32Bound, edges);
}

TEST(BlockedMatmul, AColumnIsTheSameBitsWhateverTheColumnsBesideIt) {
  if (!BlockedMatmulAvailable()) GTEST_SKIP() << "this build has no blocked kernel";
  // Full panels are read in place; the last, packed one runs on a tile of 4, 8 or 12 columns.
  // From two columns: one plain column takes the matrix-vector path, which sums in another order.
  testing::ExpectColumnsIndependentOfTheirNeighbours(
      [](const MatmulOperand& a, const MatmulOperand& b, float* c, Index ldc, bool accumulate) {
        BlockedMatmul(a, b, c, ldc, accumulate);
      },
      /*first_width=*/2);
}

TEST(BlockedMatmul, MatrixVectorPathAtEveryChunking) {
  if (!BlockedMatmulAvailable()) GTEST_SKIP() << "this build has no blocked kernel";
  // One plain column: up to 256 rows in registers, the last vector masked,
  // with depths that leave 1-3 steps after the alternating accumulators;
  // above 256 rows (257, 700, 1000) the streaming pass with sums in memory.
  uint64_t seed = 100;
  // Below 8 vectors the depth steps alternate between 2 or 4 accumulators.
  for (Index m : {1, 3, 16, 17, 50, 64, 65, 127, 200, 256, 257, 700, 1000}) {
    for (Index k : {4, 5, 7, 16, 33, 700}) {
      for (bool accumulate : {false, true}) {
        const MatrixXf a_store = RandomMatrix(m + 3, k, ++seed);
        const MatrixXf x = RandomMatrix(k, 1, ++seed);
        MatrixXf y_store = RandomMatrix(m + 2, 1, ++seed);
        const MatrixXf before = y_store;
        BlockedMatmul(OperandOf(a_store, m, k, false), OperandOf(x, k, 1, false), y_store.data(), m + 2, accumulate);
        const std::string what = ::testing::PrintToString(std::make_tuple(m, k, accumulate));
        ExpectProductNear(a_store.topRows(m), false, x, false, before.topRows(m), accumulate, y_store.data(), m + 2,
                          what);
        EXPECT_EQ(y_store.bottomRows(2), before.bottomRows(2)) << what;
      }
    }
  }
}

TEST(BlockedMatmul, ZeroDepthAssignsZeroOrLeavesTheSum) {
  if (!BlockedMatmulAvailable()) GTEST_SKIP() << "this build has no blocked kernel";
  const MatrixXf a(20, 0), b(0, 13);
  MatrixXf c = RandomMatrix(20, 13, 4);
  const MatrixXf before = c;
  BlockedMatmul(OperandOf(a, 20, 0, false), OperandOf(b, 0, 13, false), c.data(), 20, /*accumulate=*/true);
  EXPECT_EQ(c, before);
  BlockedMatmul(OperandOf(a, 20, 0, false), OperandOf(b, 0, 13, false), c.data(), 20, /*accumulate=*/false);
  EXPECT_TRUE(c.isZero(0));
}

TEST(BlockedMatmul, RefusesMismatchedShapes) {
  if (!BlockedMatmulAvailable()) GTEST_SKIP() << "this build has no blocked kernel";
  const MatrixXf a = RandomMatrix(32, 20, 1), b = RandomMatrix(21, 12, 2);
  MatrixXf c(32, 12);
  EXPECT_THROW(BlockedMatmul(OperandOf(a, 32, 20, false), OperandOf(b, 21, 12, false), c.data(), 32, false),
               std::invalid_argument);
  const MatrixXf b_ok = RandomMatrix(20, 12, 3);
  EXPECT_THROW(BlockedMatmul(OperandOf(a, 32, 20, false), OperandOf(b_ok, 20, 12, false), c.data(), 31, false),
               std::invalid_argument);
}

TEST(BlockedMatmul, RepeatsBitForBitOnAnyThread) {
  if (!BlockedMatmulAvailable()) GTEST_SKIP() << "this build has no blocked kernel";
  const MatrixXf a = RandomMatrix(700, 700, 5), b = RandomMatrix(700, 256, 6);
  MatrixXf first(700, 256), again(700, 256), elsewhere(700, 256);
  BlockedMatmul(OperandOf(a, 700, 700, true), OperandOf(b, 700, 256, false), first.data(), 700, false);
  BlockedMatmul(OperandOf(a, 700, 700, true), OperandOf(b, 700, 256, false), again.data(), 700, false);
  std::thread other([&] {
    BlockedMatmul(OperandOf(a, 700, 700, true), OperandOf(b, 700, 256, false), elsewhere.data(), 700, false);
  });
  other.join();
  EXPECT_EQ(std::memcmp(first.data(), again.data(), first.size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(first.data(), elsewhere.data(), first.size() * sizeof(float)), 0);
}

TEST(Multiply, UsesTheBlockedKernelAboveItsMinimumSizesAndEigenBelow) {
  if (!BlockedMatmulAvailable()) GTEST_SKIP() << "this build has no blocked kernel";
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kBlocked);
  const Index shapes[][3] = {{64, 64, 64}, {kBlockedMinRows - 1, 64, 64}, {64, kBlockedMinCols - 1, 64},
                             {64, 64, kBlockedMinDepth - 1}, {3, 256, 200}, {200, 1, 200}};
  for (const auto& shape : shapes) {
    const Index m = shape[0], n = shape[1], k = shape[2];
    const MatrixXf a = RandomMatrix(k, m, 7), b = RandomMatrix(k, n, 8);  // used as a^T b
    MatrixXf via_multiply(m, n), via_blocked(m, n), via_eigen(m, n);
    Multiply(a, Op::kTransposed, b, Op::kPlain, via_multiply, false);
    BlockedMatmul(OperandOf(a, k, m, true), OperandOf(b, k, n, false), via_blocked.data(), m, false);
    via_eigen.noalias() = a.transpose() * b;
    const bool blocked = m >= kBlockedMinRows && n >= kBlockedMinCols && k >= kBlockedMinDepth;
    const MatrixXf& expected = blocked ? via_blocked : via_eigen;
    EXPECT_EQ(std::memcmp(via_multiply.data(), expected.data(), expected.size() * sizeof(float)), 0)
        << m << " x " << n << " x " << k << (blocked ? " should use the blocked kernel" : " should use Eigen");
  }
  // One plain column is the matrix-vector path of the blocked kernel.
  const MatrixXf w = RandomMatrix(200, 200, 16), x = RandomMatrix(200, 1, 17);
  MatrixXf via_multiply(200, 1), via_blocked(200, 1);
  Multiply(w, Op::kPlain, x, Op::kPlain, via_multiply, false);
  BlockedMatmul(OperandOf(w, 200, 200, false), OperandOf(x, 200, 1, false), via_blocked.data(), 200, false);
  EXPECT_EQ(std::memcmp(via_multiply.data(), via_blocked.data(), 200 * sizeof(float)), 0);
  // The two kernels round differently on a large product, so the tests above
  // can tell them apart.
  const MatrixXf a = RandomMatrix(300, 300, 9), b = RandomMatrix(300, 64, 10);
  MatrixXf blocked(300, 64), eigen(300, 64);
  Multiply(a, Op::kPlain, b, Op::kPlain, blocked, false);
  eigen.noalias() = a * b;
  EXPECT_NE(std::memcmp(blocked.data(), eigen.data(), eigen.size() * sizeof(float)), 0);
}

TEST(Multiply, EigenKernelGivesEigensProductInEveryForm) {
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kEigen);
  const MatrixXf a = RandomMatrix(64, 64, 11), b = RandomMatrix(64, 64, 12);
  MatrixXf c = RandomMatrix(64, 64, 13), expected = c;
  Multiply(a, Op::kPlain, b, Op::kTransposed, c, /*accumulate=*/true);
  expected.noalias() += a * b.transpose();
  EXPECT_EQ(c, expected);
  Multiply(a, Op::kTransposed, b, Op::kTransposed, c, /*accumulate=*/false);
  expected.noalias() = a.transpose() * b.transpose();
  EXPECT_EQ(c, expected);
}

TEST(Multiply, WorksOnColumnBlocksAndResizesItsResult) {
  if (!BlockedMatmulAvailable()) GTEST_SKIP() << "this build has no blocked kernel";
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kBlocked);
  const MatrixXf w = RandomMatrix(100, 80, 14), x = RandomMatrix(80, 256, 15);
  MatrixXf y = MatrixXf::Zero(100, 256);
  Multiply(w, Op::kPlain, x.middleCols(128, 128), Op::kPlain, y.middleCols(128, 128), false);
  EXPECT_TRUE(y.leftCols(128).isZero(0));
  ExpectProductNear(w, false, x.middleCols(128, 128), false, MatrixXf(), false, y.data() + 128 * 100, 100, "block");
  MatrixXf resized;  // empty: Multiply sizes it, as Eigen's assignment does
  Multiply(w, Op::kPlain, x, Op::kPlain, resized, false);
  ASSERT_EQ(resized.rows(), 100);
  ASSERT_EQ(resized.cols(), 256);
  ExpectProductNear(w, false, x, false, MatrixXf(), false, resized.data(), 100, "resized");
}

TEST(SetMatmulKernel, RefusesTheBlockedKernelWhereTheBuildLacksIt) {
  KernelGuard guard;
  if (BlockedMatmulAvailable()) {
    SetMatmulKernel(MatmulKernel::kBlocked);
    EXPECT_EQ(CurrentMatmulKernel(), MatmulKernel::kBlocked);
  } else {
    EXPECT_THROW(SetMatmulKernel(MatmulKernel::kBlocked), std::invalid_argument);
    EXPECT_EQ(CurrentMatmulKernel(), MatmulKernel::kEigen);
  }
  SetMatmulKernel(MatmulKernel::kEigen);
  EXPECT_EQ(CurrentMatmulKernel(), MatmulKernel::kEigen);
}

// The kernel and Eigen's threads are settings of the calling thread: another
// thread does not see them, and ScopedCompute restores what was there.
TEST(ScopedCompute, AppliesToItsOwnThreadOnlyAndRestoresThePreviousSettings) {
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kEigen);
  MatmulKernel fresh_thread = MatmulKernel::kEigen;
  std::thread([&] { fresh_thread = CurrentMatmulKernel(); }).join();
  EXPECT_EQ(fresh_thread, DefaultMatmulKernel());
  EXPECT_EQ(CurrentMatmulKernel(), MatmulKernel::kEigen);
  EXPECT_EQ(DefaultMatmulKernel(), BlockedMatmulAvailable() ? MatmulKernel::kBlocked : MatmulKernel::kEigen);

  const int threads_before = Eigen::nbThreads();
  {
    const ScopedCompute outer({DefaultMatmulKernel(), 2});
    EXPECT_EQ(CurrentMatmulKernel(), DefaultMatmulKernel());
#ifdef _OPENMP
    EXPECT_EQ(Eigen::nbThreads(), 2);
#endif
    {
      const ScopedCompute inner({MatmulKernel::kEigen, 1});
      EXPECT_EQ(CurrentMatmulKernel(), MatmulKernel::kEigen);
      EXPECT_EQ(Eigen::nbThreads(), 1);
      int other_threads = 0;
      MatmulKernel other_kernel = MatmulKernel::kEigen;
      std::thread([&] {
        const ScopedCompute elsewhere({DefaultMatmulKernel(), 1});
        other_kernel = CurrentMatmulKernel();
        other_threads = Eigen::nbThreads();
      }).join();
      EXPECT_EQ(other_kernel, DefaultMatmulKernel());
      EXPECT_EQ(other_threads, 1);
      EXPECT_EQ(CurrentMatmulKernel(), MatmulKernel::kEigen);  // Untouched by the other thread's scope.
    }
    EXPECT_EQ(CurrentMatmulKernel(), DefaultMatmulKernel());
#ifdef _OPENMP
    EXPECT_EQ(Eigen::nbThreads(), 2);
#endif
  }
  EXPECT_EQ(CurrentMatmulKernel(), MatmulKernel::kEigen);
  EXPECT_EQ(Eigen::nbThreads(), threads_before);
}

}  // namespace
}  // namespace imbue::nn
