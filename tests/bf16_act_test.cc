// The bf16 "act" role: actors choosing actions from bf16 copies of their
// weights. The packed matrix-vector product against a double-precision
// reference with bf16's bound at the edges of its panels and groups; the
// parameter versions that tell a packed copy it is stale; an Mlp's packed
// inference; and Maddpg::Act packing again after every update, and only
// where the role is named.

#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "imbue/algo/maddpg.h"
#include "imbue/core/rng.h"
#include "imbue/nn/matmul.h"
#include "imbue/nn/mlp.h"
#include "matmul_test_support.h"

namespace imbue {
namespace {

using Eigen::Index;
using Eigen::MatrixXf;

using testing::RandomMatrix;

TEST(Bf16MatrixVector, MatchesTheExactProductWithinBf16sBoundAtEveryPanelEdge) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  double largest_relative = 0;
  // Rows around a 16-row panel and an 8-panel group; depths odd and even
  // around the 32 steps that one load of x covers.
  for (Index rows : {1, 3, 15, 16, 17, 33, 112, 127, 128, 129, 143, 144, 145, 255, 257, 700}) {
    for (Index depth : {1, 2, 3, 5, 31, 32, 33, 63, 64, 65, 700}) {
      const MatrixXf storage = RandomMatrix(rows + 5, depth, 1000 * rows + depth);  // a stride past the rows
      const MatrixXf x = RandomMatrix(depth + 7, 1, depth);                        // read no further than depth
      nn::Bf16PackedMatrix packed;
      nn::PackBf16Matrix({storage.data(), rows, depth, storage.rows(), false}, &packed);
      MatrixXf y = MatrixXf::Constant(rows + 3, 1, 7.0f);
      nn::Bf16MatrixVector(packed, x.data(), y.data());
      const Eigen::MatrixXd a = storage.topRows(rows).cast<double>();
      const Eigen::VectorXd v = x.topRows(depth).cast<double>();
      const Eigen::VectorXd exact = a * v;
      const Eigen::VectorXd magnitude = a.cwiseAbs() * v.cwiseAbs();
      int failures = 0;
      for (Index i = 0; i < rows; ++i) {
        const double error = std::abs(y(i) - exact(i));
        if (magnitude(i) > 0) largest_relative = std::max(largest_relative, error / magnitude(i));
        if (error > testing::Bf16Bound(depth) * magnitude(i) + 1e-30 && ++failures <= 3) {
          ADD_FAILURE() << rows << " x " << depth << ": y(" << i << ") = " << y(i) << ", exact " << exact(i);
        }
      }
      for (Index i = rows; i < rows + 3; ++i) EXPECT_EQ(y(i), 7.0f) << rows << " x " << depth << ": wrote past y";
    }
  }
  // It does round to bf16: an fp32 product would be 2^6 times closer.
  EXPECT_GE(largest_relative, 0.25 * testing::kBf16UnitRoundoff);
}

TEST(Bf16MatrixVector, AppliesTheBiasAndReluAsItStores) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  for (Index rows : {16, 40, 300}) {
    const MatrixXf a = RandomMatrix(rows, 50, rows);
    const MatrixXf x = RandomMatrix(50, 1, 2);
    const MatrixXf bias = RandomMatrix(rows, 1, 3);
    nn::Bf16PackedMatrix packed;
    nn::PackBf16Matrix({a.data(), rows, 50, rows, false}, &packed);
    MatrixXf plain(rows, 1), finished(rows, 1);
    nn::Bf16MatrixVector(packed, x.data(), plain.data());
    nn::Epilogue epilogue;
    epilogue.bias = bias.data();
    epilogue.relu = true;
    nn::Bf16MatrixVector(packed, x.data(), finished.data(), epilogue);
    int negative = 0;
    for (Index i = 0; i < rows; ++i) {
      EXPECT_EQ(finished(i), std::max(0.0f, plain(i) + bias(i))) << rows << " rows, entry " << i;
      negative += plain(i) + bias(i) < 0;
    }
    EXPECT_GT(negative, 0) << "the ReLU was never exercised";
  }
}

TEST(Bf16MatrixVector, PackingAgainReusesTheStorageAndATransposeIsRefused) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  const MatrixXf a = RandomMatrix(100, 60, 1);
  nn::Bf16PackedMatrix packed;
  nn::PackBf16Matrix({a.data(), 100, 60, 100, false}, &packed);
  const uint32_t* storage = packed.words.data();
  const MatrixXf b = RandomMatrix(100, 60, 2);
  nn::PackBf16Matrix({b.data(), 100, 60, 100, false}, &packed);
  EXPECT_EQ(packed.words.data(), storage);
  EXPECT_THROW(nn::PackBf16Matrix({a.data(), 100, 60, 100, true}, &packed), std::invalid_argument);
}

nn::Mlp Actor(int input, int width, int hidden_layers, uint64_t seed) {
  Rng rng(seed);
  return nn::Mlp({input, width, hidden_layers, 3, nn::OutputActivation::kSoftmax}, rng);
}

TEST(ParameterVersion, ChangesWithMutableAccessOnlyAndTravelsWithCopies) {
  nn::Mlp net = Actor(5, 20, 2, 1);
  const nn::Mlp& view = net;
  uint64_t version = net.parameter_version();
  const MatrixXf x = RandomMatrix(5, 4, 2);
  MatrixXf y, a, b;
  // Passes that leave the parameters alone keep the version.
  net.Forward(x);
  net.Infer(x, y, a, b);
  net.Backward(MatrixXf::Ones(3, 4), true, nullptr);
  (void)view.parameters();
  (void)view.weights(1);
  (void)view.bias(1);
  EXPECT_EQ(net.parameter_version(), version);
  // Each way in that may change them gives a new one.
  for (int way = 0; way < 3; ++way) {
    if (way == 0) net.parameters()[0] += 1.0f;
    if (way == 1) net.weights(1)(0, 0) += 1.0f;
    if (way == 2) net.bias(0)(0) += 1.0f;
    EXPECT_NE(net.parameter_version(), version) << "way " << way;
    version = net.parameter_version();
  }
  const nn::Mlp copy = net;
  EXPECT_EQ(copy.parameter_version(), net.parameter_version());
  const nn::Mlp other = Actor(5, 20, 2, 1);  // the same parameters as net had at first, another network
  EXPECT_NE(other.parameter_version(), net.parameter_version());
}

TEST(Bf16Inference, FollowsTheFp32NetworkAndRepacksAfterAChange) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  nn::Mlp net = Actor(12, 200, 2, 3);
  const MatrixXf x = RandomMatrix(12, 1, 4);
  nn::Bf16Weights packed;
  net.PackBf16(&packed);
  ASSERT_EQ(packed.layers.size(), 3u);
  EXPECT_GT(packed.layers[0].rows, 0);
  EXPECT_GT(packed.layers[1].rows, 0);
  EXPECT_EQ(packed.layers[2].rows, 0) << "a 3-row output layer stays fp32";
  MatrixXf fp32, bf16, a, b;
  net.Infer(x, fp32, a, b);
  net.InferBf16(packed, x, bf16, a, b);
  EXPECT_NEAR(bf16.sum(), 1.0f, 1e-5f);
  EXPECT_LE((bf16 - fp32).cwiseAbs().maxCoeff(), 0.02f);
  EXPECT_GT((bf16 - fp32).cwiseAbs().maxCoeff(), 0.0f) << "the packed layers did not round";

  // Packing an unchanged network again is a no-op; a changed one is stale
  // until packed again, and then reads the new weights.
  const uint64_t packed_version = packed.version;
  net.PackBf16(&packed);
  EXPECT_EQ(packed.version, packed_version);
  net.weights(0) *= -1.0f;
  EXPECT_THROW(net.InferBf16(packed, x, bf16, a, b), std::invalid_argument);
  net.PackBf16(&packed);
  MatrixXf repacked, fresh_output;
  net.InferBf16(packed, x, repacked, a, b);
  nn::Bf16Weights fresh;
  net.PackBf16(&fresh);
  net.InferBf16(fresh, x, fresh_output, a, b);
  EXPECT_EQ(repacked, fresh_output);
  EXPECT_NE(repacked, bf16);
}

TEST(Bf16Inference, ANetworkWithoutWideLayersIsTheFp32Network) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  nn::Mlp net = Actor(12, 10, 2, 5);  // every layer under 16 outputs
  const MatrixXf x = RandomMatrix(12, 1, 6);
  nn::Bf16Weights packed;
  net.PackBf16(&packed);
  MatrixXf fp32, bf16, a, b;
  net.Infer(x, fp32, a, b);
  net.InferBf16(packed, x, bf16, a, b);
  EXPECT_EQ(bf16, fp32);
}

MaddpgConfig Bf16Config(nn::ProductRoles roles) {
  MaddpgConfig config;
  config.hidden_width = 64;
  config.hidden_layers = 2;
  config.batch_size = 32;
  config.compute.kernel = nn::MatmulKernel::kBf16;
  config.compute.bf16_roles = roles;
  config.regularizer = RegularizerKind::kPerStateKl;
  return config;
}

ReplayBatch Batch(int agents, int obs, int batch) {
  ReplayBatch b;
  b.observations = RandomMatrix(agents * obs, batch, 11);
  b.actions = RandomMatrix(agents * 3, batch, 12).cwiseAbs();
  b.rewards = -RandomMatrix(agents, batch, 13).cwiseAbs();
  b.next_observations = RandomMatrix(agents * obs, batch, 14);
  b.next_arrived = MatrixXf::Zero(agents, batch);
  return b;
}

// What agent i's actor gives for its observation, in fp32 or from a fresh bf16 copy.
Eigen::VectorXf ActorOutput(const Maddpg& maddpg, int i, const MatrixXf& observations, bool bf16) {
  const nn::ScopedCompute compute(maddpg.config().compute);
  const nn::Mlp& actor = maddpg.agent(i).actor;
  const MatrixXf x = observations.col(i);
  MatrixXf y, a, b;
  if (bf16) {
    nn::Bf16Weights packed;
    actor.PackBf16(&packed);
    actor.InferBf16(packed, x, y, a, b);
  } else {
    nn::Mlp copy = actor;
    copy.Infer(x, y, a, b);
  }
  return y.col(0);
}

TEST(Bf16Act, ActorsActFromBf16CopiesPackedAgainAfterEachUpdate) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  const std::vector<AgentSpec> agents = {AgentSpec{{0.0, 0.6, 0.4}, 1.0}, AgentSpec{{0.4, 0.6, 0.0}, 1.0}};
  for (int agent_threads : {1, 2}) {
    MaddpgConfig config = Bf16Config(nn::kAllProductRoles);
    config.agent_threads = agent_threads;
    Maddpg maddpg(config, agents, 6, 3, 7);
    const MatrixXf observations = RandomMatrix(6, 2, 8);
    MatrixXf before, after;
    maddpg.Act(observations, before);
    std::vector<AgentUpdateStats> stats;
    maddpg.Update(Batch(2, 6, 32), stats);
    maddpg.Act(observations, after);
    for (int i = 0; i < 2; ++i) {
      EXPECT_EQ(Eigen::VectorXf(after.col(i)), ActorOutput(maddpg, i, observations, true))
          << "agent " << i << ", " << agent_threads << " agent threads: acted from stale weights";
      EXPECT_NE(Eigen::VectorXf(after.col(i)), ActorOutput(maddpg, i, observations, false))
          << "agent " << i << ": acted in fp32";
      EXPECT_NE(before.col(i), after.col(i)) << "agent " << i << ": the update changed nothing";
    }
  }
}

TEST(Bf16Act, WithoutTheActRoleActorsActInFp32) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  const nn::ProductRoles update_only = nn::kAllProductRoles & ~static_cast<nn::ProductRoles>(nn::ProductRole::kAct);
  Maddpg maddpg(Bf16Config(update_only), {AgentSpec{{0.0, 0.6, 0.4}, 1.0}}, 6, 3, 7);
  const MatrixXf observations = RandomMatrix(6, 1, 8);
  MatrixXf distributions;
  maddpg.Act(observations, distributions);
  EXPECT_EQ(Eigen::VectorXf(distributions.col(0)), ActorOutput(maddpg, 0, observations, false));
}

}  // namespace
}  // namespace imbue
