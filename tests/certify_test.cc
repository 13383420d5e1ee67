// imbue certify: the interval bounds never below or above what the network
// computes on random points of the box (fp32, and the bf16 acting path where
// the CPU has it); branch and bound on networks whose answer is known; the
// grid's state set counted by hand on a 2 x 2 grid, and a planted forbidden
// argmax found in every state; the command end to end.

#include "imbue/analysis/certify.h"

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "imbue/core/rng.h"
#include "imbue/config/config.h"
#include "imbue/env/spread/spread.h"
#include "imbue/env/spread/spread_config.h"
#include "imbue/nn/matmul.h"
#include "test_util.h"

namespace imbue {
namespace {

nn::ComputeSettings Float32Compute() {
  nn::ComputeSettings compute;
  compute.kernel = nn::DefaultMatmulKernel();
  return compute;
}

// A random actor of the given width whose output layer is scaled up, so
// that its softmax is far from uniform and the bounds have something to hold.
nn::Mlp RandomActor(int input, int width, int output, uint64_t seed, float output_scale) {
  Rng rng(seed);
  nn::Mlp actor({input, width, 2, output, nn::OutputActivation::kSoftmax}, rng);
  const int last = actor.num_layers() - 1;
  actor.weights(last) *= output_scale;
  actor.bias(last) *= output_scale;
  return actor;
}

ObservationBox RandomBox(int dims, Rng& rng, double max_width) {
  std::vector<double> lo(dims), hi(dims);
  for (int d = 0; d < dims; ++d) {
    lo[d] = -2.0 + 2.0 * rng.Uniform();
    hi[d] = lo[d] + max_width * rng.Uniform();
  }
  return FloatBox(lo, hi);
}

// Points uniform in box [dims, count], floats inside it.
Eigen::MatrixXf PointsIn(const ObservationBox& box, int count, Rng& rng) {
  Eigen::MatrixXf x(box.dims(), count);
  for (int c = 0; c < count; ++c) {
    for (int d = 0; d < box.dims(); ++d) {
      const float v = static_cast<float>(box.lo[d] + rng.Uniform() * (box.hi[d] - box.lo[d]));
      x(d, c) = std::clamp(v, static_cast<float>(box.lo[d]), static_cast<float>(box.hi[d]));
    }
  }
  return x;
}

TEST(CertifyBounds, NeverViolatedByRandomPointsInFloat32) {
  const nn::ScopedCompute compute(Float32Compute());
  int64_t checked = 0;
  for (int width : {8, 32, 100}) {
    for (uint64_t seed : {1u, 2u, 3u}) {
      nn::Mlp actor = RandomActor(6, width, 5, seed, 8.0f);
      ActorBounds bounds(actor, ActorArithmetic::kFloat32);
      Rng rng(seed * 100 + width);
      for (double max_width : {0.0, 0.01, 0.3, 3.0}) {
        const ObservationBox box = RandomBox(6, rng, max_width);
        std::vector<double> lower, upper;
        bounds.Bound(box.lo.data(), box.hi.data(), &lower, &upper);
        const Eigen::MatrixXf x = PointsIn(box, 30000, rng);
        Eigen::MatrixXf y, a, b;
        actor.Infer(x, y, a, b);
        for (Eigen::Index c = 0; c < y.cols(); ++c) {
          for (int j = 0; j < 5; ++j) {
            ASSERT_LE(y(j, c), upper[j]) << "width " << width << " seed " << seed << " box width " << max_width;
            ASSERT_GE(y(j, c), lower[j]) << "width " << width << " seed " << seed << " box width " << max_width;
          }
        }
        checked += y.cols();
      }
    }
  }
  EXPECT_EQ(checked, 3 * 3 * 4 * 30000);
}

TEST(CertifyBounds, NeverViolatedOnTheBf16ActingPath) {
  if (!nn::Bf16MatmulAvailable()) GTEST_SKIP() << "this build has no bf16 kernel";
  nn::ComputeSettings compute;
  compute.kernel = nn::MatmulKernel::kBf16;
  ASSERT_EQ(ActingArithmetic(compute), ActorArithmetic::kBf16Act);
  for (uint64_t seed : {4u, 5u}) {
    nn::Mlp actor = RandomActor(8, 64, 3, seed, 8.0f);
    ActorBounds bounds(actor, ActorArithmetic::kBf16Act);
    ActingActor acting(actor, compute);
    Rng rng(seed);
    for (double max_width : {0.0, 0.05, 2.0}) {
      const ObservationBox box = RandomBox(8, rng, max_width);
      std::vector<double> lower, upper;
      bounds.Bound(box.lo.data(), box.hi.data(), &lower, &upper);
      const Eigen::MatrixXf x = PointsIn(box, 20000, rng);
      for (Eigen::Index c = 0; c < x.cols(); ++c) {
        const Eigen::MatrixXf& y = acting.Probabilities(x.col(c).data());
        for (int j = 0; j < 3; ++j) {
          ASSERT_LE(y(j, 0), upper[j]) << "seed " << seed << " box width " << max_width;
          ASSERT_GE(y(j, 0), lower[j]) << "seed " << seed << " box width " << max_width;
        }
      }
    }
  }
}

// A 2-input actor, hidden width 2, whose logits are (left, straight, right) =
// (slope * relu(x0 - knee) + offset, 0, 0): left's probability grows only
// where x0 passes the knee.
nn::Mlp KneeActor(double slope, double knee, double offset) {
  Rng rng(1);
  nn::Mlp actor({2, 2, 2, 3, nn::OutputActivation::kSoftmax}, rng);
  actor.parameters().setZero();
  actor.weights(0)(0, 0) = 1.0f;
  actor.bias(0)(0) = static_cast<float>(-knee);
  actor.weights(1)(0, 0) = 1.0f;
  actor.weights(2)(0, 0) = static_cast<float>(slope);
  actor.bias(2)(0) = static_cast<float>(offset);
  return actor;
}

BoxCertifyOptions QuickOptions() {
  BoxCertifyOptions options;
  options.compute = Float32Compute();
  options.budget_seconds = 5;
  options.random_points = 0;  // The branch and bound alone must find it.
  return options;
}

TEST(CertifyBox, CertifiesANetworkWhoseForbiddenActionIsSmallEverywhere) {
  // Over x0 in [0, 1]: left's logit at most 1 * 0.5 - 8, p(left) <= e^-7.5 / 2 < 0.001.
  const nn::Mlp actor = KneeActor(1.0, 0.5, -8.0);
  const ObservationBox box = FloatBox({0.0, -1.0}, {1.0, 1.0});
  const BoxAgentCertificate c = CertifyBox(actor, {0.0, 0.6, 0.4}, box, QuickOptions());
  EXPECT_TRUE(c.certified);
  EXPECT_FALSE(c.counterexample_found);
  EXPECT_EQ(c.certified_fraction, 1.0);
  EXPECT_LT(c.root_upper_bound, 0.001);
}

// Two hidden units that both compute relu(x0), and left's logit 10 (h_a - h_b) - 5: exactly -5
// everywhere (p(left) = 0.0034), but intervals do not know h_a = h_b, so over x0 in [0, 1] the bound
// on the logit is [-15, 5] and only boxes about a tenth wide certify.
nn::Mlp CancellingActor() {
  Rng rng(1);
  nn::Mlp actor({2, 2, 2, 3, nn::OutputActivation::kSoftmax}, rng);
  actor.parameters().setZero();
  actor.weights(0)(0, 0) = 1.0f;
  actor.weights(0)(1, 0) = 1.0f;
  actor.weights(1)(0, 0) = 1.0f;
  actor.weights(1)(1, 1) = 1.0f;
  actor.weights(2)(0, 0) = 10.0f;
  actor.weights(2)(0, 1) = -10.0f;
  actor.bias(2)(0) = -5.0f;
  return actor;
}

TEST(CertifyBox, SplitsUntilItCertifiesWhatTheWholeBoxCannot) {
  const nn::Mlp actor = CancellingActor();
  const BoxAgentCertificate c =
      CertifyBox(actor, {0.0, 0.6, 0.4}, FloatBox({0.0, -1.0}, {1.0, 1.0}), QuickOptions());
  EXPECT_GT(c.root_upper_bound, 0.5);
  EXPECT_TRUE(c.certified);
  EXPECT_FALSE(c.counterexample_found);
  EXPECT_EQ(c.certified_fraction, 1.0);
  EXPECT_GT(c.boxes_bounded, 8);
  EXPECT_GE(c.deepest, 3);
  EXPECT_LT(c.largest_sampled, 0.0035);
}

TEST(CertifyBox, FindsTheCounterexampleNearAKnownPoint) {
  // Left's logit 100 relu(x0 - 0.95) - 5: above delta only for x0 > about 0.965.
  const nn::Mlp actor = KneeActor(100.0, 0.95, -5.0);
  const ObservationBox box = FloatBox({0.0, -1.0}, {1.0, 1.0});
  const BoxAgentCertificate c = CertifyBox(actor, {0.0, 0.6, 0.4}, box, QuickOptions());
  ASSERT_TRUE(c.counterexample_found);
  EXPECT_FALSE(c.certified);
  EXPECT_EQ(c.counterexample_action, 0);
  EXPECT_GT(c.counterexample[0], 0.95f);
  // Checked by running the network on it.
  ActingActor acting(actor, Float32Compute());
  EXPECT_GT(acting.Probabilities(c.counterexample.data())(0, 0), 0.01f);
  EXPECT_GT(c.counterexample_probabilities[0], 0.01);
  EXPECT_GT(c.certified_fraction, 0.5);  // Most of the box was certified on the way.
}

TEST(CertifyBox, AMaskedActorIsCertifiedByConstruction) {
  nn::Mlp actor = KneeActor(100.0, 0.95, 5.0);  // Left would win everywhere but for the mask.
  actor.SetOutputMask({0, 1, 1});
  const BoxAgentCertificate c =
      CertifyBox(actor, {0.0, 0.6, 0.4}, FloatBox({0.0, -1.0}, {1.0, 1.0}), QuickOptions());
  EXPECT_TRUE(c.masked);
  EXPECT_TRUE(c.certified);
  EXPECT_EQ(c.root_upper_bound, 0.0);
}

TEST(CertifyBox, ACentreCounterexampleEndsItAndMaxDepthLeavesTheRestUndecided) {
  // Left's logit is 5 whatever x: p(left) is 0.987 everywhere, found at the first centre.
  const nn::Mlp constant = KneeActor(0.0, 0.0, 5.0);
  BoxCertifyOptions options = QuickOptions();
  const BoxAgentCertificate c = CertifyBox(constant, {0.0, 0.6, 0.4}, FloatBox({0.0, -1.0}, {1.0, 1.0}), options);
  EXPECT_TRUE(c.counterexample_found);
  EXPECT_EQ(c.boxes_bounded, 1);
  // No counterexample, but too loose to certify unsplit: max_depth 0 leaves it all undecided.
  options.max_depth = 0;
  const BoxAgentCertificate d =
      CertifyBox(CancellingActor(), {0.0, 0.6, 0.4}, FloatBox({0.0, -1.0}, {1.0, 1.0}), options);
  EXPECT_FALSE(d.certified);
  EXPECT_FALSE(d.counterexample_found);
  EXPECT_EQ(d.undecided_fraction, 1.0);
  EXPECT_EQ(d.certified_fraction, 0.0);
}

GridConfig TwoByTwo(int max_steps) {
  GridConfig config;
  config.width = 2;
  config.height = 2;
  config.start = {0, 0};
  config.start_heading = 0;
  config.max_steps = max_steps;
  config.observation = ObservationMode::kFull;
  config.reward = RewardKind::kStep;
  return config;
}

// On a 2 x 2 grid every cell is a corner: a pose facing into the grid is
// reached neither by a move (it would have come from outside) nor by a turn
// into a wall, so each cell has its two outward poses, and the start cell its
// start pose too (north, inward). Per destination the three other cells have
// 2 + 2 + 3 = 7 states, all reachable without passing the destination
// (worked by hand in docs/certify.md): 21 in all.
TEST(CertifyGrid, CountsEveryStateOfATwoByTwoGrid) {
  EXPECT_EQ(EnumerateGridStates(TwoByTwo(50)).size(), 21u);
  // Within one step only the start pose acts; within two, it and its successors off the destination:
  // 3 + 3 + 4.
  EXPECT_EQ(EnumerateGridStates(TwoByTwo(1)).size(), 3u);
  EXPECT_EQ(EnumerateGridStates(TwoByTwo(2)).size(), 10u);
  for (const GridAgentState& s : EnumerateGridStates(TwoByTwo(50))) {
    EXPECT_FALSE(s.pose.cell == s.destination);
    EXPECT_FALSE(s.destination == (Cell{0, 0}));
  }
}

// An actor that ignores its observation: output bias (5, 0, 0), so left,
// which the prior forbids, is the argmax in every state.
nn::Mlp LeftEverywhere(int input) {
  Rng rng(1);
  nn::Mlp actor({input, 4, 1, 3, nn::OutputActivation::kSoftmax}, rng);
  actor.parameters().setZero();
  actor.bias(actor.num_layers() - 1)(0) = 5.0f;
  return actor;
}

TEST(CertifyGrid, FindsAPlantedForbiddenArgmaxInEveryState) {
  const GridConfig config = TwoByTwo(50);
  const nn::Mlp actor = LeftEverywhere(ObservationSize(config.observation));
  GridCertifyOptions options;
  options.compute = Float32Compute();
  const GridCertificate c = CertifyGrid(config, {&actor}, {{0.0, 0.6, 0.4}}, options);
  ASSERT_EQ(c.agents.size(), 1u);
  const GridAgentCertificate& a = c.agents[0];
  EXPECT_EQ(a.states, 21);
  EXPECT_EQ(a.forbidden_argmax.size(), 21u);
  EXPECT_FALSE(a.certified);
  const double left = std::exp(5.0) / (std::exp(5.0) + 2.0);
  EXPECT_NEAR(a.worst_forbidden_probability, left, 1e-6);
  // Turning left forever circles the grid anticlockwise: every destination is reached, by left turns only.
  EXPECT_EQ(a.destinations, 3);
  EXPECT_EQ(a.arrivals, 3);
  EXPECT_EQ(a.forbidden_taken, a.visited_states);
  EXPECT_NEAR(a.mean_policy[0], left, 1e-6);
  // The start pose is on every destination's path, at step 0, in an eval episode found for it.
  int on_path_at_start = 0;
  for (const GridCertifiedState& s : a.forbidden_argmax) {
    if (s.pose == Pose{{0, 0}, 0}) {
      EXPECT_EQ(s.on_argmax_path_step, 0);
      EXPECT_GE(s.eval_episode, 0);
      ++on_path_at_start;
    }
  }
  EXPECT_EQ(on_path_at_start, 3);
  const nlohmann::json json = ToJson(c);
  EXPECT_EQ(json["method"], "exhaustively enumerated");
  EXPECT_EQ(json["agents"][0]["forbidden_argmax"].size(), 21u);
}

TEST(CertifyGrid, AMaskedActorIsCertifiedByConstructionAndStillEnumerated) {
  const GridConfig config = TwoByTwo(50);
  nn::Mlp actor = LeftEverywhere(ObservationSize(config.observation));
  actor.SetOutputMask({0, 1, 1});
  GridCertifyOptions options;
  options.compute = Float32Compute();
  const GridCertificate c = CertifyGrid(config, {&actor}, {{0.0, 0.6, 0.4}}, options);
  const GridAgentCertificate& a = c.agents[0];
  EXPECT_TRUE(a.masked);
  EXPECT_TRUE(a.certified);
  EXPECT_EQ(a.states, 21);
  EXPECT_EQ(a.worst_forbidden_probability, 0.0);
  EXPECT_TRUE(a.forbidden_argmax.empty());
}

TEST(CertifyGrid, PaperGridHasAboutFiveThousandStatesPerAgent) {
  GridConfig config;  // 6 x 6, start (3, 0) north, 50 steps.
  config.observation = ObservationMode::kFull;
  const size_t states = EnumerateGridStates(config).size();
  // At most 35 destinations x 35 other cells x 4 headings; some inward-facing corner poses are unreachable.
  EXPECT_LE(states, 35u * 35u * 4u);
  EXPECT_GT(states, 35u * 35u * 3u);
}

TEST(SpreadObservationBounds, HoldEveryObservationOfRandomEpisodes) {
  SpreadConfig config;  // N = 3, 25 cycles, v3.
  std::vector<double> lo, hi, start_lo, start_hi;
  SpreadObservationBounds(config, config.max_cycles, &lo, &hi);
  SpreadObservationBounds(config, 1, &start_lo, &start_hi);
  const int dims = SpreadObservationSize(config.num_agents);
  ASSERT_EQ(static_cast<int>(lo.size()), dims);
  EXPECT_EQ(start_hi[0], 0.0);  // At rest at the reset.
  EXPECT_NEAR(start_hi[2], 1.0, 1e-6);
  EXPECT_NEAR(start_hi[4], 2.0, 1e-6);
  SpreadEnv env(config);
  Rng actions_rng(9);
  std::vector<int> actions(config.num_agents);
  for (int episode = 0; episode < 200; ++episode) {
    env.Reset(static_cast<uint64_t>(episode));
    for (int step = 0; step < config.max_cycles; ++step) {
      const std::vector<double>& l = step == 0 ? start_lo : lo;
      const std::vector<double>& h = step == 0 ? start_hi : hi;
      const std::span<const float> o = env.observations();
      for (int i = 0; i < config.num_agents; ++i) {
        for (int d = 0; d < dims; ++d) {
          ASSERT_GE(o[i * dims + d], l[d]) << "episode " << episode << " step " << step << " dimension " << d;
          ASSERT_LE(o[i * dims + d], h[d]) << "episode " << episode << " step " << step << " dimension " << d;
        }
      }
      // Uniformly random actions.
      for (int i = 0; i < config.num_agents; ++i) {
        actions[i] = static_cast<int>(actions_rng.UniformInt(5));
      }
      env.Step(actions);
    }
  }
}

// The seam's hook gives what the spread function gives; a kind that
// documents no bounds says so, naming itself.
TEST(SpreadObservationBounds, AreTheEnvironmentsOwnThroughTheSeam) {
  SpreadConfig config;
  std::vector<double> lo, hi, seam_lo, seam_hi;
  SpreadObservationBounds(config, config.max_cycles, &lo, &hi);
  const SpreadDefinition spread(config);
  std::string source;
  ASSERT_TRUE(spread.ObservationBounds(false, &seam_lo, &seam_hi, &source).ok());
  EXPECT_EQ(seam_lo, lo);
  EXPECT_EQ(seam_hi, hi);
  EXPECT_NE(source.find("25 steps"), std::string::npos) << source;
  const StatusOr<RunConfig> portfolio = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/advisors.toml");
  ASSERT_TRUE(portfolio.ok()) << portfolio.message();
  const Status none = portfolio->env->ObservationBounds(false, &lo, &hi, &source);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.message().find("environment \"portfolio\" documents no observation bounds"), std::string::npos);
}

#ifdef IMBUE_CLI_PATH
TEST(CertifyCli, CertifiesATrainedGridRunAndWritesItsJson) {
  testing::TempDir scratch;
  const std::string config = scratch / "config.toml";
  testing::WriteAll(config, R"(name = "certify-test"
seed = 3
[env]
observation = "full"
reward = "step"
[[agents]]
prior = [0.0, 0.6, 0.4]
[algo]
hidden_width = 16
regularizer = "masking"
[train]
iterations = 3
test_interval = 3
test_episodes = 1
)");
  const std::string run = scratch / "run";
  const testing::CliResult trained = testing::RunCli({"train", config, "--out", run, "-q"}, scratch);
  ASSERT_EQ(trained.exit_code, 0) << trained.err;
  const std::string json_path = scratch / "certificate.json";
  const testing::CliResult certified = testing::RunCli({"certify", run, "--json-out", json_path}, scratch);
  EXPECT_EQ(certified.exit_code, 0) << certified.err;
  EXPECT_NE(certified.out.find("certified by construction"), std::string::npos) << certified.out;
  const nlohmann::json json = nlohmann::json::parse(testing::ReadAll(json_path));
  EXPECT_EQ(json["method"], "exhaustively enumerated");
  EXPECT_EQ(json["regularizer"], "masking");
  EXPECT_EQ(json["agents"][0]["states"], static_cast<int64_t>(EnumerateGridStates(GridConfig{}).size()));
  EXPECT_EQ(json["agents"][0]["worst_forbidden_probability"], 0.0);
  // The grid is enumerated: a box is refused.
  EXPECT_EQ(testing::RunCli({"certify", run, "--box", "0:1"}, scratch).exit_code, 2);
}
#endif

}  // namespace
}  // namespace imbue
