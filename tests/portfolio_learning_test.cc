// The portfolio presets characterize: a short run of each, evaluated on
// market paths training never drew, buys no class its customer forbids,
// whether the advisor acts by its most probable class or draws from its
// policy, and its mean policy sits near the customer's prior. The full
// budget over three seeds is docs/results-portfolio.md.

#include <gtest/gtest.h>

#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"
#include "imbue/train/run.h"
#include "test_util.h"

namespace imbue {
namespace {

void TrainAndCheck(const std::string& preset, int iterations) {
  testing::TempDir dir;
  StatusOr<RunConfig> config = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/" + preset,
                                             {{"train.iterations", std::to_string(iterations)},
                                              {"train.checkpoint_interval", "0"}});
  ASSERT_TRUE(config.ok()) << config.message();
  const StatusOr<TrainOutcome> trained = TrainToDirectory(*config, dir / "run");
  ASSERT_TRUE(trained.ok()) << trained.message();
  StatusOr<LoadedRun> run = LoadRunDirectory(dir / "run");
  ASSERT_TRUE(run.ok()) << run.message();
  int forbidding = 0;
  for (PolicyMode mode : {PolicyMode::kArgmax, PolicyMode::kSample}) {
    EvaluationOptions options;
    options.episodes = 200;
    options.policy = mode;
    const Characterization c = Characterize(*run->maddpg, *run->config.env, options);
    for (size_t i = 0; i < c.agents.size(); ++i) {
      const AgentCharacterization& agent = c.agents[i];
      EXPECT_EQ(agent.forbidden_actions, 0) << preset << " agent " << i << " " << PolicyModeName(mode);
      EXPECT_LT(agent.mean_forbidden_probability, 0.01) << preset << " agent " << i;
      EXPECT_LT(agent.mean_policy_tv, 0.1) << preset << " agent " << i;
      for (double p : agent.prior) forbidding += p == 0.0;
      // Every customer has the finance report beside the baselines.
      const nlohmann::json& strategies = agent.environment.at("finance").at("strategies");
      EXPECT_TRUE(strategies.contains("fixed_mix_at_prior"));
      EXPECT_EQ(strategies.at("advisor").at("episodes").get<int>(), 200);
    }
  }
  EXPECT_GT(forbidding, 0);  // The presets do forbid something.
}

TEST(PortfolioLearning, AdvisorsNeverBuyWhatTheirCustomersForbid) { TrainAndCheck("advisors.toml", 300); }
TEST(PortfolioLearning, TheHouseholdsAdvisorsNeverBuyWhatTheirPartnersForbid) { TrainAndCheck("household.toml", 300); }

}  // namespace
}  // namespace imbue
