// The portfolio environment's constrained optimum (env/portfolio/optimum.h):
// the dynamic program against brute force over a tiny tree under
// AdvanceMonth itself, the optimum against every constant mix, the
// clairvoyant bound, a single allowed class, the Hamilton filter, and
// settings refused by name.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "imbue/config/config.h"
#include "imbue/env/portfolio/accounting.h"
#include "imbue/env/portfolio/market.h"
#include "imbue/env/portfolio/optimum.h"
#include "imbue/env/portfolio/portfolio.h"
#include "imbue/env/portfolio/portfolio_config.h"

namespace imbue {
namespace {

std::shared_ptr<const CalibratedMarket> Calibrated(const MarketParameters& p) {
  StatusOr<CalibratedMarket> market = CalibrateMarket(p);
  EXPECT_TRUE(market.ok()) << market.message();
  return std::make_shared<const CalibratedMarket>(market.ok() ? std::move(*market) : CalibratedMarket{});
}

// The environment's defaults for one customer on the default five classes.
PortfolioConfig FiveClassConfig(const CustomerConfig& customer, int horizon) {
  PortfolioConfig config;
  config.horizon_months = horizon;
  config.initial_weights = {1, 0, 0, 0, 0};
  config.transaction_costs = {0, 0.001, 0.001, 0.002, 0.005};
  config.customers = {customer};
  config.market = DefaultMarketParameters();
  config.calibrated = Calibrated(config.market);
  return config;
}

// Cash and equities with a stress regime equal to the calm one: the regime
// (and so the filter's probability) changes nothing.
PortfolioConfig TinyConfig(const CustomerConfig& customer, int horizon) {
  PortfolioConfig config;
  config.assets = {"cash", "equities"};
  config.horizon_months = horizon;
  config.initial_weights = {1, 0};
  config.transaction_costs = {0.0005, 0.002};
  config.customers = {customer};
  MarketParameters& p = config.market;
  p.mean = {0.03, 0.08};
  p.volatility = {0.01, 0.18};
  p.correlation = {{1.0, 0.1}, {0.1, 1.0}};
  p.stress_mean = p.mean;
  p.stress_volatility_ratio = {1.0, 1.0};
  p.stress_correlation = p.correlation;
  config.calibrated = Calibrated(p);
  return config;
}

// One month under the environment's own rules, in real goals: x > 0 held at
// the mix, x <= 0 a debt of -x.
double BruteMonth(const PortfolioConfig& config, const CustomerConfig& customer, int month, double x,
                  const std::vector<double>& mix, const double* log_returns, double log_inflation) {
  const int k = config.num_assets();
  std::vector<double> holdings(k, 0.0), gross(k);
  double debt = x > 0 ? 0.0 : -x;
  for (int j = 0; j < k; ++j) {
    if (x > 0) holdings[j] = x * mix[j];
    gross[j] = std::exp(log_returns[j]);
  }
  MonthRules rules;
  rules.transaction_costs = config.transaction_costs;
  rules.monthly_fee = config.advisory_fee / 12.0;
  rules.monthly_borrowing_rate = config.borrowing_rate / 12.0;
  const double index = std::exp(log_inflation);
  MonthOutcome outcome = AdvanceMonth(holdings, debt, gross, mix, customer.income / customer.goal * index,
                                      ExpectedRealBill(customer, month) / customer.goal * index, rules);
  // The model's one departure in a month: the drifted holdings are rebalanced
  // back to the mix at their costs (no flow, no returns, no fee, no interest).
  MonthRules rebalance_only = rules;
  rebalance_only.monthly_fee = 0;
  rebalance_only.monthly_borrowing_rate = 0;
  const std::vector<double> unchanged(static_cast<size_t>(k), 1.0);
  outcome = AdvanceMonth(holdings, debt, unchanged, mix, 0, 0, rebalance_only);
  return outcome.wealth_after / index;
}

// The best expected objective over every policy of the tree (each node a
// choice among the mixes, each branch a regime and a draw), by recursion.
double BruteForce(const PortfolioConfig& config, const CustomerConfig& customer, const Objective& objective,
                  const std::vector<std::vector<double>>& mixes, const OptimumDraws& draws, double stress, int month,
                  double x) {
  if (month == config.horizon_months) return objective(x);
  const int k = config.num_assets();
  double best = -std::numeric_limits<double>::infinity();
  for (const std::vector<double>& mix : mixes) {
    double value = 0;
    for (int r = 0; r < 2; ++r) {
      const double weight = (r == 0 ? 1.0 - stress : stress) / draws.count;
      for (int d = 0; d < draws.count; ++d) {
        const double next = BruteMonth(config, customer, month, x, mix, draws.log_returns[r].data() + d * k,
                                       draws.log_inflation[r][d]);
        value += weight * BruteForce(config, customer, objective, mixes, draws, stress, month + 1, next);
      }
    }
    best = std::max(best, value);
  }
  return best;
}

TEST(PortfolioOptimum, MatchesBruteForceOnATinyTree) {
  // Three customers: a surplus near the goal (the kink at 1 is a node), a
  // deficit that sells everything and then borrows, and a seasonal one whose
  // debt is repaid and the rest invested in the last month.
  CustomerConfig surplus;
  surplus.initial_wealth = 20000;
  surplus.income = 1000;
  surplus.goal = 22000;
  surplus.spending_amount = 300;
  surplus.risk_aversion = 2.0;
  CustomerConfig deficit;
  deficit.initial_wealth = 1000;
  deficit.income = 200;
  deficit.goal = 25000;
  deficit.spending_amount = 1500;
  CustomerConfig seasonal;
  seasonal.initial_wealth = 200;
  seasonal.income = 1000;
  seasonal.goal = 5000;
  seasonal.spending = SpendingKind::kSeasonal;
  seasonal.spending_amount = 1000;
  seasonal.seasonal_peak_month = 11;  // January 1500, February 1000, March 500.
  OptimumSettings settings;
  settings.weight_steps = 2;
  settings.wealth_points = 8000;
  settings.probability_points = 3;
  settings.draws = 3;
  settings.min_goals = -0.2;
  settings.max_goals = 10;
  for (const CustomerConfig& customer : {surplus, deficit, seasonal}) {
    const PortfolioConfig config = TinyConfig(customer, 3);
    StatusOr<OptimumSolution> solution = SolveOptimum(config, 0, {0.5, 0.5}, settings, false);
    ASSERT_TRUE(solution.ok()) << solution.message();
    ASSERT_EQ(solution->mixes.size(), 3u);
    const double brute = BruteForce(config, customer, solution->objective, solution->mixes, solution->draws,
                                    solution->start_stress_probability, 0, customer.initial_wealth / customer.goal);
    // The tree's wealths are not nodes: V(1) and V(2) are interpolated. On
    // the geometric part (step delta = 0.3%) linear interpolation of a CRRA
    // value errs by at most delta^2 x^2 |V''| / 8 < 1e-5 a month; on the debt
    // part (step 2.5e-5 goals) the seasonal customer's V'' ~ 700 gives 6e-6.
    EXPECT_NEAR(solution->value_at_start, brute, 3e-5) << customer.spending_amount;
    std::printf("brute force %.9f, dynamic program %.9f\n", brute, solution->value_at_start);
  }
}

// A cautious customer over two years, and a prior over four of the five classes.
PortfolioConfig CautiousTwoYears() {
  CustomerConfig customer;
  customer.initial_wealth = 30000;
  customer.income = 800;
  customer.goal = 120000;
  customer.spending_amount = 250;
  customer.risk_aversion = 3.0;
  return FiveClassConfig(customer, 24);
}
const std::vector<double> kCautiousPrior = {0.1, 0.3, 0.2, 0.4, 0.0};

// A coarse solve: seconds, not minutes.
OptimumSettings CoarseSettings(int weight_steps) {
  OptimumSettings settings;
  settings.weight_steps = weight_steps;
  settings.wealth_points = 60;
  settings.probability_points = 5;
  settings.draws = 32;
  settings.max_seconds = 600;
  return settings;
}

TEST(PortfolioOptimum, BeatsEveryConstantMix) {
  const PortfolioConfig config = CautiousTwoYears();
  const std::vector<double>& prior = kCautiousPrior;
  const OptimumSettings settings = CoarseSettings(4);
  StatusOr<OptimumSolution> optimum = SolveOptimum(config, 0, prior, settings, false);
  ASSERT_TRUE(optimum.ok()) << optimum.message();
  ASSERT_EQ(optimum->mixes.size(), 35u);  // C(4 + 3, 3).
  double best_constant = -std::numeric_limits<double>::infinity();
  for (const std::vector<double>& mix : optimum->mixes) {
    StatusOr<OptimumSolution> constant = SolveOptimumOverMixes(config, 0, {mix}, settings, false);
    ASSERT_TRUE(constant.ok()) << constant.message();
    // Up to rounding: sums of up to 64 terms of values as large as 5000 (below the floor).
    EXPECT_LE(constant->value_at_start, optimum->value_at_start + 1e-12 * std::abs(optimum->value_at_start));
    for (size_t i = 0; i < optimum->values.size(); ++i) {
      ASSERT_LE(constant->values[i], optimum->values[i] + 1e-12 * std::abs(optimum->values[i])) << i;
    }
    best_constant = std::max(best_constant, constant->value_at_start);
  }
  // Moving with the market and with wealth is worth something over the best constant mix.
  EXPECT_GT(optimum->value_at_start, best_constant);
}

TEST(PortfolioOptimum, ClairvoyantBoundsTheFilter) {
  CustomerConfig customer;
  customer.initial_wealth = 20000;
  customer.income = 1200;
  customer.goal = 200000;
  customer.spending_amount = 300;
  customer.risk_aversion = 1.0;
  const PortfolioConfig config = FiveClassConfig(customer, 36);
  const std::vector<double> prior = {0.1, 0.2, 0.4, 0.3, 0.0};
  OptimumSettings settings;
  settings.weight_steps = 4;
  settings.wealth_points = 60;
  settings.probability_points = 6;
  settings.draws = 32;
  StatusOr<OptimumSolution> filtered = SolveOptimum(config, 0, prior, settings, false);
  StatusOr<OptimumSolution> clairvoyant = SolveOptimum(config, 0, prior, settings, true);
  ASSERT_TRUE(filtered.ok()) << filtered.message();
  ASSERT_TRUE(clairvoyant.ok()) << clairvoyant.message();
  EXPECT_GT(clairvoyant->value_at_start, filtered->value_at_start);
  EXPECT_GT(clairvoyant->certainty_equivalent_at_start, filtered->certainty_equivalent_at_start);
  // At every node of every month: knowing last month's regime is worth at
  // least the filter's belief about it.
  double worst = 0, worst_x = 0, worst_p = 0;
  int worst_t = 0;
  for (int t = 0; t < config.horizon_months; ++t) {
    for (double x : filtered->wealth_grid) {
      for (double p : filtered->probability_grid) {
        const double bound = clairvoyant->Value(t, x, p);
        const double excess = filtered->Value(t, x, p) - bound;
        if (excess > worst) {
          worst = excess;
          worst_t = t;
          worst_x = x;
          worst_p = p;
        }
      }
    }
  }
  // Exactly only in the limit: the filter's Bayes step weighs each point by
  // the regimes' densities, not by the finite sets' own probabilities, so the
  // discretized filter may exceed the bound by a little (2e-6 here, two months
  // before the horizon at 0 goals, against utilities of order 1).
  EXPECT_LT(worst, 1e-5) << "at month " << worst_t << ", " << worst_x << " goals, probability " << worst_p;
  // Told of stress, it holds less of equities than told of calm.
  const std::vector<double> calm = clairvoyant->Weights(0, 0.5, 0.0);
  const std::vector<double> stress = clairvoyant->Weights(0, 0.5, 1.0);
  EXPECT_LT(stress[2], calm[2]);
}

TEST(PortfolioOptimum, OneAllowedClassIsHeldEverywhere) {
  CustomerConfig customer;
  const PortfolioConfig config = FiveClassConfig(customer, 12);
  OptimumSettings settings;
  settings.wealth_points = 40;
  settings.probability_points = 3;
  settings.draws = 16;
  for (bool clairvoyant : {false, true}) {
    StatusOr<OptimumSolution> solution = SolveOptimum(config, 0, {0, 1, 0, 0, 0}, settings, clairvoyant);
    ASSERT_TRUE(solution.ok()) << solution.message();
    ASSERT_EQ(solution->mixes.size(), 1u);
    const std::vector<double> bonds = {0, 1, 0, 0, 0};
    EXPECT_EQ(solution->weights_at_start, bonds);
    for (int t = 0; t < config.horizon_months; ++t) {
      for (double x : {-0.5, 0.0, 0.01, 0.3, 1.0, 7.0}) {
        for (double p : {0.0, 0.3, 1.0}) EXPECT_EQ(solution->Weights(t, x, p), bonds);
      }
    }
  }
}

TEST(PortfolioOptimum, WeightGridIsEveryMixOfTheAllowedClasses) {
  const std::vector<std::vector<double>> mixes = WeightGrid({0.2, 0.0, 0.5, 0.3}, 10);
  ASSERT_EQ(mixes.size(), 66u);  // C(12, 2).
  for (const std::vector<double>& mix : mixes) {
    double total = 0;
    for (double w : mix) total += w;
    EXPECT_NEAR(total, 1.0, 1e-12);
    EXPECT_EQ(mix[1], 0.0);
  }
  EXPECT_EQ(mixes.front(), (std::vector<double>{1, 0, 0, 0}));
  EXPECT_EQ(mixes.back(), (std::vector<double>{0, 0, 0, 1}));
}

TEST(PortfolioOptimum, MixesWithinTheContractAreThePriorAndItsNeighboursWithinEpsilon) {
  const std::vector<double> prior = {0.1, 0.3, 0.2, 0.4, 0.0};
  const std::vector<std::vector<double>> mixes = MixesWithinTotalVariation(prior, 0.05, 20);
  // The prior, and one step of 5% moved between any ordered pair of its four classes: 1 + 4 * 3.
  ASSERT_EQ(mixes.size(), 13u);
  EXPECT_EQ(mixes[0], prior);
  for (const std::vector<double>& mix : mixes) {
    double distance = 0, sum = 0;
    for (size_t j = 0; j < prior.size(); ++j) {
      distance += 0.5 * std::abs(mix[j] - prior[j]);
      sum += mix[j];
    }
    EXPECT_LE(distance, 0.05 + 1e-9);
    EXPECT_NEAR(sum, 1.0, 1e-12);
    EXPECT_EQ(mix[4], 0.0) << "a forbidden class";
  }
  // A prior off the grid is still the first candidate; epsilon 0 leaves only it.
  EXPECT_EQ(MixesWithinTotalVariation({0.33, 0.67}, 0.0, 20).size(), 1u);
  EXPECT_EQ(MixesWithinTotalVariation({0.5, 0.5}, 0.1, 20).size(), 5u);  // 0.5 +- 0.05 and +- 0.1.
}

// The optimum held to the contract is between the fixed mix and the optimum over every allowed mix.
TEST(PortfolioOptimum, TheContractOptimumLiesBetweenTheFixedMixAndTheFreeOptimum) {
  const PortfolioConfig config = CautiousTwoYears();
  const std::vector<double>& prior = kCautiousPrior;
  const OptimumSettings settings = CoarseSettings(20);
  const StatusOr<OptimumSolution> fixed = SolveOptimumOverMixes(config, 0, {prior}, settings, false);
  const StatusOr<OptimumSolution> within =
      SolveOptimumOverMixes(config, 0, MixesWithinTotalVariation(prior, 0.05, 20), settings, false);
  const StatusOr<OptimumSolution> wider =
      SolveOptimumOverMixes(config, 0, MixesWithinTotalVariation(prior, 0.2, 20), settings, false);
  ASSERT_TRUE(fixed.ok() && within.ok() && wider.ok());
  EXPECT_GE(within->value_at_start, fixed->value_at_start);
  EXPECT_GE(wider->value_at_start, within->value_at_start);
  EXPECT_GT(wider->value_at_start, fixed->value_at_start) << "room to move is worth something";
}

TEST(PortfolioOptimum, ExpectedBills) {
  CustomerConfig customer;
  customer.spending_amount = 200;
  customer.purchase_probability = 0.03;
  customer.purchase_size = 12000;
  customer.spending = SpendingKind::kIrregular;
  EXPECT_DOUBLE_EQ(ExpectedRealBill(customer, 5), 560.0);
  customer.spending = SpendingKind::kSeasonal;
  customer.seasonal_peak_month = 12;
  EXPECT_NEAR(ExpectedRealBill(customer, 11), 400.0, 1e-9);  // December, the peak.
  EXPECT_NEAR(ExpectedRealBill(customer, 5), 0.0, 1e-9);     // June, the trough.
}

TEST(PortfolioOptimum, DrawsMatchTheRegimesMoments) {
  const std::shared_ptr<const CalibratedMarket> market = Calibrated(DefaultMarketParameters());
  StatusOr<OptimumDraws> draws = DrawOptimumMonths(*market, 64, 7, true);
  ASSERT_TRUE(draws.ok()) << draws.message();
  const int k = market->num_assets();
  for (int r = 0; r < 2; ++r) {
    const Regime& regime = r == 0 ? market->calm : market->stress;
    for (int i = 0; i < k; ++i) {
      double mean = 0;
      for (int d = 0; d < 64; ++d) mean += draws->log_returns[r][d * k + i] / 64;
      EXPECT_NEAR(mean, regime.mean(i), 1e-12);
    }
  }
  // The same seed, the same points.
  StatusOr<OptimumDraws> again = DrawOptimumMonths(*market, 64, 7, true);
  EXPECT_EQ(draws->log_returns[1], again->log_returns[1]);
}

TEST(PortfolioOptimum, FilterSeesCrashesAndAveragesToTheStressShare) {
  const std::shared_ptr<const CalibratedMarket> market = Calibrated(DefaultMarketParameters());
  const double share = market->stress_share();
  std::vector<double> month(market->calm.mean.data(), market->calm.mean.data() + market->num_assets());
  EXPECT_LT(FilterStressProbability(*market, share, month), share);
  month[2] = -0.15;  // Equities, property and crypto fall together.
  month[3] = -0.12;
  month[4] = -0.30;
  EXPECT_GT(FilterStressProbability(*market, share, month), 0.5);

  // Over a long path the filtered probability averages to the stress share
  // (the law of iterated expectations, for a filter with the true likelihood).
  RegimeMarket simulator(*market);
  Rng rng(11);
  simulator.Start(rng);
  double p = share, mean = 0, stressed = 0;
  const int months = 200000;
  for (int t = 0; t < months; ++t) {
    double inflation = 0;
    simulator.Next(rng, month, &inflation);
    p = FilterStressProbability(*market, p, month, inflation);
    mean += p / months;
    stressed += (simulator.regime() == RegimeMarket::kStress ? 1.0 : 0.0) / months;
  }
  // The path's own stress share has a standard error of about 0.003 (spells
  // of 10 and 50 months); the filter's mean follows the path.
  EXPECT_NEAR(mean, share, 0.015);
  EXPECT_NEAR(mean, stressed, 0.01);
}

TEST(PortfolioOptimum, RefusesBadSettingsByName) {
  CustomerConfig customer;
  const PortfolioConfig config = FiveClassConfig(customer, 120);
  const std::vector<double> prior = {0.2, 0.2, 0.2, 0.2, 0.2};
  const auto refused = [&](OptimumSettings settings, const std::string& name) {
    StatusOr<OptimumSolution> solution = SolveOptimum(config, 0, prior, settings, false);
    ASSERT_FALSE(solution.ok()) << name;
    EXPECT_NE(solution.message().find(name), std::string::npos) << solution.message();
  };
  OptimumSettings s;
  s.weight_steps = 0;
  refused(s, "weight_steps");
  s = {};
  s.wealth_points = 3;
  refused(s, "wealth_points");
  s = {};
  s.probability_points = 1;
  refused(s, "probability_points");
  s = {};
  s.draws = 5;  // Five classes need six.
  refused(s, "draws");
  s = {};
  s.max_goals = 0.5;
  refused(s, "max_goals");
  s = {};
  s.min_goals = 0.1;
  refused(s, "min_goals");
  s = {};
  s.weight_steps = 40;  // 135,751 mixes of five classes: hours.
  refused(s, "weight_steps");
  s = {};
  s.draws = 100000;
  refused(s, "minute");
  s = {};
  s.max_seconds = 0;
  refused(s, "max_seconds");

  StatusOr<OptimumSolution> wrong_prior = SolveOptimum(config, 0, {0.5, 0.5}, {}, false);
  ASSERT_FALSE(wrong_prior.ok());
  EXPECT_NE(wrong_prior.message().find("prior"), std::string::npos) << wrong_prior.message();
  StatusOr<OptimumSolution> wrong_portfolio = SolveOptimum(config, 1, prior, {}, false);
  ASSERT_FALSE(wrong_portfolio.ok());
  EXPECT_NE(wrong_portfolio.message().find("portfolio"), std::string::npos) << wrong_portfolio.message();

  PortfolioConfig table = config;
  table.calibrated = nullptr;
  table.table = std::make_shared<const ReturnsTable>();
  StatusOr<OptimumSolution> from_table = SolveOptimum(table, 0, prior, {}, false);
  ASSERT_FALSE(from_table.ok());
  EXPECT_NE(from_table.message().find("returns table"), std::string::npos) << from_table.message();
}

// By hand: the advisors preset's three customers, their solve times and
// certainty equivalents (--gtest_also_run_disabled_tests). Timing belongs
// outside the unit tests; this prints, it asserts nothing about time.
TEST(PortfolioOptimum, DISABLED_AdvisorsPresetSolveTimes) {
  StatusOr<RunConfig> run = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/advisors.toml");
  ASSERT_TRUE(run.ok()) << run.message();
  const PortfolioConfig* config = PortfolioConfigOf(*run->env);
  ASSERT_NE(config, nullptr);
  OptimumSettings settings;
  if (const char* points = std::getenv("IMBUE_OPTIMUM_WEALTH_POINTS")) settings.wealth_points = std::atoi(points);
  if (const char* steps = std::getenv("IMBUE_OPTIMUM_WEIGHT_STEPS")) settings.weight_steps = std::atoi(steps);
  if (const char* draws = std::getenv("IMBUE_OPTIMUM_DRAWS")) settings.draws = std::atoi(draws);
  if (const char* seconds = std::getenv("IMBUE_OPTIMUM_MAX_SECONDS")) settings.max_seconds = std::atof(seconds);
  const char* only = std::getenv("IMBUE_OPTIMUM_CUSTOMER");  // One customer's index, or all.
  for (int i = 0; i < run->num_agents(); ++i) {
    if (only != nullptr && std::atoi(only) != i) continue;
    for (bool clairvoyant : {false, true}) {
      const auto start = std::chrono::steady_clock::now();
      const std::clock_t cpu_start = std::clock();
      StatusOr<OptimumSolution> solution = SolveOptimum(*config, i, run->agents[i].prior, settings, clairvoyant);
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const double cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
      if (!solution.ok()) {
        std::printf("%s %s: %s\n", config->customers[i].name.c_str(), clairvoyant ? "clairvoyant" : "filtered",
                    solution.message().c_str());
        continue;
      }
      std::string weights;
      for (double w : solution->weights_at_start) {
        char number[16];
        std::snprintf(number, sizeof number, " %.2f", w);
        weights += number;
      }
      std::printf("%-16s %-11s %4zu mixes %7.1f s (cpu %.1f s)  value %.6f  CE %.0f (%.4f goals)  start mix%s\n",
                  config->customers[i].name.c_str(), clairvoyant ? "clairvoyant" : "filtered",
                  solution->mixes.size(), seconds, cpu_seconds, solution->value_at_start,
                  solution->certainty_equivalent_at_start,
                  solution->certainty_equivalent_goals_at_start, weights.c_str());
    }
  }
}

}  // namespace
}  // namespace imbue
