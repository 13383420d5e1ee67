// Weights packed ahead of their bf16 products (nn::Bf16PackedLhs): a product
// from a pack is Bf16Matmul's bit for bit at every tile and block edge; a
// pack written in pieces, as an update step finishes the columns, is the
// whole pack; an Mlp's packed products are its unpacked ones, and a new
// parameter version drops the packs; and the fused step leaves a network and
// its target packed exactly as packing them afterwards would.

#include <cstring>
#include <vector>

#include <gtest/gtest.h>

#include "imbue/core/rng.h"
#include "imbue/nn/fused_step.h"
#include "imbue/nn/matmul.h"
#include "imbue/nn/mlp.h"
#include "matmul_test_support.h"

namespace imbue::nn {
namespace {

using Eigen::Index;
using Eigen::MatrixXf;

using testing::KernelGuard;
using testing::RandomMatrix;

bool SameBits(const MatrixXf& a, const MatrixXf& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

// op(A) [rows, depth] stored in a larger matrix (a stride past its rows).
struct StoredOperand {
  MatrixXf storage;
  MatmulOperand operand;
};
StoredOperand Operand(Index rows, Index depth, bool transposed, uint64_t seed) {
  const Index stored_rows = transposed ? depth : rows;
  const Index stored_cols = transposed ? rows : depth;
  StoredOperand a{RandomMatrix(stored_rows + 3, stored_cols, seed), {}};
  a.operand = {a.storage.data(), stored_rows, stored_cols, a.storage.rows(), transposed};
  return a;
}

TEST(Bf16PackedLhs, AProductFromAPackIsBf16MatmulsBitForBit) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  int checked = 0;
  for (bool transposed : {false, true}) {
    // Rows around a 32-row panel and a 128-row block; depths odd and even
    // around the 512-step depth block. 300 x 1030 is packed with streaming
    // stores, the rest with plain ones.
    for (Index rows : {1, 15, 16, 17, 33, 129, 300}) {
      for (Index depth : {1, 2, 3, 31, 511, 512, 513, 1030}) {
        const StoredOperand a = Operand(rows, depth, transposed, 100 * rows + depth);
        Bf16PackedLhs packed;
        PackBf16Lhs(a.operand, &packed);
        for (Index cols : {1, 13, 40}) {
          const MatrixXf b = RandomMatrix(depth, cols, cols);
          const MatmulOperand rhs = {b.data(), depth, cols, depth, false};
          const MatrixXf bias = RandomMatrix(rows, 1, 9);
          Epilogue epilogue;
          epilogue.bias = bias.data();
          epilogue.relu = true;
          for (int form = 0; form < 3; ++form) {  // assign, assign with bias and ReLU, accumulate
            const bool accumulate = form == 2;
            const Epilogue finish = form == 1 ? epilogue : Epilogue{};
            MatrixXf expected = RandomMatrix(rows, cols, 5), from_pack = expected;
            Bf16Matmul(a.operand, rhs, expected.data(), rows, accumulate, finish);
            Bf16MatmulPackedLhs(packed, rhs, from_pack.data(), rows, accumulate, finish);
            ASSERT_TRUE(SameBits(expected, from_pack))
                << rows << " x " << depth << " x " << cols << (transposed ? ", A transposed" : "") << ", form "
                << form;
            ++checked;
          }
        }
      }
    }
  }
  EXPECT_EQ(checked, 2 * 7 * 8 * 3 * 3);
}

TEST(Bf16PackedLhs, PackedInPiecesItIsTheWholePack) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  Rng rng(7);
  for (bool transposed : {false, true}) {
    // 700 x 700 (paper-dual's layer) and larger packs are written with streaming stores.
    for (Index rows : {16, 17, 129, 300, 700}) {
      for (Index depth : {4, 33, 513, 700}) {
        const StoredOperand a = Operand(rows, depth, transposed, rows + depth);
        Bf16PackedLhs whole, pieces;
        PackBf16Lhs(a.operand, &whole);
        PrepareBf16Lhs(a.operand, &pieces);
        // Pieces of random lengths in the unit, empty ones among them, in
        // order, the last ending the matrix.
        const Index unit = Bf16LhsColumnUnit(transposed);
        const Index columns = a.operand.cols;
        Index first = 0;
        while (first < columns) {
          const Index last = std::min(columns, first + unit * static_cast<Index>(rng.UniformInt(4)));
          PackBf16LhsColumns(a.operand, first, last, &pieces);
          first = last;
        }
        ASSERT_EQ(pieces.words.size(), whole.words.size());
        EXPECT_TRUE(pieces.words == whole.words) << rows << " x " << depth << (transposed ? ", transposed" : "");
      }
    }
  }
}

TEST(Bf16PackedLhs, ShapesThatDoNotMatchAreRefused) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  const StoredOperand a = Operand(40, 30, false, 1);
  Bf16PackedLhs packed;
  PackBf16Lhs(a.operand, &packed);
  const MatrixXf b = RandomMatrix(31, 8, 2);
  MatrixXf c(40, 8);
  EXPECT_THROW(Bf16MatmulPackedLhs(packed, {b.data(), 31, 8, 31, false}, c.data(), 40, false), std::invalid_argument);
  // A piece that starts inside a unit, or a pack prepared for another operand.
  const StoredOperand t = Operand(40, 30, true, 3);
  Bf16PackedLhs transposed;
  PrepareBf16Lhs(t.operand, &transposed);
  EXPECT_THROW(PackBf16LhsColumns(t.operand, 8, 16, &transposed), std::invalid_argument);
  EXPECT_THROW(PackBf16LhsColumns(a.operand, 0, 2, &transposed), std::invalid_argument);
  // Multiply refuses a pack of another operand rather than reading it.
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kBf16);
  const MatrixXf w = RandomMatrix(40, 30, 4);
  MatrixXf y;
  EXPECT_THROW(Multiply(w, Op::kTransposed, RandomMatrix(40, 8, 6), Op::kPlain, y, false, ProductRole::kInputGradient,
                        {}, &packed),
               std::invalid_argument);
}

// 37 inputs, two hidden layers of 150, 3 softmax outputs: every layer but the
// output one has both packs, and the 150 x 150 layer spans several of the
// fused step's chunks.
Mlp Network(uint64_t seed) {
  Rng rng(seed);
  return Mlp({37, 150, 2, 3, OutputActivation::kSoftmax}, rng);
}

struct Passes {
  MatrixXf forward, inferred, d_input;
  Eigen::VectorXf gradients;
};
Passes RunPasses(Mlp& network, const MatrixXf& x, const MatrixXf& d_output) {
  Passes out;
  out.forward = network.Forward(x);
  MatrixXf scratch_a, scratch_b;
  network.Infer(x, out.inferred, scratch_a, scratch_b);
  network.ZeroGradients();
  network.Backward(d_output, /*accumulate_parameter_gradients=*/true, &out.d_input);
  out.gradients = network.gradients();
  return out;
}
void ExpectSamePasses(const Passes& a, const Passes& b, const char* what) {
  EXPECT_TRUE(SameBits(a.forward, b.forward)) << what << ": Forward";
  EXPECT_TRUE(SameBits(a.inferred, b.inferred)) << what << ": Infer";
  EXPECT_TRUE(SameBits(a.d_input, b.d_input)) << what << ": the input gradient";
  EXPECT_TRUE(a.gradients == b.gradients) << what << ": the parameter gradients";
}

TEST(Bf16ProductPacks, AnMlpsPackedProductsAreItsUnpackedOnesAndANewVersionDropsThem) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kBf16);
  const MatrixXf x = RandomMatrix(37, 64, 1), d_output = RandomMatrix(3, 64, 2);
  Mlp packed = Network(3), plain = Network(3);
  packed.PackBf16Products();
  ASSERT_TRUE(packed.HoldsBf16ProductPacks());
  ASSERT_FALSE(plain.HoldsBf16ProductPacks());
  ExpectSamePasses(RunPasses(packed, x, d_output), RunPasses(plain, x, d_output), "packed");

  // A change through parameters() is a new version: the packs are dropped and
  // the products read the new weights.
  packed.parameters() *= 0.5f;
  plain.parameters() *= 0.5f;
  EXPECT_FALSE(packed.HoldsBf16ProductPacks());
  ExpectSamePasses(RunPasses(packed, x, d_output), RunPasses(plain, x, d_output), "after a change");

  // While the version holds, the products do read the packs: a change the
  // version does not see (through a reference kept from before, which
  // parameters() warns against) is not in them.
  Eigen::VectorXf& kept = packed.parameters();
  packed.PackBf16Products();
  kept *= 2.0f;
  Mlp unpacked = packed;
  unpacked.parameters();  // the same values, a new version: no packs
  ASSERT_TRUE(packed.HoldsBf16ProductPacks());
  ASSERT_FALSE(unpacked.HoldsBf16ProductPacks());
  EXPECT_FALSE(SameBits(packed.Forward(x), unpacked.Forward(x))) << "the packed products did not read the packs";
}

TEST(Bf16ProductPacks, NoneOnAnotherKernel) {
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kEigen);
  Mlp network = Network(4);
  network.PackBf16Products();
  EXPECT_FALSE(network.HoldsBf16ProductPacks());
}

void FillGradients(Mlp& network, uint64_t seed) {
  Rng rng(seed);
  for (Index p = 0; p < network.num_parameters(); ++p) network.gradients()[p] = static_cast<float>(rng.Uniform() - 0.5);
}

TEST(Bf16ProductPacks, TheFusedStepLeavesBothNetworksPackedAsPackingThemAfterwardsWould) {
  if (!Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  KernelGuard guard;
  SetMatmulKernel(MatmulKernel::kBf16);
  ASSERT_GT(Network(0).num_parameters(), 3 * kStepChunk) << "the networks should span several chunks";
  const MatrixXf x = RandomMatrix(37, 40, 5), d_output = RandomMatrix(3, 40, 6);
  for (double clip : {0.0, 0.5}) {
    Mlp network = Network(7), target = Network(8);
    Adam adam({1e-3}, network.num_parameters());
    for (int step = 0; step < 2; ++step) {
      FillGradients(network, 10 + step);
      StepAndSoftUpdate(network, adam, clip, 0.06f, target);
      for (Mlp* stepped : {&network, &target}) {
        ASSERT_TRUE(stepped->HoldsBf16ProductPacks()) << "clip " << clip << ", step " << step;
        // The same parameters packed whole afterwards, and not packed at all.
        Mlp repacked = *stepped, unpacked = *stepped;
        repacked.parameters();
        repacked.PackBf16Products();
        unpacked.parameters();
        ExpectSamePasses(RunPasses(*stepped, x, d_output), RunPasses(repacked, x, d_output), "packed after");
        ExpectSamePasses(RunPasses(*stepped, x, d_output), RunPasses(unpacked, x, d_output), "unpacked");
      }
    }
  }
}

}  // namespace
}  // namespace imbue::nn
