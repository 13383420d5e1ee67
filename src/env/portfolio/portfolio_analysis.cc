// The portfolio environment's evaluation hooks: the finance report a
// customer would ask for, for the advisor and, on the very same market paths
// and bills, for every baseline it must be judged against.
//
// The baselines are simulated here, beside the episode, from what the
// environment shows after every month (the classes' returns, inflation, the
// bills paid): the market and the bills do not depend on what anyone holds,
// so each baseline meets exactly the path the advisor met, under the same
// accounting (env/portfolio/accounting.h: fee, costs, debt). The advisor's
// difference to each is given with a paired bootstrap interval over paths.

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>

#include <fmt/format.h>

#include "imbue/core/rng.h"
#include "imbue/env/portfolio/baselines.h"
#include "imbue/env/portfolio/optimum.h"
#include "imbue/env/portfolio/portfolio_config.h"

namespace imbue {
namespace {

// How a strategy sets a month's targets.
enum class Rule {
  kAdvisor,       // The trained advisors (the environment's own portfolio).
  kFixed,         // The same weights every month.
  kPriorSampler,  // Zero skill: each month, each advisor's class drawn from its prior, all in it.
  kGlide,         // From `weights` at the start to `end_weights` at the horizon, linearly.
  kOptimum,       // The constrained optimum's mix for the month, real wealth and filtered regime.
};

struct Strategy {
  std::string key;    // In the JSON report.
  std::string label;  // In the terminal table.
  Rule rule = Rule::kFixed;
  bool within_character = true;  // Holds only classes the customer's prior allows.
  std::vector<double> weights;
  std::vector<double> end_weights;
  std::shared_ptr<const OptimumSolution> optimum;  // kOptimum only.
};

// One strategy's figures over one path.
struct PathFigures {
  double objective = 0;          // The customer's objective of real terminal net worth.
  double terminal_real = 0;      // Real terminal net worth.
  double annualized_return = 0;  // Time-weighted, nominal.
  double annualized_volatility = 0;
  double max_drawdown = 0;
  double turnover = 0;   // Mean monthly.
  double costs = 0;      // Transaction costs, real.
  double fees = 0;       // Advisory fees, real.
  double interest = 0;   // On debt, real.
  int debt_months = 0;   // Months ending in debt.
};

// A strategy's running path.
struct Track {
  std::vector<double> holdings;  // Baselines only: the advisor's are the environment's.
  double debt = 0;
  double log_growth = 0, growth_sum = 0, growth_square_sum = 0;
  double index = 1, peak = 1, max_drawdown = 0;
  double turnover = 0, costs = 0, fees = 0, interest = 0;
  int debt_months = 0;
  std::vector<float> wealth;  // Real net worth, month 0..T.
  double stress_probability = 0;  // kOptimum: the filter's, of last month's regime.

  void Begin(std::span<const double> start, double initial) {
    holdings.assign(start.begin(), start.end());
    debt = 0;
    log_growth = growth_sum = growth_square_sum = 0;
    index = peak = 1;
    max_drawdown = turnover = costs = fees = interest = 0;
    debt_months = 0;
    wealth.assign(1, static_cast<float>(initial));
  }
  void Record(const MonthOutcome& outcome, double price_index) {
    const double r = outcome.growth - 1.0;
    log_growth += std::log(std::max(outcome.growth, 1e-300));
    growth_sum += r;
    growth_square_sum += r * r;
    index *= outcome.growth;
    peak = std::max(peak, index);
    max_drawdown = std::max(max_drawdown, 1.0 - index / peak);
    turnover += outcome.turnover;
    costs += outcome.costs / price_index;
    fees += outcome.fee / price_index;
    interest += outcome.interest / price_index;
    debt_months += outcome.debt > 0;
    wealth.push_back(static_cast<float>(outcome.wealth_after / price_index));
  }
  PathFigures Finish(const Objective& objective, double goal, double terminal_real) const {
    PathFigures f;
    const double months = static_cast<double>(wealth.size() - 1);
    f.terminal_real = terminal_real;
    f.objective = objective(terminal_real / goal);
    if (months > 0) {
      f.annualized_return = std::exp(log_growth * 12.0 / months) - 1.0;
      const double mean = growth_sum / months;
      const double variance = months > 1 ? (growth_square_sum - months * mean * mean) / (months - 1) : 0.0;
      f.annualized_volatility = std::sqrt(std::max(variance, 0.0) * 12.0);
      f.turnover = turnover / months;
    }
    f.max_drawdown = max_drawdown;
    f.costs = costs;
    f.fees = fees;
    f.interest = interest;
    f.debt_months = debt_months;
    return f;
  }
};

double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  // Linear interpolation between closest ranks (numpy's default).
  const double position = q * static_cast<double>(values.size() - 1);
  const size_t below = static_cast<size_t>(std::floor(position));
  const size_t above = std::min(below + 1, values.size() - 1);
  return values[below] + (position - static_cast<double>(below)) * (values[above] - values[below]);
}

constexpr double kFanPercentiles[] = {0.05, 0.25, 0.5, 0.75, 0.95};
constexpr int kBootstrapResamples = 2000;
constexpr uint64_t kBootstrapSeed = 0x5eed;

// The optimum over the mixes of the prior's classes, inferring the regime
// (env/portfolio/optimum.h), as a strategy: its policy is run on the
// evaluation's paths, where the solve's model only estimates its value. 64
// draws a month instead of the default 256: within 0.2% of its certainty
// equivalent at a quarter of the time.
Strategy OptimumStrategy(const PortfolioConfig& config, int portfolio, const std::vector<double>& prior) {
  OptimumSettings settings;
  settings.draws = 64;
  settings.max_seconds = 900;
  StatusOr<OptimumSolution> solved = SolveOptimum(config, portfolio, prior, settings, /*clairvoyant=*/false);
  if (!solved.ok()) throw std::runtime_error("the constrained optimum: " + solved.status().message());
  Strategy strategy{"optimum_policy", "optimum's policy (allowed)", Rule::kOptimum, true};
  strategy.optimum = std::make_shared<const OptimumSolution>(std::move(*solved));
  return strategy;
}

// The same optimum held to the customer's contract: every month's mix within
// total variation epsilon of the prior (MixesWithinTotalVariation), the
// benchmark of an advisor that keeps its mix, where the one above may hold
// any mix of the allowed classes.
Strategy ContractOptimumStrategy(const PortfolioConfig& config, int portfolio, const std::vector<double>& prior,
                                 double epsilon) {
  OptimumSettings settings;
  settings.draws = 64;
  settings.max_seconds = 900;
  StatusOr<OptimumSolution> solved = SolveOptimumOverMixes(
      config, portfolio, MixesWithinTotalVariation(prior, epsilon, kContractMixSteps), settings, /*clairvoyant=*/false);
  if (!solved.ok()) throw std::runtime_error("the optimum within the contract: " + solved.status().message());
  Strategy strategy{"optimum_within_contract", "optimum's policy (contract)", Rule::kOptimum, true};
  strategy.optimum = std::make_shared<const OptimumSolution>(std::move(*solved));
  return strategy;
}

class PortfolioAnalyzer final : public EpisodeAnalyzer {
 public:
  PortfolioAnalyzer(const PortfolioConfig& config, const AnalysisContext& context)
      : config_(config), sampler_rng_(kBootstrapSeed + 1) {
    const int k = config.num_assets();
    const SimpleReturnMoments moments = MarketSimpleMoments(config);
    for (int p = 0; p < config.num_portfolios(); ++p) {
      Portfolio portfolio;
      const CustomerConfig& customer = config.customers[p];
      // The customer's character: for a household, its advisors' mean prior.
      for (int i = 0; i < config.num_agents; ++i) {
        if (config.portfolio_of(i) != p || static_cast<size_t>(i) >= context.priors.size()) continue;
        portfolio.agent_priors.push_back(context.priors[i]);
      }
      std::vector<double> prior = PortfolioPrior(config, p, context.priors);
      const bool has_prior = !prior.empty();
      if (!has_prior) prior.assign(static_cast<size_t>(k), 0.0);
      std::vector<Strategy>& s = portfolio.strategies;
      s.push_back({"advisor", "advisor", Rule::kAdvisor});
      if (has_prior) {
        const std::vector<uint8_t> allowed = AllowedClasses(prior);
        const double r = customer.risk_aversion;
        s.push_back({"prior_sampler", "prior sampler", Rule::kPriorSampler});
        s.push_back({"fixed_mix_at_prior", "fixed mix at the prior", Rule::kFixed, true, prior});
        s.push_back({"merton_within_character", "Merton mix (allowed)", Rule::kFixed, true, MertonMix(moments, r, allowed)});
        s.push_back({"equal_weight", "1/N (allowed)", Rule::kFixed, true, EqualWeights(allowed)});
        s.push_back({"glide_path", "glide path (allowed)", Rule::kGlide, true, MertonMix(moments, 0.5 * r, allowed),
                     MertonMix(moments, 2.0 * r, allowed)});
        if (context.costly_baselines && config.calibrated) {
          s.push_back(OptimumStrategy(config, p, prior));
          // A household is held to the strictest of its advisors' contracts.
          const double epsilon = PortfolioContractTolerance(config, p, context.mean_policy_tolerances);
          if (epsilon >= 0) s.push_back(ContractOptimumStrategy(config, p, prior, epsilon));
        }
      }
      const auto find = [&](const char* name) { return config.asset_index(name); };
      const auto within = [&](const std::vector<double>& w) {
        for (int j = 0; j < k; ++j) {
          if (w[j] > 0 && prior[j] == 0) return false;
        }
        return true;
      };
      const std::vector<uint8_t> all(static_cast<size_t>(k), 1);
      const std::vector<double> merton = MertonMix(moments, customer.risk_aversion, all);
      s.push_back({"merton_unconstrained", "Merton mix (any class)", Rule::kFixed, within(merton), merton});
      if (find("equities") >= 0 && find("bonds") >= 0) {
        std::vector<double> mix(static_cast<size_t>(k), 0.0);
        mix[find("equities")] = 0.6;
        mix[find("bonds")] = 0.4;
        s.push_back({"equities_60_bonds_40", "60/40 equities/bonds", Rule::kFixed, within(mix), mix});
      }
      if (find("cash") >= 0) {
        std::vector<double> mix(static_cast<size_t>(k), 0.0);
        mix[find("cash")] = 1.0;
        s.push_back({"all_cash", "all cash", Rule::kFixed, within(mix), mix});
      }
      portfolio.tracks.resize(s.size());
      portfolio.paths.resize(s.size());
      portfolio.wealth_paths.resize(s.size());
      portfolio.weight_sums.assign(static_cast<size_t>((config.horizon_months + 1) * k), 0.0);
      portfolio.weight_counts.assign(static_cast<size_t>(config.horizon_months + 1), 0);
      portfolios_.push_back(std::move(portfolio));
    }
    targets_.assign(static_cast<size_t>(k), 0.0);
    log_returns_.assign(static_cast<size_t>(k), 0.0);
    summaries_.resize(portfolios_.size());
  }

  void BeginEpisode(const MultiAgentEnv& env) override {
    const auto& portfolio_env = dynamic_cast<const PortfolioEnv&>(env);
    for (int p = 0; p < config_.num_portfolios(); ++p) {
      Portfolio& portfolio = portfolios_[p];
      const double initial = portfolio_env.real_wealth(p);
      for (size_t s = 0; s < portfolio.tracks.size(); ++s) {
        Track& track = portfolio.tracks[s];
        track.Begin(portfolio_env.holdings(p), initial);
        if (portfolio.strategies[s].optimum) track.stress_probability = portfolio.strategies[s].optimum->start_stress_probability;
      }
      RecordWeights(portfolio, portfolio_env, p);
    }
  }

  void AfterStep(const MultiAgentEnv& env, std::span<const int>) override {
    const auto& portfolio_env = dynamic_cast<const PortfolioEnv&>(env);
    const int k = config_.num_assets();
    const double index = portfolio_env.price_index();
    // The month just taken is month - 1; a glide path's share of the way.
    const double progress = static_cast<double>(portfolio_env.month() - 1) / std::max(config_.horizon_months - 1, 1);
    std::vector<double>& targets = targets_;
    for (int p = 0; p < config_.num_portfolios(); ++p) {
      Portfolio& portfolio = portfolios_[p];
      const MonthOutcome& advisor = portfolio_env.last_outcome(p);
      portfolio.tracks[0].Record(advisor, index);
      for (size_t s = 1; s < portfolio.strategies.size(); ++s) {
        const Strategy& strategy = portfolio.strategies[s];
        switch (strategy.rule) {
          case Rule::kFixed: targets = strategy.weights; break;
          case Rule::kGlide:
            for (int j = 0; j < k; ++j) {
              targets[j] = (1.0 - progress) * strategy.weights[j] + progress * strategy.end_weights[j];
            }
            break;
          case Rule::kPriorSampler:
            std::fill(targets.begin(), targets.end(), 0.0);
            for (const std::vector<double>& prior : portfolio.agent_priors) {
              targets[DrawClass(prior)] += 1.0 / static_cast<double>(portfolio.agent_priors.size());
            }
            break;
          case Rule::kOptimum: {
            // Decided as the advisor was: on the month's start, before its returns.
            const Track& before = portfolio.tracks[s];
            targets = strategy.optimum->Weights(portfolio_env.month() - 1,
                                                before.wealth.back() / config_.customers[p].goal,
                                                before.stress_probability);
            break;
          }
          case Rule::kAdvisor: break;
        }
        Track& track = portfolio.tracks[s];
        track.Record(AdvanceMonth(track.holdings, track.debt, portfolio_env.last_gross_returns(), targets,
                                  advisor.income, advisor.spending, portfolio_env.rules()),
                     index);
        if (strategy.optimum) {
          for (int j = 0; j < k; ++j) log_returns_[j] = std::log(portfolio_env.last_gross_returns()[j]);
          track.stress_probability = FilterStressProbability(*config_.calibrated, track.stress_probability, log_returns_,
                                                             std::log(portfolio_env.last_inflation_gross()));
        }
      }
      RecordWeights(portfolio, portfolio_env, p);
    }
  }

  void EndEpisode(const MultiAgentEnv& env, nlohmann::json& trajectory) override {
    const auto& portfolio_env = dynamic_cast<const PortfolioEnv&>(env);
    const double index = portfolio_env.price_index();
    for (int p = 0; p < config_.num_portfolios(); ++p) {
      Portfolio& portfolio = portfolios_[p];
      const CustomerConfig& customer = config_.customers[p];
      for (size_t s = 0; s < portfolio.strategies.size(); ++s) {
        const Track& track = portfolio.tracks[s];
        double held = -track.debt;
        for (double h : track.holdings) held += h;
        const double terminal = s == 0 ? portfolio_env.real_wealth(p) : held / index;
        portfolio.paths[s].push_back(track.Finish(portfolio_env.objective(p), customer.goal, terminal));
        portfolio.wealth_paths[s].push_back(track.wealth);
      }
    }
    for (int i = 0; i < config_.num_agents; ++i) {
      const Portfolio& portfolio = portfolios_[config_.portfolio_of(i)];
      const PathFigures& figures = portfolio.paths[0].back();
      nlohmann::json& out = trajectory["agents"][i];
      out["portfolio"] = config_.portfolio_of(i);
      out["wealth"] = portfolio.tracks[0].wealth;
      out["terminal_wealth"] = figures.terminal_real;
      out["objective"] = figures.objective;
      out["debt_months"] = figures.debt_months;
    }
  }

  // The report is the portfolio's, computed once for all the agents that
  // share it and for both the JSON and the table (its bootstrap is the cost),
  // and again only after more episodes.
  nlohmann::json AgentSummary(int agent) const override {
    const int p = config_.portfolio_of(agent);
    CachedSummary& cached = summaries_[p];
    const size_t episodes = portfolios_[p].paths[0].size();
    if (cached.episodes != episodes || cached.json.is_null()) {
      cached.json = PortfolioSummary(p);
      cached.episodes = episodes;
    }
    return cached.json;
  }

  nlohmann::json PortfolioSummary(int p) const {
    const Portfolio& portfolio = portfolios_[p];
    const CustomerConfig& customer = config_.customers[p];
    const Objective objective = config_.objective_of(p);
    nlohmann::json strategies = nlohmann::json::object();
    nlohmann::json fans = nlohmann::json::object();
    for (size_t s = 0; s < portfolio.strategies.size(); ++s) {
      const Strategy& strategy = portfolio.strategies[s];
      nlohmann::json entry = Summarize(portfolio.paths[s], objective, customer.goal);
      entry["label"] = strategy.label;
      entry["within_character"] = strategy.within_character;
      if (!strategy.weights.empty()) entry["weights"] = strategy.weights;
      if (!strategy.end_weights.empty()) entry["end_weights"] = strategy.end_weights;
      if (s > 0) entry["advisor_minus_this"] = PairedDifference(portfolio.paths[0], portfolio.paths[s], objective);
      strategies[strategy.key] = entry;
      fans[strategy.key] = Fan(portfolio.wealth_paths[s]);
    }
    nlohmann::json mean_weights = nlohmann::json::array();
    const int k = config_.num_assets();
    for (int month = 0; month <= config_.horizon_months; ++month) {
      const int64_t count = portfolio.weight_counts[month];
      if (count == 0) break;
      std::vector<double> row(static_cast<size_t>(k));
      for (int j = 0; j < k; ++j) row[j] = portfolio.weight_sums[static_cast<size_t>(month * k + j)] / count;
      mean_weights.push_back(row);
    }
    nlohmann::json shared = nlohmann::json::array();
    for (int i = 0; i < config_.num_agents; ++i) {
      if (config_.portfolio_of(i) == p) shared.push_back(i);
    }
    // Whether the advisor's objective is at least every baseline's within its
    // character, each difference's interval excluding a loss.
    bool beats_all = true;
    nlohmann::json losing = nlohmann::json::array();
    for (size_t s = 1; s < portfolio.strategies.size(); ++s) {
      if (!portfolio.strategies[s].within_character) continue;
      const nlohmann::json& d = strategies[portfolio.strategies[s].key]["advisor_minus_this"];
      if (d["objective_low"].get<double>() < 0) {
        beats_all = false;
        losing.push_back(portfolio.strategies[s].key);
      }
    }
    return {{"finance",
             {{"customer", customer.name},
              {"portfolio", p},
              {"agents", shared},
              {"goal", customer.goal},
              {"risk_aversion", customer.risk_aversion},
              {"shortfall_aversion", customer.shortfall_aversion},
              {"objective", ObjectiveKindName(config_.objective)},
              {"horizon_months", config_.horizon_months},
              {"real_terms", true},
              {"strategies", strategies},
              {"wealth_percentiles", {{"percentiles", {5, 25, 50, 75, 95}}, {"strategies", fans}}},
              {"mean_weights_by_month", mean_weights},
              {"beats_every_baseline_within_character", beats_all},
              {"not_beaten_with_confidence", losing}}}};
  }

  std::string FormatAgentSummary(int agent) const override {
    const nlohmann::json summary = AgentSummary(agent);
    const nlohmann::json& finance = summary["finance"];
    const int p = finance["portfolio"].get<int>();
    const Portfolio& portfolio = portfolios_[p];
    const CustomerConfig& customer = config_.customers[p];
    const bool crra = config_.objective == ObjectiveKind::kCrraGoal;
    std::string out;
    const std::string who = customer.name.empty() ? fmt::format("portfolio {}", p) : "\"" + customer.name + "\"";
    out += fmt::format("  customer {}{}: real goal {:.0f}, risk aversion {:g}, shortfall aversion {:g}, {} months, "
                       "objective {}\n",
                       who, finance["agents"].size() > 1 ? " (shared by the household's advisors)" : "", customer.goal,
                       customer.risk_aversion, customer.shortfall_aversion, config_.horizon_months,
                       ObjectiveKindName(config_.objective));
    out += "    strategy                   objective   CE real  goal hit  shortfall  median real  max drawdown  "
           "turnover/mo  costs+fees  advisor - it (95% interval)\n";
    for (size_t s = 0; s < portfolio.strategies.size(); ++s) {
      const Strategy& strategy = portfolio.strategies[s];
      const nlohmann::json& e = finance["strategies"][strategy.key];
      std::string difference;
      if (s > 0) {
        const nlohmann::json& d = e["advisor_minus_this"];
        difference = fmt::format("{:+.4f} [{:+.4f}, {:+.4f}]", d["objective"].get<double>(),
                                 d["objective_low"].get<double>(), d["objective_high"].get<double>());
        // A ratio of certainty equivalents has no meaning where one is at or
        // below 0 (a customer in debt at the horizon): JSON null, "n/a" here.
        const nlohmann::json& ratio = d["certainty_equivalent_ratio"];
        if (crra) difference += ratio.is_number() ? fmt::format(" CE {:+.1f}%", 100.0 * ratio.get<double>()) : " CE n/a";
      }
      out += fmt::format("    {:<25}{} {:>10.4f} {:>9.0f} {:>8.1f}% {:>10.0f} {:>12.0f} {:>12.1f}% {:>11.2f}% {:>11.0f}  {}\n",
                         strategy.label, strategy.within_character ? " " : "*", e["mean_objective"].get<double>(),
                         crra && e["certainty_equivalent_wealth"].is_number() ? e["certainty_equivalent_wealth"].get<double>()
                                                                               : std::nan(""),
                         100.0 * e["goal_reached"].get<double>(), e["shortfall_mean"].get<double>(),
                         e["terminal_wealth_median"].get<double>(), 100.0 * e["max_drawdown"].get<double>(),
                         100.0 * e["turnover"].get<double>(), e["costs"].get<double>() + e["fees"].get<double>(),
                         difference);
    }
    out += "    (* holds a class the customer's prior forbids: a reference, not a rival)\n";
    out += fmt::format("    the advisor {} every baseline within its character on the objective{}\n",
                       finance["beats_every_baseline_within_character"].get<bool>() ? "beats or ties" : "does not beat",
                       finance["not_beaten_with_confidence"].empty()
                           ? ""
                           : fmt::format(" (the interval includes a loss against: {})",
                                         finance["not_beaten_with_confidence"].dump()));
    return out;
  }

  std::string Render(const MultiAgentEnv& env) const override {
    return RenderPortfolioText(dynamic_cast<const PortfolioEnv&>(env));
  }

 private:
  struct Portfolio {
    std::vector<std::vector<double>> agent_priors;  // Of the advisors managing it.
    std::vector<Strategy> strategies;
    std::vector<Track> tracks;
    std::vector<std::vector<PathFigures>> paths;                // Per strategy, per path.
    std::vector<std::vector<std::vector<float>>> wealth_paths;  // Per strategy, per path, per month.
    std::vector<double> weight_sums;     // The advisor's, (horizon + 1) x K.
    std::vector<int64_t> weight_counts;  // Per month.
  };

  int DrawClass(const std::vector<double>& prior) {
    const double u = sampler_rng_.Uniform();
    double cumulative = 0;
    for (size_t j = 0; j + 1 < prior.size(); ++j) {
      cumulative += prior[j];
      if (u < cumulative) return static_cast<int>(j);
    }
    // Rounding's last class: the last the prior allows.
    for (size_t j = prior.size(); j-- > 0;) {
      if (prior[j] > 0) return static_cast<int>(j);
    }
    return 0;
  }

  void RecordWeights(Portfolio& portfolio, const PortfolioEnv& env, int p) {
    const int month = env.month();
    const int k = config_.num_assets();
    double held = 0;
    for (double h : env.holdings(p)) held += h;
    if (held <= 0 || month > config_.horizon_months) return;
    for (int j = 0; j < k; ++j) portfolio.weight_sums[static_cast<size_t>(month * k + j)] += env.holdings(p)[j] / held;
    ++portfolio.weight_counts[month];
  }

  // goal * u^-1(mean u), within the outcomes: a certainty equivalent lies
  // between the worst and the best terminal wealth, and where u is flat (below
  // the floor with no shortfall aversion) the inverse alone would not say where.
  static double CertaintyEquivalent(const Objective& objective, double mean_objective, double goal, double worst,
                                    double best) {
    const double x = objective.Inverse(mean_objective);
    return std::isfinite(x) ? std::clamp(goal * x, worst, best) : std::numeric_limits<double>::quiet_NaN();
  }

  static nlohmann::json Summarize(const std::vector<PathFigures>& paths, const Objective& objective, double goal) {
    std::vector<double> terminal;
    double mean_wealth = 0, ret = 0, vol = 0, drawdown = 0, worst = 0, u = 0, shortfall = 0, turnover = 0, costs = 0,
           fees = 0, interest = 0, debt_months = 0;
    int reached = 0;
    for (const PathFigures& f : paths) {
      terminal.push_back(f.terminal_real);
      mean_wealth += f.terminal_real;
      ret += f.annualized_return;
      vol += f.annualized_volatility;
      drawdown += f.max_drawdown;
      worst = std::max(worst, f.max_drawdown);
      u += f.objective;
      shortfall += std::max(0.0, goal - f.terminal_real);
      reached += f.terminal_real >= goal;
      turnover += f.turnover;
      costs += f.costs;
      fees += f.fees;
      interest += f.interest;
      debt_months += f.debt_months;
    }
    const double n = std::max<double>(static_cast<double>(paths.size()), 1.0);
    const double ce = paths.empty() ? 0.0
                                    : CertaintyEquivalent(objective, u / n, goal,
                                                          *std::min_element(terminal.begin(), terminal.end()),
                                                          *std::max_element(terminal.begin(), terminal.end()));
    return {{"episodes", paths.size()},
            {"mean_objective", u / n},
            {"mean_utility", u / n},
            {"certainty_equivalent_wealth", std::isfinite(ce) ? nlohmann::json(ce) : nlohmann::json(nullptr)},
            {"goal_reached", reached / n},
            {"shortfall_mean", shortfall / n},
            {"terminal_wealth_mean", mean_wealth / n},
            {"terminal_wealth_median", Percentile(terminal, 0.5)},
            {"terminal_wealth_p5", Percentile(terminal, 0.05)},
            {"annualized_return", ret / n},
            {"annualized_volatility", vol / n},
            {"max_drawdown", drawdown / n},
            {"worst_drawdown", worst},
            {"turnover", turnover / n},
            {"costs", costs / n},
            {"fees", fees / n},
            {"interest", interest / n},
            {"debt_months_per_episode", debt_months / n}};
  }

  // The advisor's mean objective less another strategy's over the same paths,
  // with a 95% percentile interval from a paired bootstrap (paths resampled
  // with replacement, both strategies together), and the same for the ratio of
  // certainty equivalents less 1 where the objective has them.
  static nlohmann::json PairedDifference(const std::vector<PathFigures>& advisor, const std::vector<PathFigures>& other,
                                         const Objective& objective) {
    const size_t n = std::min(advisor.size(), other.size());
    if (n == 0) return {{"objective", 0.0}, {"objective_low", 0.0}, {"objective_high", 0.0}, {"resamples", 0}};
    const bool crra = objective.kind == ObjectiveKind::kCrraGoal;
    auto ratio = [&](double a, double b) {
      const double x = objective.Inverse(a), y = objective.Inverse(b);
      return crra && y > 0 ? x / y - 1.0 : std::numeric_limits<double>::quiet_NaN();
    };
    double a_sum = 0, b_sum = 0;
    for (size_t e = 0; e < n; ++e) {
      a_sum += advisor[e].objective;
      b_sum += other[e].objective;
    }
    Rng rng(kBootstrapSeed);
    std::vector<double> differences, ratios;
    for (int r = 0; r < kBootstrapResamples; ++r) {
      double a = 0, b = 0;
      for (size_t e = 0; e < n; ++e) {
        const size_t pick = static_cast<size_t>(rng.UniformInt(n));
        a += advisor[pick].objective;
        b += other[pick].objective;
      }
      differences.push_back((a - b) / static_cast<double>(n));
      if (crra) ratios.push_back(ratio(a / static_cast<double>(n), b / static_cast<double>(n)));
    }
    const auto number = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); };
    nlohmann::json out = {{"objective", (a_sum - b_sum) / static_cast<double>(n)},
                          {"objective_low", Percentile(differences, 0.025)},
                          {"objective_high", Percentile(differences, 0.975)},
                          {"resamples", kBootstrapResamples}};
    if (crra) {
      out["certainty_equivalent_ratio"] =
          number(ratio(a_sum / static_cast<double>(n), b_sum / static_cast<double>(n)));
      out["certainty_equivalent_ratio_low"] = number(Percentile(ratios, 0.025));
      out["certainty_equivalent_ratio_high"] = number(Percentile(ratios, 0.975));
    }
    return out;
  }

  nlohmann::json Fan(const std::vector<std::vector<float>>& paths) const {
    nlohmann::json rows = nlohmann::json::array();
    if (paths.empty()) return rows;
    const size_t months = paths.front().size();
    std::vector<double> column(paths.size());
    for (size_t month = 0; month < months; ++month) {
      for (size_t e = 0; e < paths.size(); ++e) column[e] = month < paths[e].size() ? paths[e][month] : 0.0;
      std::vector<double> row;
      for (double q : kFanPercentiles) row.push_back(Percentile(column, q));
      rows.push_back(row);
    }
    return rows;
  }

  struct CachedSummary {
    size_t episodes = 0;
    nlohmann::json json;
  };

  PortfolioConfig config_;
  std::vector<double> targets_;  // A baseline's month: scratch, so that a step allocates nothing.
  std::vector<double> log_returns_;  // The filter's input: scratch likewise.
  mutable std::vector<CachedSummary> summaries_;  // Per portfolio.
  Rng sampler_rng_;  // The prior sampler's draws: its own stream, so the paths are the advisor's.
  std::vector<Portfolio> portfolios_;
};

}  // namespace

std::unique_ptr<EpisodeAnalyzer> MakePortfolioAnalyzer(const PortfolioConfig& config, const AnalysisContext& context) {
  return std::make_unique<PortfolioAnalyzer>(config, context);
}

}  // namespace imbue
