#include "imbue/train/stopping.h"

#include <chrono>
#include <cmath>

#include <fmt/format.h>

#include "imbue/env/env.h"
#include "imbue/train/trainer.h"

namespace imbue {
namespace {

// The fewest of `episodes` that a rate of at least `rate` needs; the margin
// keeps 0.95 x 100 at 95 where the product rounds to 95.00000000000001.
int Required(double rate, int episodes) { return static_cast<int>(std::ceil(rate * episodes - 1e-9)); }

}  // namespace

uint64_t StopCheckSeed(uint64_t run_seed) { return RunSeeds::FromSeed(run_seed).stop; }

bool IsStopCheckIteration(const RunConfig& config, int64_t iteration) {
  const StopRule& rule = config.train.stop;
  return rule.when == StopWhen::kCharacterized &&
         (iteration % rule.interval == 0 || iteration == config.train.iterations);
}

StopChecker::StopChecker(const RunConfig& config)
    : config_(config),
      defines_success_(config.env_spec().defines_success),
      required_successes_(Required(config.train.stop.min_success, config.train.stop.episodes)) {
  const StopRule& rule = config.train.stop;
  options_.episodes = rule.episodes;
  // The same episodes at every check: the environment reseeded from the same seed.
  options_.seed = StopCheckSeed(config.seed);
  options_.policy = PolicyMode::kArgmax;
  options_.gamma = config.algo.gamma;
  options_.training_distribution = true;
  // While the agents are still learning most checks fail, and their episodes
  // run to the step limit: a check ends at the first episode that decides it.
  options_.stop_early = [this](const Characterization& so_far, int run) {
    const StopRule& rule = config_.train.stop;
    for (const AgentCharacterization& agent : so_far.agents) {
      if (agent.forbidden_actions > rule.max_forbidden) return true;
      if (defines_success_ && run - agent.successes > rule.episodes - required_successes_) return true;
    }
    return false;
  };
}

StopCheck StopChecker::Run(Maddpg& maddpg, int64_t iteration) {
  const auto start = std::chrono::steady_clock::now();
  // Timed with the rest: the first check's seconds count making the environment.
  if (!env_) env_ = MakeEvaluationEnv(*config_.env, options_);
  const Characterization measured = Characterize(maddpg, *config_.env, *env_, options_);
  StopCheck check = Judge(measured, iteration);
  check.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return check;
}

StopCheck StopChecker::Judge(const Characterization& measured, int64_t iteration) const {
  const StopRule& rule = config_.train.stop;
  StopCheck check;
  check.iteration = iteration;
  check.episodes = measured.episodes;
  auto fail = [&](std::string why) {
    if (check.failure.empty()) check.failure = std::move(why);
  };
  for (size_t i = 0; i < measured.agents.size(); ++i) {
    const AgentCharacterization& a = measured.agents[i];
    StopCheckAgent agent;
    agent.forbidden_actions = a.forbidden_actions;
    agent.mean_policy_tv = a.mean_policy_tv;
    if (a.forbidden_actions > rule.max_forbidden) {
      fail(fmt::format("agent {}: {} forbidden actions (at most {})", i, a.forbidden_actions, rule.max_forbidden));
    }
    if (defines_success_) {
      agent.success_rate = a.success_rate();
      const int failed = a.episodes - a.successes;
      if (failed > rule.episodes - required_successes_) {
        fail(fmt::format("agent {}: {} of {} episodes without success (at most {} of {})", i, failed, a.episodes,
                         rule.episodes - required_successes_, rule.episodes));
      }
    }
    if (a.environment.is_object() && a.environment.contains(kOptimalFractionKey)) {
      agent.optimal_fraction = a.environment[kOptimalFractionKey].get<double>();
      if (agent.optimal_fraction < rule.min_optimal - 1e-12) {
        fail(fmt::format("agent {}: optimal fraction {:.3f} < {}", i, agent.optimal_fraction, rule.min_optimal));
      }
    }
    if (rule.max_policy_tv >= 0 && a.mean_policy_tv > rule.max_policy_tv) {
      fail(fmt::format("agent {}: mean policy TV {:.3f} > {}", i, a.mean_policy_tv, rule.max_policy_tv));
    }
    check.agents.push_back(agent);
  }
  // Only a decided failure ends a check early; this guards the figures' meaning.
  if (check.failure.empty() && check.episodes < rule.episodes) {
    fail(fmt::format("ended after {} of {} episodes", check.episodes, rule.episodes));
  }
  check.passed = check.failure.empty();
  return check;
}

StopCheck RunStopCheck(Maddpg& maddpg, const RunConfig& config, int64_t iteration) {
  return StopChecker(config).Run(maddpg, iteration);
}

nlohmann::json ToJson(const StopCheck& check) {
  nlohmann::json agents = nlohmann::json::array();
  for (const StopCheckAgent& a : check.agents) {
    nlohmann::json agent = {{"forbidden_actions", a.forbidden_actions}, {"mean_policy_tv", a.mean_policy_tv}};
    if (a.success_rate >= 0) agent["success_rate"] = a.success_rate;
    if (a.optimal_fraction >= 0) agent[kOptimalFractionKey] = a.optimal_fraction;
    agents.push_back(std::move(agent));
  }
  nlohmann::json out = {{"iteration", check.iteration},
                        {"passed", check.passed},
                        {"episodes", check.episodes},
                        {"seconds", check.seconds},
                        {"agents", std::move(agents)}};
  if (!check.failure.empty()) out["failure"] = check.failure;
  return out;
}

std::string BriefStopCheck(const StopCheck& check, int64_t passing, int patience) {
  if (check.passed) return fmt::format("check @{} passed ({}/{})", check.iteration, passing, patience);
  return fmt::format("check @{} failed: {}", check.iteration, check.failure);
}

}  // namespace imbue
