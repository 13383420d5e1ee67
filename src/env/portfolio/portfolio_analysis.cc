// The portfolio environment's evaluation hooks: the finance report a
// customer would ask for, for the advisor and, on the very same market paths
// and spending, for the baselines it must be judged against.
//
// The baselines are simulated here, beside the episode, from what the
// environment shows after every month (the classes' returns, the spending
// due): the market and the spending do not depend on what anyone buys, so
// each baseline meets exactly the path the advisor met. They rebalance
// exactly, every month, at no cost, selling any class: more freedom than the
// advisor's one class a month.

#include <algorithm>
#include <cmath>
#include <map>

#include <fmt/format.h>

#include "imbue/env/portfolio/portfolio_config.h"

namespace imbue {
namespace {

// The strategies reported, in the order of the table.
struct Strategy {
  std::string key;    // In the JSON report.
  std::string label;  // In the terminal table.
  std::vector<double> weights;  // A fixed mix's targets; empty for the advisor.
};

// One strategy's figures over one episode.
struct EpisodeFigures {
  double terminal_wealth = 0;
  double annualized_return = 0;
  double annualized_volatility = 0;
  double max_drawdown = 0;
  int unmet_months = 0;
  double unmet_spending = 0;
  double utility = 0;
};

// A strategy's running episode.
struct Track {
  std::vector<double> holdings;  // Baselines only: the advisor's are the environment's.
  double log_growth = 0;         // Sum of log monthly growth.
  double growth_sum = 0, growth_square_sum = 0;
  double index = 1, peak = 1, max_drawdown = 0;  // The time-weighted index, for drawdowns.
  int unmet_months = 0;
  double unmet_spending = 0;
  std::vector<float> wealth;  // Month 0..T.

  void Begin(double initial_wealth) {
    log_growth = growth_sum = growth_square_sum = 0;
    index = peak = 1;
    max_drawdown = 0;
    unmet_months = 0;
    unmet_spending = 0;
    wealth.assign(1, static_cast<float>(initial_wealth));
  }
  void Record(const MonthOutcome& outcome) {
    const double r = outcome.growth - 1.0;
    log_growth += std::log(std::max(outcome.growth, 1e-300));
    growth_sum += r;
    growth_square_sum += r * r;
    index *= outcome.growth;
    peak = std::max(peak, index);
    max_drawdown = std::max(max_drawdown, 1.0 - index / peak);
    if (outcome.unmet > 0) {
      ++unmet_months;
      unmet_spending += outcome.unmet;
    }
    wealth.push_back(static_cast<float>(outcome.wealth_after));
  }
  EpisodeFigures Finish(const Utility& utility) const {
    EpisodeFigures f;
    const double months = static_cast<double>(wealth.size() - 1);
    f.terminal_wealth = wealth.back();
    if (months > 0) {
      f.annualized_return = std::exp(log_growth * 12.0 / months) - 1.0;
      const double mean = growth_sum / months;
      const double variance = months > 1 ? (growth_square_sum - months * mean * mean) / (months - 1) : 0.0;
      f.annualized_volatility = std::sqrt(std::max(variance, 0.0) * 12.0);
    }
    f.max_drawdown = max_drawdown;
    f.unmet_months = unmet_months;
    f.unmet_spending = unmet_spending;
    f.utility = utility(f.terminal_wealth);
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

class PortfolioAnalyzer final : public EpisodeAnalyzer {
 public:
  PortfolioAnalyzer(const PortfolioConfig& config, const AnalysisContext& context) : config_(config) {
    const int k = config.num_assets();
    for (int p = 0; p < config.num_portfolios(); ++p) {
      Portfolio portfolio;
      portfolio.strategies.push_back({"advisor", "advisor", {}});
      // The fixed mix at the prior: for a household, at the mean of its advisors' priors.
      std::vector<double> prior(static_cast<size_t>(k), 0.0);
      int advisors = 0;
      for (int i = 0; i < config.num_agents; ++i) {
        if (config.portfolio_of(i) != p || static_cast<size_t>(i) >= context.priors.size()) continue;
        for (int j = 0; j < k; ++j) prior[j] += context.priors[i][j];
        ++advisors;
      }
      if (advisors > 0) {
        for (double& w : prior) w /= advisors;
        portfolio.strategies.push_back({"fixed_mix_at_prior", "fixed mix at the prior", prior});
      }
      const auto find = [&](const char* name) {
        const auto it = std::find(config.assets.begin(), config.assets.end(), name);
        return it == config.assets.end() ? -1 : static_cast<int>(it - config.assets.begin());
      };
      if (find("equities") >= 0 && find("bonds") >= 0) {
        std::vector<double> mix(static_cast<size_t>(k), 0.0);
        mix[find("equities")] = 0.6;
        mix[find("bonds")] = 0.4;
        portfolio.strategies.push_back({"equities_60_bonds_40", "60/40 equities/bonds", mix});
      }
      if (find("cash") >= 0) {
        std::vector<double> mix(static_cast<size_t>(k), 0.0);
        mix[find("cash")] = 1.0;
        portfolio.strategies.push_back({"all_cash", "all cash", mix});
      }
      portfolio.tracks.resize(portfolio.strategies.size());
      portfolio.episodes.resize(portfolio.strategies.size());
      portfolio.wealth_paths.resize(portfolio.strategies.size());
      portfolio.weight_sums.assign(static_cast<size_t>((config.horizon_months + 1) * k), 0.0);
      portfolio.weight_counts.assign(static_cast<size_t>(config.horizon_months + 1), 0);
      portfolios_.push_back(std::move(portfolio));
    }
    utilities_.reserve(config.customers.size());
    for (const CustomerConfig& customer : config.customers) {
      utilities_.push_back({customer.risk_aversion, customer.goal, PortfolioEnv::WealthFloor(customer)});
    }
  }

  void BeginEpisode(const MultiAgentEnv& env) override {
    const auto& portfolio_env = dynamic_cast<const PortfolioEnv&>(env);
    for (int p = 0; p < config_.num_portfolios(); ++p) {
      Portfolio& portfolio = portfolios_[p];
      const std::span<const double> holdings = portfolio_env.holdings(p);
      const double initial = portfolio_env.wealth(p);
      for (size_t s = 0; s < portfolio.strategies.size(); ++s) {
        portfolio.tracks[s].Begin(initial);
        portfolio.tracks[s].holdings.assign(holdings.begin(), holdings.end());
      }
      RecordWeights(portfolio, portfolio_env, p);
    }
  }

  void AfterStep(const MultiAgentEnv& env, std::span<const int>) override {
    const auto& portfolio_env = dynamic_cast<const PortfolioEnv&>(env);
    for (int p = 0; p < config_.num_portfolios(); ++p) {
      Portfolio& portfolio = portfolios_[p];
      const MonthOutcome& advisor = portfolio_env.last_outcome(p);
      const double spending = advisor.paid + advisor.unmet;
      const double income = config_.customers[p].income;
      portfolio.tracks[0].Record(advisor);
      for (size_t s = 1; s < portfolio.strategies.size(); ++s) {
        Track& track = portfolio.tracks[s];
        track.Record(AdvanceFixedMixMonth(track.holdings, portfolio_env.last_gross_returns(),
                                          portfolio.strategies[s].weights, income, spending,
                                          config_.liquidity_order));
      }
      RecordWeights(portfolio, portfolio_env, p);
    }
  }

  void EndEpisode(const MultiAgentEnv&, nlohmann::json& trajectory) override {
    trajectory["env"] = "portfolio";
    for (int p = 0; p < config_.num_portfolios(); ++p) {
      Portfolio& portfolio = portfolios_[p];
      for (size_t s = 0; s < portfolio.strategies.size(); ++s) {
        const Track& track = portfolio.tracks[s];
        portfolio.episodes[s].push_back(track.Finish(utilities_[p]));
        portfolio.wealth_paths[s].push_back(track.wealth);
      }
    }
    for (int i = 0; i < config_.num_agents; ++i) {
      const Portfolio& portfolio = portfolios_[config_.portfolio_of(i)];
      const EpisodeFigures& figures = portfolio.episodes[0].back();
      nlohmann::json& out = trajectory["agents"][i];
      out["portfolio"] = config_.portfolio_of(i);
      out["wealth"] = portfolio.tracks[0].wealth;
      out["terminal_wealth"] = figures.terminal_wealth;
      out["unmet_months"] = figures.unmet_months;
    }
  }

  nlohmann::json AgentSummary(int agent) const override {
    const int p = config_.portfolio_of(agent);
    const Portfolio& portfolio = portfolios_[p];
    const CustomerConfig& customer = config_.customers[p];
    nlohmann::json strategies = nlohmann::json::object();
    nlohmann::json fans = nlohmann::json::object();
    for (size_t s = 0; s < portfolio.strategies.size(); ++s) {
      strategies[portfolio.strategies[s].key] = Summarize(portfolio.episodes[s], utilities_[p]);
      if (!portfolio.strategies[s].weights.empty()) {
        strategies[portfolio.strategies[s].key]["weights"] = portfolio.strategies[s].weights;
      }
      fans[portfolio.strategies[s].key] = Fan(portfolio.wealth_paths[s]);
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
    nlohmann::json finance = {
        {"customer", customer.name},
        {"portfolio", p},
        {"agents", shared},
        {"goal", customer.goal},
        {"risk_aversion", customer.risk_aversion},
        {"horizon_months", config_.horizon_months},
        {"strategies", strategies},
        {"wealth_percentiles", {{"percentiles", {5, 25, 50, 75, 95}}, {"strategies", fans}}},
        {"mean_weights_by_month", mean_weights},
    };
    if (strategies.contains("fixed_mix_at_prior")) {
      finance["beats_fixed_mix_at_prior"] = strategies["advisor"]["certainty_equivalent_wealth"].get<double>() >
                                            strategies["fixed_mix_at_prior"]["certainty_equivalent_wealth"].get<double>();
    }
    return {{"finance", finance}};
  }

  std::string FormatAgentSummary(int agent) const override {
    const nlohmann::json summary = AgentSummary(agent);
    const nlohmann::json& finance = summary["finance"];
    const int p = finance["portfolio"].get<int>();
    const Portfolio& portfolio = portfolios_[p];
    std::string out;
    const std::string who = config_.customers[p].name.empty() ? fmt::format("portfolio {}", p)
                                                              : "\"" + config_.customers[p].name + "\"";
    out += fmt::format("  customer {}{}: goal {:.0f}, risk aversion {:g}, {} months\n", who,
                       finance["agents"].size() > 1 ? " (shared by the household's advisors)" : "",
                       config_.customers[p].goal, config_.customers[p].risk_aversion, config_.horizon_months);
    out += "    strategy                  wealth: mean    median   5th pct   CE wealth  return/yr   vol/yr  "
           "max drawdown  unmet months\n";
    for (const Strategy& strategy : portfolio.strategies) {
      const nlohmann::json& s = finance["strategies"][strategy.key];
      out += fmt::format("    {:<24} {:>12.0f} {:>9.0f} {:>9.0f} {:>11.0f} {:>9.2f}% {:>7.1f}% {:>12.1f}% {:>13.2f}\n",
                         strategy.label, s["terminal_wealth_mean"].get<double>(),
                         s["terminal_wealth_median"].get<double>(), s["terminal_wealth_p5"].get<double>(),
                         s["certainty_equivalent_wealth"].get<double>(), 100.0 * s["annualized_return"].get<double>(),
                         100.0 * s["annualized_volatility"].get<double>(), 100.0 * s["max_drawdown"].get<double>(),
                         s["unmet_months_per_episode"].get<double>());
    }
    if (finance.contains("beats_fixed_mix_at_prior")) {
      const double advisor = finance["strategies"]["advisor"]["certainty_equivalent_wealth"].get<double>();
      const double mix = finance["strategies"]["fixed_mix_at_prior"]["certainty_equivalent_wealth"].get<double>();
      out += fmt::format("    the advisor {} its fixed mix at the prior on certainty-equivalent wealth: {:.0f} "
                         "against {:.0f} ({:+.1f}%)\n",
                         finance["beats_fixed_mix_at_prior"].get<bool>() ? "beats" : "does not beat", advisor, mix,
                         mix > 0 ? 100.0 * (advisor / mix - 1.0) : 0.0);
    }
    return out;
  }

  std::string Render(const MultiAgentEnv& env) const override {
    return RenderPortfolioText(dynamic_cast<const PortfolioEnv&>(env));
  }

 private:
  struct Portfolio {
    std::vector<Strategy> strategies;
    std::vector<Track> tracks;
    std::vector<std::vector<EpisodeFigures>> episodes;       // Per strategy, per episode.
    std::vector<std::vector<std::vector<float>>> wealth_paths;  // Per strategy, per episode, per month.
    std::vector<double> weight_sums;     // The advisor's, (horizon + 1) x K.
    std::vector<int64_t> weight_counts;  // Per month.
  };

  void RecordWeights(Portfolio& portfolio, const PortfolioEnv& env, int p) {
    const int month = env.month();
    const int k = config_.num_assets();
    const double total = env.wealth(p);
    if (total <= 0 || month > config_.horizon_months) return;
    for (int j = 0; j < k; ++j) portfolio.weight_sums[static_cast<size_t>(month * k + j)] += env.holdings(p)[j] / total;
    ++portfolio.weight_counts[month];
  }

  static nlohmann::json Summarize(const std::vector<EpisodeFigures>& episodes, const Utility& utility) {
    std::vector<double> terminal;
    double mean_wealth = 0, ret = 0, vol = 0, drawdown = 0, worst_drawdown = 0, unmet_months = 0, unmet = 0, u = 0;
    int reached = 0;
    for (const EpisodeFigures& f : episodes) {
      terminal.push_back(f.terminal_wealth);
      mean_wealth += f.terminal_wealth;
      ret += f.annualized_return;
      vol += f.annualized_volatility;
      drawdown += f.max_drawdown;
      worst_drawdown = std::max(worst_drawdown, f.max_drawdown);
      unmet_months += f.unmet_months;
      unmet += f.unmet_spending;
      u += f.utility;
      reached += f.terminal_wealth >= utility.goal;
    }
    const double n = std::max<double>(static_cast<double>(episodes.size()), 1.0);
    return {{"episodes", episodes.size()},
            {"terminal_wealth_mean", mean_wealth / n},
            {"terminal_wealth_median", Percentile(terminal, 0.5)},
            {"terminal_wealth_p5", Percentile(terminal, 0.05)},
            {"annualized_return", ret / n},
            {"annualized_volatility", vol / n},
            {"max_drawdown", drawdown / n},
            {"worst_drawdown", worst_drawdown},
            {"unmet_months_per_episode", unmet_months / n},
            {"unmet_spending_per_episode", unmet / n},
            {"mean_utility", u / n},
            {"certainty_equivalent_wealth", episodes.empty() ? 0.0 : utility.Inverse(u / n)},
            {"goal_reached", reached / n}};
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

  PortfolioConfig config_;
  std::vector<Portfolio> portfolios_;
  std::vector<Utility> utilities_;
};

}  // namespace

std::unique_ptr<EpisodeAnalyzer> MakePortfolioAnalyzer(const PortfolioConfig& config, const AnalysisContext& context) {
  return std::make_unique<PortfolioAnalyzer>(config, context);
}

}  // namespace imbue
