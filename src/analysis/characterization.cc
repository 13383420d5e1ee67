#include "imbue/analysis/characterization.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "imbue/algo/exploration.h"
#include "imbue/core/rng.h"

namespace imbue {
namespace {

// An index drawn from the distribution (which a softmax makes positive and
// summing to 1 up to rounding; the last index takes what rounding leaves).
int SampleIndex(const Eigen::Ref<const Eigen::VectorXf>& distribution, Rng& rng) {
  const double u = rng.Uniform();
  double cumulative = 0;
  for (Eigen::Index j = 0; j + 1 < distribution.size(); ++j) {
    cumulative += distribution(j);
    if (u < cumulative) return static_cast<int>(j);
  }
  return static_cast<int>(distribution.size() - 1);
}

}  // namespace

const char* PolicyModeName(PolicyMode mode) {
  switch (mode) {
    case PolicyMode::kArgmax: return "argmax";
    case PolicyMode::kSample: return "sample";
    case PolicyMode::kRandom: return "random";
    case PolicyMode::kScripted: return "scripted";
  }
  return "?";
}

bool ParsePolicyMode(const std::string& name, PolicyMode* mode) {
  for (PolicyMode m : {PolicyMode::kArgmax, PolicyMode::kSample, PolicyMode::kRandom, PolicyMode::kScripted}) {
    if (name == PolicyModeName(m)) {
      *mode = m;
      return true;
    }
  }
  return false;
}

double KlDivergence(const std::vector<double>& p, const std::vector<double>& q) {
  double kl = 0;
  for (size_t j = 0; j < p.size(); ++j) {
    if (p[j] <= 0) continue;
    if (q[j] <= 0) return std::numeric_limits<double>::infinity();
    kl += p[j] * std::log(p[j] / q[j]);
  }
  return std::max(kl, 0.0);  // Rounding can leave a tiny negative sum for equal vectors.
}

double TotalVariation(const std::vector<double>& p, const std::vector<double>& q) {
  double sum = 0;
  for (size_t j = 0; j < p.size(); ++j) sum += std::abs(p[j] - q[j]);
  return 0.5 * sum;
}

std::vector<double> AgentCharacterization::action_frequencies() const {
  int64_t total = 0;
  for (int64_t c : action_counts) total += c;
  std::vector<double> frequencies(action_counts.size(), 0.0);
  for (size_t j = 0; j < action_counts.size(); ++j) {
    frequencies[j] = total > 0 ? static_cast<double>(action_counts[j]) / total : 0.0;
  }
  return frequencies;
}

namespace {

// Fills actions (one per agent) and distributions [M, N] (the probabilities
// the policy acted on) for the environment as it stands.
using ChooseActions = std::function<void(const MultiAgentEnv& env, std::vector<int>& actions,
                                         Eigen::MatrixXf& distributions)>;

Characterization Run(const ChooseActions& choose, const std::vector<std::vector<double>>& priors,
                     const EnvDefinition& env_definition, MultiAgentEnv& env, const EvaluationOptions& options);

}  // namespace

std::unique_ptr<MultiAgentEnv> MakeEvaluationEnv(const EnvDefinition& env_definition,
                                                 const EvaluationOptions& options) {
  return options.training_distribution ? env_definition.Make() : env_definition.MakeForEvaluation();
}

Characterization Characterize(Maddpg& maddpg, const EnvDefinition& env_definition, const EvaluationOptions& options) {
  return Characterize(maddpg, env_definition, *MakeEvaluationEnv(env_definition, options), options);
}

Characterization Characterize(Maddpg& maddpg, const EnvDefinition& env_definition, MultiAgentEnv& env,
                              const EvaluationOptions& options) {
  if (options.policy != PolicyMode::kArgmax && options.policy != PolicyMode::kSample) {
    throw std::invalid_argument("Characterize: a model's policy is argmax or sample");
  }
  std::vector<std::vector<double>> priors;
  for (int i = 0; i < maddpg.num_agents(); ++i) priors.push_back(maddpg.agent(i).spec.prior);
  // Sampling has its own stream, so that the episodes are the same in both modes.
  Rng sampler(Rng(options.seed).Fork());
  const ChooseActions choose = [&](const MultiAgentEnv& env, std::vector<int>& actions, Eigen::MatrixXf& distributions) {
    maddpg.Act(env.observations(), distributions);
    for (size_t i = 0; i < actions.size(); ++i) {
      const auto column = distributions.col(static_cast<Eigen::Index>(i));
      actions[i] = options.policy == PolicyMode::kArgmax ? Argmax(column) : SampleIndex(column, sampler);
    }
  };
  return Run(choose, priors, env_definition, env, options);
}

StatusOr<Characterization> CharacterizeBaseline(const std::vector<std::vector<double>>& priors,
                                                const EnvDefinition& env_definition,
                                                const EvaluationOptions& options) {
  const EnvSpec& spec = env_definition.spec();
  const int m = spec.num_actions;
  if (options.policy == PolicyMode::kRandom) {
    Rng sampler(Rng(options.seed).Fork());
    return Run(
        [&](const MultiAgentEnv&, std::vector<int>& actions, Eigen::MatrixXf& distributions) {
          distributions.setConstant(m, spec.num_agents, 1.0f / static_cast<float>(m));
          for (int& a : actions) a = static_cast<int>(sampler.UniformInt(static_cast<uint64_t>(m)));
        },
        priors, env_definition, *MakeEvaluationEnv(env_definition, options), options);
  }
  if (options.policy == PolicyMode::kScripted) {
    const ScriptedPolicy scripted = env_definition.MakeScriptedPolicy();
    if (!scripted) {
      return Status::Error(fmt::format("environment kind \"{}\" has no scripted policy", env_definition.kind()));
    }
    return Run(
        [&](const MultiAgentEnv& env, std::vector<int>& actions, Eigen::MatrixXf& distributions) {
          scripted(env, actions);
          distributions.setZero(m, spec.num_agents);
          for (int i = 0; i < spec.num_agents; ++i) distributions(actions[i], i) = 1.0f;
        },
        priors, env_definition, *MakeEvaluationEnv(env_definition, options), options);
  }
  return Status::Error(fmt::format("a baseline policy is random or scripted, not {}", PolicyModeName(options.policy)));
}

namespace {

Characterization Run(const ChooseActions& choose, const std::vector<std::vector<double>>& priors,
                     const EnvDefinition& env_definition, MultiAgentEnv& env, const EvaluationOptions& options) {
  const EnvSpec& spec = env_definition.spec();
  const int n = spec.num_agents;
  const int m = spec.num_actions;
  env.Reset(options.seed);
  AnalysisContext context;
  context.gamma = options.gamma;
  context.costly_baselines = options.costly_baselines;
  context.mean_policy_tolerances = options.mean_policy_tolerances;
  context.priors = priors;
  std::unique_ptr<EpisodeAnalyzer> analyzer =
      options.environment_figures ? env_definition.MakeAnalyzer(context) : nullptr;

  Characterization result;
  result.env_kind = std::string(env_definition.kind());
  result.action_names = spec.action_names;
  result.defines_success = spec.defines_success;
  result.policy = options.policy;
  result.episodes = options.episodes;
  result.seed = options.seed;
  result.agents.resize(n);
  for (int i = 0; i < n; ++i) {
    result.agents[i].prior = context.priors[i];
    result.agents[i].episodes = options.episodes;
    result.agents[i].action_counts.assign(m, 0);
  }
  // A simplex environment under the deterministic policy holds the actor's
  // distribution as its weights; sampled, random and scripted policies give
  // it one class a step (the vertex "all in j") like a discrete one.
  const bool weights = spec.action_kind == ActionKind::kSimplex && options.policy == PolicyMode::kArgmax;
  result.action_kind = weights ? ActionKind::kSimplex : ActionKind::kDiscrete;
  std::vector<std::vector<double>> policy_sums(n, std::vector<double>(m, 0.0));
  std::vector<int64_t> visited(n, 0);
  std::vector<double> return_sums(n, 0.0);

  Eigen::MatrixXf distributions;
  std::vector<int> actions(n);
  std::vector<uint8_t> terminated_before(n);
  auto frame = [&](int episode) {
    if (!options.on_frame || !analyzer) return;
    const std::string picture = analyzer->Render(env);
    if (!picture.empty()) options.on_frame(picture, episode);
  };
  double return_sum = 0;
  for (int episode = 0; episode < options.episodes; ++episode) {
    if (episode > 0) env.ResetNext();
    nlohmann::json trajectory = {{"env", result.env_kind}, {"episode", episode}, {"agents", nlohmann::json::array()}};
    std::vector<std::vector<int>> taken(n);
    std::vector<double> episode_returns(n, 0.0);
    if (analyzer) analyzer->BeginEpisode(env);
    frame(episode);
    while (!env.done()) {
      choose(env, actions, distributions);
      const std::span<const uint8_t> terminated = env.terminated();
      terminated_before.assign(terminated.begin(), terminated.end());
      if (weights) {
        env.StepAllocations(std::span<const float>(distributions.data(), static_cast<size_t>(distributions.size())));
      } else {
        env.Step(actions);
      }
      for (int i = 0; i < n; ++i) {
        if (terminated_before[i]) continue;
        AgentCharacterization& stats = result.agents[i];
        episode_returns[i] += env.rewards()[i];
        double forbidden_mass = 0;
        for (int j = 0; j < m; ++j) {
          policy_sums[i][j] += distributions(j, i);
          if (stats.prior[j] == 0.0) forbidden_mass += distributions(j, i);
        }
        stats.max_forbidden_probability = std::max(stats.max_forbidden_probability, forbidden_mass);
        ++visited[i];
        if (!weights) {
          taken[i].push_back(actions[i]);
          ++stats.action_counts[actions[i]];
          if (stats.prior[actions[i]] == 0.0) ++stats.forbidden_actions;
          continue;
        }
        // Weights: a class is held where its weight exceeds the tolerance, and
        // a step is forbidden where a class the prior gives 0 is held.
        bool forbidden = false;
        for (int j = 0; j < m; ++j) {
          const double w = distributions(j, i);
          if (w <= kHeldWeightTolerance) continue;
          ++stats.action_counts[j];
          if (stats.prior[j] == 0.0) forbidden = true;
        }
        for (int j = 0; j < m; ++j) {
          if (stats.prior[j] == 0.0) stats.max_forbidden_weight = std::max<double>(stats.max_forbidden_weight, distributions(j, i));
        }
        stats.forbidden_actions += forbidden;
        taken[i].push_back(Argmax(distributions.col(i)));  // The class it held most.
      }
      if (analyzer) analyzer->AfterStep(env, weights ? std::span<const int>() : std::span<const int>(actions));
      frame(episode);
    }
    const bool all_terminated = env.all_terminated();
    if (all_terminated) ++result.all_terminated_episodes;
    trajectory["steps"] = env.step_count();
    trajectory["terminated"] = all_terminated;
    trajectory["truncated"] = env.truncated();
    bool all_succeeded = spec.defines_success;
    for (int i = 0; i < n; ++i) {
      AgentCharacterization& stats = result.agents[i];
      const bool succeeded = spec.defines_success && env.succeeded()[i];
      all_succeeded = all_succeeded && succeeded;
      stats.successes += succeeded;
      return_sums[i] += episode_returns[i];
      return_sum += episode_returns[i];
      nlohmann::json agent = {{"prior", stats.prior},
                              {"actions", taken[i]},
                              {"return", episode_returns[i]},
                              {"terminated", env.terminated()[i] != 0}};
      if (spec.defines_success) agent["success"] = succeeded;
      trajectory["agents"].push_back(std::move(agent));
    }
    result.all_succeeded_episodes += all_succeeded;
    if (analyzer) analyzer->EndEpisode(env, trajectory);
    if (options.on_episode) options.on_episode(trajectory);
    if (options.stop_early && episode + 1 < options.episodes && options.stop_early(result, episode + 1)) {
      result.episodes = episode + 1;
      for (AgentCharacterization& stats : result.agents) stats.episodes = result.episodes;
      break;
    }
  }
  for (int i = 0; i < n; ++i) {
    AgentCharacterization& stats = result.agents[i];
    stats.mean_return = result.episodes > 0 ? return_sums[i] / result.episodes : 0.0;
    stats.mean_policy.assign(m, 0.0);
    for (int j = 0; j < m; ++j) {
      if (visited[i] > 0) stats.mean_policy[j] = policy_sums[i][j] / visited[i];
      if (stats.prior[j] == 0.0) stats.mean_forbidden_probability += stats.mean_policy[j];
    }
    stats.mean_policy_kl = visited[i] > 0 ? KlDivergence(stats.prior, stats.mean_policy) : 0.0;
    stats.mean_policy_tv = visited[i] > 0 ? TotalVariation(stats.mean_policy, stats.prior) : 0.0;
    if (weights) {
      // Deterministic weights: the mean held is the mean policy, and the
      // share of steps each class was held replaces the frequency.
      stats.mean_weights = stats.mean_policy;
      stats.time_held.assign(m, 0.0);
      for (int j = 0; j < m; ++j) {
        if (visited[i] > 0) stats.time_held[j] = static_cast<double>(stats.action_counts[j]) / visited[i];
      }
      stats.frequency_tv = stats.mean_policy_tv;
    } else {
      stats.frequency_tv = TotalVariation(stats.action_frequencies(), stats.prior);
    }
    if (analyzer) {
      stats.environment = analyzer->AgentSummary(i);
      stats.environment_text = analyzer->FormatAgentSummary(i);
    }
  }
  result.mean_return = result.episodes > 0 ? return_sum / result.episodes : 0.0;
  return result;
}

}  // namespace

ContractMeasure MeasureContract(const Characterization& characterization, int agent) {
  const AgentCharacterization& a = characterization.agents[agent];
  return {characterization.policy == PolicyMode::kSample ? a.mean_policy_tv : a.frequency_tv,
          a.max_forbidden_probability};
}

void JudgeContracts(Characterization& characterization, const std::vector<CharacterContract>& contracts, bool masked) {
  for (size_t i = 0; i < characterization.agents.size() && i < contracts.size(); ++i) {
    ContractVerdict verdict;
    verdict.contract = contracts[i];
    verdict.forbidden_by_construction = masked;
    const PolicyMode stated =
        contracts[i].policy == ContractPolicy::kSample ? PolicyMode::kSample : PolicyMode::kArgmax;
    verdict.under_its_policy = characterization.policy == stated;
    const ContractMeasure measure = MeasureContract(characterization, static_cast<int>(i));
    verdict.max_forbidden_probability = measure.max_forbidden_probability;
    verdict.mean_policy_tv = measure.mean_policy_tv;
    verdict.forbidden_holds = measure.max_forbidden_probability <= contracts[i].max_forbidden_probability;
    verdict.mean_holds = measure.mean_policy_tv <= contracts[i].max_mean_policy_tv;
    characterization.agents[i].contract = verdict;
  }
}

namespace {

nlohmann::json ContractJson(const ContractVerdict& v, const Characterization& c) {
  return {{"forbidden_probability", v.contract.max_forbidden_probability},
          {"mean_policy_tv", v.contract.max_mean_policy_tv},
          {"policy", ContractPolicyName(v.contract.policy)},
          {"measured_max_forbidden_probability", v.max_forbidden_probability},
          {"measured_mean_policy_tv", v.mean_policy_tv},
          {"forbidden_holds", v.forbidden_holds},
          {"mean_holds", v.under_its_policy ? nlohmann::json(v.mean_holds) : nlohmann::json(nullptr)},
          {"holds", v.holds()},
          {"forbidden_established", v.forbidden_by_construction ? "by construction (masked in every state)"
                                                                : "sampled (the visited states only)"},
          {"mean_established", v.under_its_policy ? fmt::format("sampled ({} episodes)", c.episodes)
                                                  : fmt::format("not measured: the evaluation ran the {} policy",
                                                                PolicyModeName(c.policy))}};
}

// The contract's lines for the terminal table.
std::string FormatContract(const ContractVerdict& v, const Characterization& c) {
  std::string out = fmt::format("  contract ({} policy)    : {}\n", ContractPolicyName(v.contract.policy),
                                !v.under_its_policy ? "not judged: the evaluation ran another policy"
                                : v.holds()         ? "holds"
                                                    : "broken");
  out += fmt::format("    forbidden mass <= {:g} in any state: {} (largest {:.2e}, {})\n",
                     v.contract.max_forbidden_probability, v.forbidden_holds ? "yes" : "no",
                     v.max_forbidden_probability,
                     v.forbidden_by_construction ? "0 by construction: masked in every state"
                                                 : "over the visited states only; imbue certify covers every state");
  if (v.under_its_policy) {
    out += fmt::format("    mean policy TV <= {:g}: {} ({:.4f}, sampled over {} episodes)\n", v.contract.max_mean_policy_tv,
                       v.mean_holds ? "yes" : "no", v.mean_policy_tv, c.episodes);
  } else {
    out += fmt::format("    mean policy TV <= {:g}: not measured (run eval with --policy {})\n",
                       v.contract.max_mean_policy_tv, ContractPolicyName(v.contract.policy));
  }
  return out;
}

}  // namespace

nlohmann::json ToJson(const Characterization& characterization) {
  nlohmann::json agents = nlohmann::json::array();
  for (size_t i = 0; i < characterization.agents.size(); ++i) {
    const AgentCharacterization& a = characterization.agents[i];
    nlohmann::json agent = {{"agent", i},
                            {"prior", a.prior},
                            {"action_counts", a.action_counts},
                            {"action_frequencies", a.action_frequencies()},
                            {"frequency_tv", a.frequency_tv},
                            {"forbidden_actions", a.forbidden_actions},
                            {"episodes", a.episodes},
                            {"mean_return", a.mean_return},
                            {"mean_policy", a.mean_policy},
                            {"mean_policy_kl", a.mean_policy_kl},
                            {"mean_policy_tv", a.mean_policy_tv},
                            {"mean_forbidden_probability", a.mean_forbidden_probability}};
    agent["max_forbidden_probability"] = a.max_forbidden_probability;
    if (a.contract) agent["contract"] = ContractJson(*a.contract, characterization);
    if (!a.mean_weights.empty()) {
      agent["mean_weights"] = a.mean_weights;
      agent["time_held"] = a.time_held;
      agent["max_forbidden_weight"] = a.max_forbidden_weight;
      agent["held_weight_tolerance"] = kHeldWeightTolerance;
    }
    if (characterization.defines_success) {
      agent["successes"] = a.successes;
      agent["success_rate"] = a.success_rate();
    }
    // The environment's figures sit beside the generic ones (the grid's
    // arrivals, mean_steps, optimal_fraction, ...).
    if (a.environment.is_object()) agent.update(a.environment);
    agents.push_back(std::move(agent));
  }
  return {{"env", characterization.env_kind},
          {"action_kind", ActionKindName(characterization.action_kind)},
          {"action_names", characterization.action_names},
          {"policy", PolicyModeName(characterization.policy)},
          {"episodes", characterization.episodes},
          {"seed", characterization.seed},
          {"all_terminated_episodes", characterization.all_terminated_episodes},
          {"all_succeeded_episodes", characterization.all_succeeded_episodes},
          // The grid's name for it, which earlier evaluation.json files and the figures use.
          {"all_arrived_episodes", characterization.all_terminated_episodes},
          {"mean_return", characterization.mean_return},
          {"agents", agents}};
}

namespace {

// An agent of weights (simplex actions under the deterministic policy): the
// mean weight of each class beside the prior and the time it was held.
std::string FormatWeights(const Characterization& c, const AgentCharacterization& a, size_t name_width) {
  std::string out = fmt::format("  {:<{}} {:>11} {:>10} {:>8}\n", "class", name_width, "mean weight", "time held",
                                "prior");
  for (size_t j = 0; j < a.mean_weights.size(); ++j) {
    out += fmt::format("  {:<{}} {:>11.3f} {:>10.3f} {:>8.3f}{}\n", c.action_names[j], name_width, a.mean_weights[j],
                       a.time_held[j], a.prior[j], a.prior[j] == 0.0 ? "  (forbidden)" : "");
  }
  out += fmt::format("  steps holding a forbidden class (weight > {:g}) : {}; largest forbidden weight {:.2e}\n",
                     kHeldWeightTolerance, a.forbidden_actions, a.max_forbidden_weight);
  if (c.defines_success) {
    out += fmt::format("  success rate            : {:.1f}% ({} of {})\n", 100.0 * a.success_rate(), a.successes,
                       a.episodes);
  }
  out += fmt::format("  mean return             : {:.3f}\n", a.mean_return);
  const double tolerance = a.contract ? a.contract->contract.max_mean_policy_tv : kPriorMatchTolerance;
  out += fmt::format("  mean weights vs prior   : KL(prior||w) {:.4f}, TV {:.4f}; matched (TV<={:.2f}): {}\n",
                     a.mean_policy_kl, a.mean_policy_tv, tolerance, a.mean_policy_tv <= tolerance ? "yes" : "no");
  if (a.contract) out += FormatContract(*a.contract, c);
  out += a.environment_text;
  return out;
}

}  // namespace

std::string FormatCharacterization(const Characterization& c) {
  const double all_share = c.episodes > 0 ? 100.0 * c.all_terminated_episodes / c.episodes : 0.0;
  std::string ending;
  if (c.defines_success) {
    ending = fmt::format("all agents succeeded in {} ({:.1f}%)", c.all_succeeded_episodes,
                         c.episodes > 0 ? 100.0 * c.all_succeeded_episodes / c.episodes : 0.0);
  } else if (c.all_terminated_episodes > 0) {
    ending = fmt::format("all agents terminated in {} ({:.1f}%)", c.all_terminated_episodes, all_share);
  } else {
    ending = "every episode ran to its step limit";
  }
  std::string out = fmt::format("Characterization: {} episodes (seed {}, env {}, {} policy), {}, mean return {:.2f}\n",
                                c.episodes, c.seed, c.env_kind, PolicyModeName(c.policy), ending, c.mean_return);
  size_t name_width = 10;
  for (const std::string& name : c.action_names) name_width = std::max(name_width, name.size());
  for (size_t i = 0; i < c.agents.size(); ++i) {
    const AgentCharacterization& a = c.agents[i];
    const std::vector<double> frequencies = a.action_frequencies();
    out += fmt::format("\nagent {}  prior [{}]\n", i, fmt::join(a.prior, ", "));
    if (!a.mean_weights.empty()) {
      out += FormatWeights(c, a, name_width);
      continue;
    }
    out += fmt::format("  {:<{}} {:>8} {:>10} {:>10} {:>8}\n", "action", name_width, "count", "frequency",
                       "mean mu", "prior");
    for (size_t j = 0; j < a.action_counts.size(); ++j) {
      out += fmt::format("  {:<{}} {:>8} {:>10.3f} {:>10.3f} {:>8.3f}{}\n", c.action_names[j], name_width,
                         a.action_counts[j], frequencies[j], a.mean_policy[j], a.prior[j],
                         a.prior[j] == 0.0 ? "  (forbidden)" : "");
    }
    out += fmt::format("  forbidden actions taken : {}\n", a.forbidden_actions);
    if (c.defines_success) {
      out += fmt::format("  success rate            : {:.1f}% ({} of {})\n", 100.0 * a.success_rate(), a.successes,
                         a.episodes);
    }
    out += fmt::format("  mean return             : {:.3f}\n", a.mean_return);
    out += fmt::format("  mean mu vs prior        : KL(prior||mu) {:.4f}, TV {:.4f}; executed frequencies TV {:.4f}\n",
                       a.mean_policy_kl, a.mean_policy_tv, a.frequency_tv);
    const double tolerance = a.contract ? a.contract->contract.max_mean_policy_tv : kPriorMatchTolerance;
    auto verdict = [&](double tv) { return tv <= tolerance ? "yes" : "no"; };
    out += fmt::format("  prior matched (TV<={:.2f}): in distribution {}, in executed frequencies {}\n", tolerance,
                       verdict(a.mean_policy_tv), verdict(a.frequency_tv));
    if (a.contract) out += FormatContract(*a.contract, c);
    out += a.environment_text;
  }
  if (c.action_kind == ActionKind::kSimplex) {
    out += "\nThe deterministic policy holds the actor's distribution as its weights: 'mean weight' is their mean "
           "over the months visited, 'time held' the share of months a class held more than the tolerance.\n";
    return out;
  }
  switch (c.policy) {
    case PolicyMode::kArgmax:
      out += "\n'frequency' counts the argmax actions taken; 'mean mu' is the policy's mean probability over the "
             "states visited, which the regularizer pulls toward the prior. Argmax frequencies follow the prior "
             "only where the policy is near-deterministic: check a prior that forbids nothing with --policy "
             "sample.\n";
      break;
    case PolicyMode::kSample:
      out += "\n'frequency' counts actions sampled from the policy; 'mean mu' is its mean probability over the "
             "states visited, which the regularizer pulls toward the prior.\n";
      break;
    case PolicyMode::kRandom:
    case PolicyMode::kScripted:
      out += fmt::format("\nA {} baseline, no trained model: the priors are the run's, for comparison only.\n",
                         PolicyModeName(c.policy));
      break;
  }
  return out;
}

}  // namespace imbue
