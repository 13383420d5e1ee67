#pragma once
// What the tests of nn/matmul.h's kernels share (matmul_test.cc for the
// blocked fp32 kernel, matmul_bf16_test.cc for the bf16 one): random
// operands, the entry-by-entry check against a double-precision product
// under a kernel's own error bound, and the sweep over a kernel's tile
// edges, which the two kernels differ in only by their shapes and bounds.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <tuple>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "imbue/core/rng.h"
#include "imbue/nn/matmul.h"

namespace imbue::testing {

// Restores the calling thread's kernel and bf16 roles after a test that changes them.
class KernelGuard {
 public:
  KernelGuard() : kernel_(nn::CurrentMatmulKernel()), roles_(nn::CurrentBf16Roles()) {}
  ~KernelGuard() {
    nn::SetMatmulKernel(kernel_);
    nn::SetBf16Roles(roles_);
  }

 private:
  nn::MatmulKernel kernel_;
  nn::ProductRoles roles_;
};

// Entries uniform in [-1, 1).
inline Eigen::MatrixXf RandomMatrix(Eigen::Index rows, Eigen::Index cols, uint64_t seed) {
  Rng rng(seed);
  Eigen::MatrixXf m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = static_cast<float>(2.0 * rng.Uniform() - 1.0);
  return m;
}

// op(m) in double precision.
inline Eigen::MatrixXd InDouble(const Eigen::MatrixXf& m, bool transposed) {
  return transposed ? Eigen::MatrixXd(m.cast<double>().transpose()) : Eigen::MatrixXd(m.cast<double>());
}

inline nn::MatmulOperand OperandOf(const Eigen::MatrixXf& storage, Eigen::Index rows, Eigen::Index cols,
                                   bool transposed) {
  return {storage.data(), rows, cols, storage.rows(), transposed};
}

// Every floating-point summation of k products, in any order, with or without
// FMA, is within gamma(k + 1) * sum |a_i b_i| of the exact sum (Higham,
// Accuracy and Stability of Numerical Algorithms, section 3.1); one more term
// covers the add into an accumulated C.
inline double Fp32Gamma(Eigen::Index terms) {
  const double u = std::numeric_limits<float>::epsilon() / 2;
  return (terms + 2) * u / (1 - (terms + 2) * u);
}

// bf16 keeps 8 significant bits: rounding to nearest moves a value by at most
// u = 2^-8 of itself, so a product of two rounded operands is within
// (2u + u^2) |a b| of the exact one. vdpbf16ps then sums the (exactly
// representable) products in fp32, within gamma(k + 2) of fp32's unit
// roundoff as any fp32 summation (Higham, section 3.1).
inline constexpr double kBf16UnitRoundoff = 1.0 / 256;

inline double Bf16Bound(Eigen::Index depth) {
  const double rounding = 2 * kBf16UnitRoundoff + kBf16UnitRoundoff * kBf16UnitRoundoff;
  return rounding + Fp32Gamma(depth) * (1 + rounding);
}

// The largest error a kernel may make in one entry of C = op(A) op(B) (+ C0
// when accumulating), given the depth, sum_l |op(A)_il op(B)_lj| (products)
// and |C0_ij| (0 when assigning).
using ErrorBound = std::function<double(Eigen::Index depth, bool accumulate, double products, double c0)>;

struct ErrorReport {
  int failures = 0;
  // max |error| / (products + |C0|), over entries where that is > 0: the
  // magnitude every fp32 summation's error scales with, so that an fp32
  // kernel's stays near fp32's unit roundoff even where C0 dwarfs a product.
  double largest_relative = 0;
};

// Checks c (column-major, leading dimension ldc) against op(a) op(b) (+ c0
// when accumulating), entry by entry, within bound; an indexing mistake is
// off by O(1). Reports the first three failures by entry.
inline ErrorReport ExpectProductWithin(const ErrorBound& bound, const Eigen::MatrixXf& a, bool ta,
                                       const Eigen::MatrixXf& b, bool tb, const Eigen::MatrixXf& c0, bool accumulate,
                                       const float* c, Eigen::Index ldc, const std::string& what) {
  const Eigen::MatrixXd lhs = InDouble(a, ta), rhs = InDouble(b, tb);
  const Eigen::MatrixXd products = lhs.cwiseAbs() * rhs.cwiseAbs();
  Eigen::MatrixXd exact = lhs * rhs;
  if (accumulate) exact += c0.cast<double>();
  ErrorReport report;
  for (Eigen::Index j = 0; j < exact.cols(); ++j) {
    for (Eigen::Index i = 0; i < exact.rows(); ++i) {
      const double error = std::abs(c[i + j * ldc] - exact(i, j));
      const double accumulated = accumulate ? std::abs(c0(i, j)) : 0.0;
      const double allowed = bound(lhs.cols(), accumulate, products(i, j), accumulated) + 1e-30;
      const double magnitude = products(i, j) + accumulated;
      if (magnitude > 0) report.largest_relative = std::max(report.largest_relative, error / magnitude);
      if (error > allowed && ++report.failures <= 3) {
        ADD_FAILURE() << what << ": C(" << i << ", " << j << ") = " << c[i + j * ldc] << ", exact " << exact(i, j)
                      << ", bound " << allowed;
      }
    }
  }
  EXPECT_EQ(report.failures, 0) << what;
  return report;
}

// A kernel of nn/matmul.h's signature: C [rows of op(a), cols of op(b)] =
// (or +=) op(a) op(b).
using MatmulFunction = std::function<void(const nn::MatmulOperand& a, const nn::MatmulOperand& b, float* c,
                                          Eigen::Index ldc, bool accumulate)>;

// Where a kernel's tiling has edges: the sweep runs every combination.
struct TileEdges {
  std::vector<Eigen::Index> rows, cols, depths;
};

// kernel against the exact product within bound at every (rows, cols, depth)
// of edges, in all four transpose forms, assigning or accumulating by turns,
// with A, B and C inside larger storage; and nothing outside C written.
// Returns the largest relative error over the sweep (ErrorReport), which
// tells how sharp bound is.
inline double ExpectExactAtEveryTileEdge(const MatmulFunction& kernel, const ErrorBound& bound,
                                         const TileEdges& edges) {
  using Eigen::Index;
  using Eigen::MatrixXf;
  uint64_t seed = 1;
  double largest_relative = 0;
  for (Index m : edges.rows) {
    for (Index n : edges.cols) {
      for (Index k : edges.depths) {
        for (int form = 0; form < 4; ++form) {
          const bool ta = form & 1, tb = form & 2;
          const bool accumulate = (m + n + k + form) % 2 == 0;
          // Stored inside larger matrices (outer stride above the rows), so a
          // kernel that assumes packed storage reads the wrong entries.
          const MatrixXf a_store = RandomMatrix((ta ? k : m) + 3, ta ? m : k, ++seed);
          const MatrixXf b_store = RandomMatrix((tb ? n : k) + 5, tb ? k : n, ++seed);
          const MatrixXf a = a_store.topRows(ta ? k : m), b = b_store.topRows(tb ? n : k);
          const Index ldc = m + 7;
          MatrixXf c_store = RandomMatrix(ldc, n + 1, ++seed);
          const MatrixXf before = c_store;
          const MatrixXf c0 = c_store.topLeftCorner(m, n);
          kernel(OperandOf(a_store, a.rows(), a.cols(), ta), OperandOf(b_store, b.rows(), b.cols(), tb),
                 c_store.data(), ldc, accumulate);
          const std::string what = ::testing::PrintToString(std::make_tuple(m, n, k, ta, tb, accumulate));
          const ErrorReport report = ExpectProductWithin(bound, a, ta, b, tb, c0, accumulate, c_store.data(), ldc, what);
          largest_relative = std::max(largest_relative, report.largest_relative);
          // Nothing outside C [m, n] is touched: not the rows below it, not the column after.
          EXPECT_EQ(c_store.bottomRows(ldc - m), before.bottomRows(ldc - m)) << what;
          EXPECT_EQ(c_store.col(n), before.col(n)) << what;
        }
      }
    }
  }
  return largest_relative;
}

// kernel's columns of C are the same bits whatever the number of columns
// beside them: for every width first_width..24 (a last panel of every width
// the kernels' 12-column tiles leave) in all four transpose forms, the
// product with B's first n columns equals the first n columns of the product
// with all 24 of them. A kernel whose narrow last panel mixes or drops
// columns fails it.
inline void ExpectColumnsIndependentOfTheirNeighbours(const MatmulFunction& kernel, Eigen::Index first_width = 1) {
  using Eigen::Index;
  using Eigen::MatrixXf;
  constexpr Index kRows = 33, kDepth = 37, kAllColumns = 24;
  for (int form = 0; form < 4; ++form) {
    const bool ta = form & 1, tb = form & 2;
    const MatrixXf a = RandomMatrix(ta ? kDepth : kRows, ta ? kRows : kDepth, 100 + form);
    const MatrixXf b = RandomMatrix(tb ? kAllColumns : kDepth, tb ? kDepth : kAllColumns, 200 + form);
    MatrixXf all(kRows, kAllColumns);
    kernel(OperandOf(a, a.rows(), a.cols(), ta), OperandOf(b, b.rows(), b.cols(), tb), all.data(), kRows, false);
    for (Index n = first_width; n <= kAllColumns; ++n) {
      // B's first n columns of op(B), in storage of their own.
      const MatrixXf part = tb ? MatrixXf(b.topRows(n)) : MatrixXf(b.leftCols(n));
      MatrixXf c(kRows, n);
      kernel(OperandOf(a, a.rows(), a.cols(), ta), OperandOf(part, part.rows(), part.cols(), tb), c.data(), kRows,
             false);
      for (Index j = 0; j < n; ++j) {
        for (Index i = 0; i < kRows; ++i) {
          ASSERT_EQ(c(i, j), all(i, j)) << "form " << form << ", " << n << " columns: entry (" << i << ", " << j << ")";
        }
      }
    }
  }
}

}  // namespace imbue::testing
