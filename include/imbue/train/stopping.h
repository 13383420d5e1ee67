#pragma once
// The stopping rule (train.stop_when = "characterized"): a run ends once its
// agents behave as their priors say, not after a fixed budget.
//
// Every train.stop_interval iterations (and at the budget's last), the
// deterministic policy (argmax, no noise) runs the same train.stop_episodes
// episodes, reseeded each time from the run's `stop` stream, which nothing
// else draws from. They come from the training distribution's environment
// (EnvDefinition::Make), never from the evaluation environment, so that
// `imbue eval`'s episodes stay unseen. The check owns its environment and
// generator and only reads the networks: a run with the rule on computes the
// same bits as the run without it, up to the iteration it stops at.
//
// A check passes when, for every agent: at most stop_max_forbidden actions
// its prior forbids; where the environment defines success, a success rate of
// at least stop_min_success; where the environment's analyzer reports an
// optimal_fraction (the grid: episodes on the constrained shortest path), at
// least stop_min_optimal; and where stop_max_policy_tv is set, a mean policy
// within that total-variation distance of the prior. The run stops after
// stop_patience consecutive passing checks.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "imbue/algo/maddpg.h"
#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"

namespace imbue {

struct StopCheckAgent {
  int64_t forbidden_actions = 0;
  double success_rate = -1;      // Negative where the environment defines no success.
  double optimal_fraction = -1;  // Negative where the analyzer reports none.
  double mean_policy_tv = 0;
};

struct StopCheck {
  int64_t iteration = 0;
  bool passed = false;
  // Episodes run: fewer than train.stop_episodes when a failure was certain
  // before the last (a forbidden action beyond the limit, or more failed
  // episodes than the success rate allows), which is what keeps the checks of
  // an agent still learning cheap.
  int episodes = 0;
  std::string failure;  // The first criterion that failed ("agent 0 success rate 0.870 < 1"); empty if passed.
  std::vector<StopCheckAgent> agents;
  double seconds = 0;
};

// The seed of the check's episodes: a fork of the run's seed after the
// streams RunSeeds draws, so that it leaves every one of them as it was.
uint64_t StopCheckSeed(uint64_t run_seed);

// Whether iteration (1-based) is one the rule checks at.
bool IsStopCheckIteration(const RunConfig& config, int64_t iteration);

// The checks of one run. Its environment is made at the first check
// (EnvDefinition::Make, which for a Python environment runs the user's
// factory) and reseeded at every one, so that each runs the episodes a fresh
// environment would: a run makes one, however many checks it has.
// Not copyable: the early-end test the options hold reads this object.
class StopChecker {
 public:
  // config must outlive the checker.
  explicit StopChecker(const RunConfig& config);
  StopChecker(const StopChecker&) = delete;
  StopChecker& operator=(const StopChecker&) = delete;

  // Runs the check on maddpg's current networks (which it only reads).
  StopCheck Run(Maddpg& maddpg, int64_t iteration);

 private:
  // The rule's verdict on what the check measured.
  StopCheck Judge(const Characterization& measured, int64_t iteration) const;

  const RunConfig& config_;
  const bool defines_success_;
  const int required_successes_;
  EvaluationOptions options_;
  std::unique_ptr<MultiAgentEnv> env_;  // Made at the first check.
};

// One check on a checker of its own: what a run's check at this iteration
// decides, at the price of a new environment.
StopCheck RunStopCheck(Maddpg& maddpg, const RunConfig& config, int64_t iteration);

nlohmann::json ToJson(const StopCheck& check);
// A few words for the progress line: "check @640 pass (2/2)", "check @630 fail: agent 0 success rate 0.96 < 1".
std::string BriefStopCheck(const StopCheck& check, int64_t passing, int patience);

}  // namespace imbue
