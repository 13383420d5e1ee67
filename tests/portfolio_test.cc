// The portfolio environment: its market simulator against its parameters
// (statistically, with tolerances a wrong simulator cannot meet), the returns
// table's reader and its errors, the month's accounting to the cent,
// training and evaluation on disjoint market paths, and its config and
// checkpoint round trips.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <set>

#include <gtest/gtest.h>

#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"
#include "imbue/env/portfolio/accounting.h"
#include "imbue/env/portfolio/market.h"
#include "imbue/env/portfolio/portfolio.h"
#include "imbue/env/portfolio/portfolio_config.h"
#include "test_util.h"

namespace imbue {
namespace {

using testing::Quote;
using testing::WriteAll;

// --- The market simulator -------------------------------------------------

// Per class, the sample moments of a long simulated path, with standard
// errors from batch means: regimes make months dependent, and batches of
// thousands of months are far longer than any regime's spell.
struct SampleMoments {
  Eigen::VectorXd mean, mean_se;
  Eigen::VectorXd variance, variance_se;
  Eigen::MatrixXd correlation, correlation_se;
  double stress_share = 0, stress_share_se = 0;
  double equity_kurtosis = 0;        // Of class 2's standardized returns.
  double equity_absolute_autocorrelation = 0;  // Lag one, of class 2's absolute deviations.
};

SampleMoments Simulate(const CalibratedMarket& market, int batches, int months_per_batch, uint64_t seed) {
  const int k = market.num_assets();
  RegimeMarket simulator(market);
  Rng rng(seed);
  simulator.Start(rng);
  std::vector<Eigen::VectorXd> batch_mean(batches), batch_variance(batches);
  std::vector<Eigen::MatrixXd> batch_correlation(batches);
  std::vector<double> batch_stress(batches);
  std::vector<double> month(k);
  std::vector<double> equities;
  equities.reserve(static_cast<size_t>(batches) * months_per_batch);
  for (int b = 0; b < batches; ++b) {
    Eigen::MatrixXd x(k, months_per_batch);
    int stress = 0;
    for (int t = 0; t < months_per_batch; ++t) {
      simulator.Next(rng, month);
      for (int i = 0; i < k; ++i) x(i, t) = month[i];
      stress += simulator.regime() == RegimeMarket::kStress;
      if (k > 2) equities.push_back(month[2]);
    }
    batch_mean[b] = x.rowwise().mean();
    const Eigen::MatrixXd centered = x.colwise() - batch_mean[b];
    const Eigen::MatrixXd covariance = centered * centered.transpose() / (months_per_batch - 1);
    batch_variance[b] = covariance.diagonal();
    const Eigen::VectorXd inverse_sd = covariance.diagonal().cwiseSqrt().cwiseInverse();
    batch_correlation[b] = inverse_sd.asDiagonal() * covariance * inverse_sd.asDiagonal();
    batch_stress[b] = static_cast<double>(stress) / months_per_batch;
  }
  // The mean over batches and its standard error, class by class.
  const auto mean_and_se = [batches, k](const std::vector<Eigen::VectorXd>& values, Eigen::VectorXd* mean,
                                        Eigen::VectorXd* se) {
    Eigen::VectorXd sum = Eigen::VectorXd::Zero(k), square = Eigen::VectorXd::Zero(k);
    for (const Eigen::VectorXd& v : values) {
      sum += v;
      square += v.cwiseProduct(v);
    }
    *mean = sum / batches;
    *se = ((square / batches - mean->cwiseProduct(*mean)) / (batches - 1)).cwiseMax(0.0).cwiseSqrt();
  };
  SampleMoments s;
  mean_and_se(batch_mean, &s.mean, &s.mean_se);
  mean_and_se(batch_variance, &s.variance, &s.variance_se);
  {
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(k, k), square = Eigen::MatrixXd::Zero(k, k);
    for (const auto& c : batch_correlation) {
      sum += c;
      square += c.cwiseProduct(c);
    }
    s.correlation = sum / batches;
    s.correlation_se =
        ((square / batches - s.correlation.cwiseProduct(s.correlation)) / (batches - 1)).cwiseMax(0.0).cwiseSqrt();
  }
  {
    double sum = 0, square = 0;
    for (double v : batch_stress) {
      sum += v;
      square += v * v;
    }
    s.stress_share = sum / batches;
    s.stress_share_se = std::sqrt(std::max(square / batches - s.stress_share * s.stress_share, 0.0) / (batches - 1));
  }
  if (!equities.empty()) {
    double mean = 0;
    for (double v : equities) mean += v;
    mean /= static_cast<double>(equities.size());
    double m2 = 0, m4 = 0, lag = 0;
    for (size_t t = 0; t < equities.size(); ++t) {
      const double d2 = (equities[t] - mean) * (equities[t] - mean);
      m2 += d2;
      m4 += d2 * d2;
    }
    m2 /= static_cast<double>(equities.size());
    m4 /= static_cast<double>(equities.size());
    s.equity_kurtosis = m4 / (m2 * m2);
    // Autocorrelation of the absolute deviations (volatility clustering);
    // absolute rather than squared so that its estimate has finite variance
    // under Student-t(5) tails.
    double absolute_mean = 0, absolute_square = 0;
    for (double v : equities) {
      absolute_mean += std::abs(v - mean);
      absolute_square += (v - mean) * (v - mean);
    }
    absolute_mean /= static_cast<double>(equities.size());
    const double absolute_variance = absolute_square / static_cast<double>(equities.size()) - absolute_mean * absolute_mean;
    for (size_t t = 1; t < equities.size(); ++t) {
      lag += (std::abs(equities[t] - mean) - absolute_mean) * (std::abs(equities[t - 1] - mean) - absolute_mean);
    }
    const double square_variance = absolute_variance;
    s.equity_absolute_autocorrelation = lag / static_cast<double>(equities.size() - 1) / square_variance;
  }
  return s;
}

TEST(PortfolioMarket, CalibrationReachesTheLongRunParametersExactly) {
  const MarketParameters p = DefaultMarketParameters();
  const StatusOr<CalibratedMarket> market = CalibrateMarket(p);
  ASSERT_TRUE(market.ok()) << market.message();
  // The parameters are a year's figures: the 12-month log moments, regimes' persistence included.
  const MarketMoments moments = AnnualMoments(*market);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(moments.mean(i), p.mean[i], 1e-12) << i;
    EXPECT_NEAR(std::sqrt(moments.covariance(i, i)), p.volatility[i], 1e-12) << i;
    for (int j = 0; j < 5; ++j) {
      const double c = moments.covariance(i, j) / std::sqrt(moments.covariance(i, i) * moments.covariance(j, j));
      EXPECT_NEAR(c, p.correlation[i][j], 1e-12) << i << "," << j;
    }
    // The stress regime is what the parameters say it is.
    EXPECT_NEAR(12.0 * market->stress.mean(i), p.stress_mean[i], 1e-12);
    EXPECT_NEAR(market->stress.volatility(i) / market->calm.volatility(i), p.stress_volatility_ratio[i], 1e-12);
  }
  EXPECT_NEAR(market->stress_share(), 0.02 / (0.02 + 0.10), 1e-15);
}

// Two million months: every moment is resolved to a fraction of a percent,
// so a simulator off by a few percent anywhere fails, and 5 standard errors
// keep a correct one from failing by chance (about 1 in 1.7 million per check).
TEST(PortfolioMarket, SimulatedMomentsAndCorrelationsMatchTheParameters) {
  const MarketParameters p = DefaultMarketParameters();
  const StatusOr<CalibratedMarket> market = CalibrateMarket(p);
  ASSERT_TRUE(market.ok()) << market.message();
  const MarketMoments expected = LongRunMoments(*market);
  const SampleMoments s = Simulate(*market, 200, 10000, 20261217);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(s.mean(i), expected.mean(i), 5 * s.mean_se(i)) << "class " << i;
    EXPECT_NEAR(s.variance(i), expected.covariance(i, i), 5 * s.variance_se(i)) << "class " << i;
    // The check is sharp: the volatility is known to within 1.5% (the variance to 3%).
    EXPECT_LT(5 * s.variance_se(i), 0.03 * expected.covariance(i, i)) << "class " << i;
    for (int j = 0; j < i; ++j) {
      // A month's correlation: the year's (the parameters') also carries the regimes' co-movement.
      const double target = expected.covariance(i, j) / std::sqrt(expected.covariance(i, i) * expected.covariance(j, j));
      EXPECT_NEAR(s.correlation(i, j), target, 5 * s.correlation_se(i, j) + 0.002) << i << "," << j;
      EXPECT_LT(5 * s.correlation_se(i, j), 0.03) << i << "," << j;
    }
  }
  EXPECT_NEAR(s.stress_share, market->stress_share(), 5 * s.stress_share_se);
  // Fat tails: a Gaussian's kurtosis is 3; Student-t(5) within regimes and
  // the regime mixture put equities' far above.
  EXPECT_GT(s.equity_kurtosis, 4.5);
  // Volatility clusters: large moves follow large moves (0 for i.i.d. months).
  EXPECT_GT(s.equity_absolute_autocorrelation, 0.05) << s.equity_absolute_autocorrelation;
}

TEST(PortfolioMarket, GaussianDrawsWithoutRegimesHaveGaussianTails) {
  MarketParameters p = DefaultMarketParameters();
  p.tail_dof = 0;
  p.stress_mean = p.mean;
  p.stress_volatility_ratio.assign(5, 1.0);
  p.stress_correlation = p.correlation;
  const StatusOr<CalibratedMarket> market = CalibrateMarket(p);
  ASSERT_TRUE(market.ok()) << market.message();
  const SampleMoments s = Simulate(*market, 100, 10000, 7);
  EXPECT_NEAR(s.equity_kurtosis, 3.0, 0.1);
  EXPECT_NEAR(s.equity_absolute_autocorrelation, 0.0, 0.01) << s.equity_absolute_autocorrelation;
}

// The heaviest accepted tails and a wild class: no month leaves the bounds
// (-99%, +1000%), so no portfolio can overflow from one extreme draw.
TEST(PortfolioMarket, ExtremeDrawsStayWithinAMonthsBounds) {
  MarketParameters p = DefaultMarketParameters();
  p.tail_dof = 3;
  p.volatility[4] = 3.0;
  const StatusOr<CalibratedMarket> market = CalibrateMarket(p);
  ASSERT_TRUE(market.ok()) << market.message();
  RegimeMarket simulator(*market);
  Rng rng(5);
  simulator.Start(rng);
  std::vector<double> month(5);
  int clamped = 0;
  for (int t = 0; t < 500000; ++t) {
    simulator.Next(rng, month);
    for (double x : month) {
      ASSERT_TRUE(x >= kMinMonthlyLogReturn && x <= kMaxMonthlyLogReturn) << x;
      clamped += x == kMinMonthlyLogReturn || x == kMaxMonthlyLogReturn;
    }
  }
  EXPECT_GT(clamped, 0);  // The bounds were reached, and held.
}

TEST(PortfolioMarket, MalformedParametersAreRefusedByName) {
  const auto error = [](MarketParameters p) {
    const StatusOr<CalibratedMarket> market = CalibrateMarket(p);
    return market.ok() ? std::string("accepted") : market.message();
  };
  MarketParameters p = DefaultMarketParameters();
  p.correlation[2][3] = 0.5;  // No longer symmetric.
  EXPECT_NE(error(p).find("correlation: not symmetric"), std::string::npos) << error(p);
  p = DefaultMarketParameters();
  p.correlation[2][3] = p.correlation[3][2] = -0.9;  // Equities-property -0.9 with both 0.3+ to crypto... and 0.6 to bonds.
  p.correlation[2][4] = p.correlation[4][2] = 0.9;
  p.correlation[3][4] = p.correlation[4][3] = 0.9;
  EXPECT_NE(error(p).find("correlation: not positive definite"), std::string::npos) << error(p);
  p = DefaultMarketParameters();
  p.stress_mean[2] = -5.0;  // A regime gap alone beyond the long-run volatility.
  EXPECT_EQ(error(p).rfind("stress_mean:", 0), 0u) << error(p);
  p = DefaultMarketParameters();
  p.volatility.pop_back();
  EXPECT_EQ(error(p).rfind("volatility: needs 5 values", 0), 0u) << error(p);
  p = DefaultMarketParameters();
  p.tail_dof = 2;
  EXPECT_EQ(error(p).rfind("tail_dof:", 0), 0u) << error(p);
  p = DefaultMarketParameters();
  p.stress_correlation[2][3] = p.stress_correlation[3][2] = 0.0;  // Calm would need an indefinite correlation.
  p.correlation[2][3] = p.correlation[3][2] = 0.95;
  p.correlation[2][4] = p.correlation[4][2] = 0.95;
  p.correlation[3][4] = p.correlation[4][3] = 0.95;
  const std::string message = error(p);
  EXPECT_TRUE(message.rfind("correlation:", 0) == 0) << message;
}

// --- The returns table ----------------------------------------------------

const std::vector<std::string> kFive = {"cash", "bonds", "equities", "property", "crypto"};

std::string Table(int rows) {
  std::string text = "month,cash,bonds,equities,property,crypto\n";
  for (int r = 0; r < rows; ++r) text += fmt::format("2000-{:02d},0.003,0.004,0.01,0.008,{}\n", r % 12 + 1, 0.001 * r);
  return text;
}

TEST(PortfolioReturnsTable, ReadsColumnsByNameInAnyOrderAndIgnoresOthers) {
  const StatusOr<ReturnsTable> table =
      ParseReturnsCsv("date,crypto,equities,cash,property,bonds\n2001-01,0.5,0.02,0.001,-0.01,0.003\n"
                      "# a comment\n\n2001-02,-0.25,-0.03,0.002,0.0,0.004\n",
                      "t.csv", kFive);
  ASSERT_TRUE(table.ok()) << table.message();
  ASSERT_EQ(table->rows, 2);
  EXPECT_EQ(table->gross, (std::vector<double>{1.001, 1.003, 1.02, 0.99, 1.5, 1.002, 1.004, 0.97, 1.0, 0.75}));
  EXPECT_EQ(table->lines, (std::vector<int>{2, 5}));
}

// Issue 33, class 12: what spreadsheets write is read as they mean it. A
// byte-order mark was part of the first column's name ("no column for asset
// class \"cash\" (the header has: cash, ...)"), and +0.01 and 1e-400 were
// "not a finite number".
TEST(PortfolioReturnsTable, ReadsAByteOrderMarkAPlusSignAndAnUnderflowAsASpreadsheetMeansThem) {
  const StatusOr<ReturnsTable> table =
      ParseReturnsCsv("\xEF\xBB\xBF" "cash,bonds,equities,property,crypto\n+0.01,1e-400,-1e-400,0.02,+0\n", "b.csv", kFive);
  ASSERT_TRUE(table.ok()) << table.message();
  EXPECT_EQ(table->gross, (std::vector<double>{1.01, 1.0, 1.0, 1.02, 1.0}));
}

TEST(PortfolioReturnsTable, EveryDamageIsNamedWithTheFileLineAndColumn) {
  const auto error = [](const std::string& text) {
    const StatusOr<ReturnsTable> table = ParseReturnsCsv(text, "r.csv", kFive);
    return table.ok() ? std::string("accepted") : table.message();
  };
  EXPECT_EQ(error("cash,bonds,equities,crypto\n0,0,0,0\n"),
            "r.csv line 1: no column for asset class \"property\" (the header has: cash, bonds, equities, crypto)");
  EXPECT_EQ(error("cash,bonds,equities,property,crypto\n0,0,nan,0,0\n"),
            "r.csv line 2, column \"equities\": \"nan\" is not a finite number");
  EXPECT_EQ(error("cash,bonds,equities,property,crypto\n0,0,0,0,0\n0,0,0,,0\n"),
            "r.csv line 3, column \"property\": \"\" is not a finite number");
  EXPECT_EQ(error("cash,bonds,equities,property,crypto\n0,0,0,0\n"), "r.csv line 2: 4 fields, the header has 5");
  EXPECT_NE(error("cash,bonds,equities,property,crypto\n0,0,-1,0,0\n").find("line 2, column \"equities\": a monthly "
                                                                           "return of -1 is outside (-1, 10]"),
            std::string::npos);
  EXPECT_NE(error("cash,bonds,equities,property,crypto\n0,0,12.5,0,0\n").find("decimal fractions"), std::string::npos);
  EXPECT_EQ(error("cash,bonds,equities,property,crypto\n0,0,1e999,0,0\n"),
            "r.csv line 2, column \"equities\": \"1e999\" is larger than a double can hold");
  EXPECT_EQ(error("cash,bonds,equities,property,crypto\n0,0,+-0.01,0,0\n"),
            "r.csv line 2, column \"equities\": \"+-0.01\" is not a finite number");
  EXPECT_EQ(error("cash,bonds,equities,property,crypto\n0,0,0.01x,0,0\n"),
            "r.csv line 2, column \"equities\": \"0.01x\" is not a finite number");
  EXPECT_EQ(error(""), "r.csv: empty: expected a header naming the asset classes");
  EXPECT_EQ(error("cash,bonds,equities,property,crypto\n"), "r.csv: a header but no rows of returns");
  EXPECT_EQ(error("cash,cash,bonds,equities,property,crypto\n"), "r.csv line 1: column \"cash\" appears twice");
  EXPECT_EQ(error(std::string("cash,bonds,equities,property,crypto\n0,0,0\0,0,0\n", 44)),
            "r.csv line 2: holds a NUL byte: not a text table");
}

std::string PortfolioConfigText(const std::string& env_extra, int agents = 1) {
  std::string text = "name = \"t\"\nseed = 3\n[env]\nkind = \"portfolio\"\n" + env_extra + "\n";
  for (int i = 0; i < agents; ++i) text += "[[agents]]\nprior = [0.1, 0.3, 0.2, 0.4, 0.0]\n";
  text += "[train]\niterations = 2\nsteps_per_iteration = 16\n[algo]\nbatch_size = 8\nhidden_width = 8\n";
  return text;
}

// Issue 33, class 12: a relative returns_csv is read from the working
// directory and kept absolute, so the run's config.toml names the same
// table when eval or a resume starts from anywhere else.
TEST(PortfolioReturnsTable, ARelativeTableIsKeptAbsoluteSoTheRunsConfigServesFromAnyDirectory) {
  testing::TempDir dir;
  WriteAll(dir / "returns.csv", Table(60));
  const std::filesystem::path before = std::filesystem::current_path();
  std::filesystem::current_path(std::string(dir / ""));
  StatusOr<RunConfig> config =
      ParseRunConfig(PortfolioConfigText("returns_csv = \"returns.csv\"\nblock_months = 6"), "c.toml");
  std::filesystem::current_path(std::filesystem::temp_directory_path());
  ASSERT_TRUE(config.ok()) << config.message();
  const std::string stored = RunConfigToToml(*config);
  EXPECT_NE(stored.find("returns_csv = \"" + (dir / "returns.csv") + "\""), std::string::npos) << stored;
  const StatusOr<RunConfig> elsewhere = ParseRunConfig(stored, "run/config.toml");
  std::filesystem::current_path(before);
  EXPECT_TRUE(elsewhere.ok()) << elsewhere.message();
}

TEST(PortfolioReturnsTable, AConfigNamesTheFileAndTheKeyWhenTheTableCannotServe) {
  testing::TempDir dir;
  const std::string path = dir / "returns.csv";
  WriteAll(path, Table(30));
  // 30 months: 22 for training and 8 for evaluation, fewer than a block of 12.
  StatusOr<RunConfig> config = ParseRunConfig(PortfolioConfigText("returns_csv = " + Quote(path)), "c.toml");
  ASSERT_FALSE(config.ok());
  EXPECT_NE(config.message().find("'env.returns_csv': " + path + " has 30 months: 22 for training and 8 for evaluation"),
            std::string::npos)
      << config.message();
  EXPECT_NE(config.message().find("env.block_months = 12"), std::string::npos);
  config = ParseRunConfig(PortfolioConfigText("returns_csv = " + Quote(path) + "\nblock_months = 6"), "c.toml");
  ASSERT_TRUE(config.ok()) << config.message();

  config = ParseRunConfig(PortfolioConfigText("returns_csv = " + Quote(dir / "missing.csv")), "c.toml");
  ASSERT_FALSE(config.ok());
  EXPECT_NE(config.message().find("'env.returns_csv' (line 5, column 15): " + (dir / "missing.csv")),
            std::string::npos)
      << config.message();

  WriteAll(path, "cash,bonds,equities,property\n0,0,0,0\n");
  config = ParseRunConfig(PortfolioConfigText("returns_csv = " + Quote(path)), "c.toml");
  ASSERT_FALSE(config.ok());
  EXPECT_NE(config.message().find(path + " line 1: no column for asset class \"crypto\""), std::string::npos)
      << config.message();
}

TEST(PortfolioReturnsTable, ARunCannotMoveToAChangedTable) {
  testing::TempDir dir;
  const std::string path = dir / "returns.csv";
  WriteAll(path, Table(120));
  StatusOr<RunConfig> config = ParseRunConfig(PortfolioConfigText("returns_csv = " + Quote(path)), "c.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  // The resolved config names the table's hash and reads back while the file is unchanged.
  const std::string resolved = RunConfigToToml(*config);
  EXPECT_NE(resolved.find("returns_csv_xxh64 = \""), std::string::npos);
  ASSERT_TRUE(ParseRunConfig(resolved, "resolved.toml").ok());
  WriteAll(path, Table(121));
  const StatusOr<RunConfig> changed = ParseRunConfig(resolved, "resolved.toml");
  ASSERT_FALSE(changed.ok());
  EXPECT_NE(changed.message().find("'env.returns_csv_xxh64': " + path + " has changed since this config was written"),
            std::string::npos)
      << changed.message();
}

// --- The month's accounting -----------------------------------------------

MonthRules TestRules(const std::vector<double>& costs, double fee, double rate) {
  MonthRules rules;
  rules.transaction_costs = costs;
  rules.monthly_fee = fee;
  rules.monthly_borrowing_rate = rate;
  return rules;
}

std::vector<double> RandomWeights(Rng& rng, int k) {
  std::vector<double> w(static_cast<size_t>(k));
  double total = 0;
  for (double& x : w) total += x = rng.Uniform() < 0.3 ? 0.0 : -std::log(1.0 - rng.Uniform());
  if (total == 0) w[0] = total = 1;
  for (double& x : w) x /= total;
  return w;
}

TEST(PortfolioAccounting, EveryDollarInAndOutIsAccountedForToTheCent) {
  Rng rng(11);
  const std::vector<double> costs = {0.0, 0.001, 0.001, 0.002, 0.005};
  const MonthRules rules = TestRules(costs, 0.005 / 12, 0.10 / 12);
  std::vector<double> holdings = {5000, 20000, 30000, 40000, 5000};
  double debt = 0;
  int deficits = 0, borrowed = 0, repaid = 0;
  for (int month = 0; month < 100000; ++month) {
    std::vector<double> gross(5);
    for (double& g : gross) g = std::exp(0.08 * rng.Normal());
    const std::vector<double> targets = RandomWeights(rng, 5);
    const double income = 1000 * rng.Uniform();
    const double spending = rng.Uniform() < 0.05 ? 200000 * rng.Uniform() : 900 * rng.Uniform();
    double held_before = 0;
    for (double h : holdings) held_before += h;
    const double debt_before = debt;
    const MonthOutcome o = AdvanceMonth(holdings, debt, gross, targets, income, spending, rules);
    // What was invested after the flows and the costs earns the month's returns.
    const double invested = held_before + income - spending - o.repaid - o.costs;
    double gain = 0;
    if (invested > 0) {
      for (int j = 0; j < 5; ++j) gain += targets[j] * invested * (gross[j] - 1);
    }
    // The identity: every dollar in (income, the market's gain) and out (the
    // bill, interest, costs, fee) accounted for.
    const double expected =
        held_before - debt_before - o.interest + income - spending - o.costs - o.fee + gain;
    ASSERT_NEAR(o.wealth_after, expected, 0.005) << "month " << month;
    ASSERT_EQ(o.spending, spending);  // Always paid.
    ASSERT_NEAR(o.interest, debt_before * rules.monthly_borrowing_rate, 1e-9 * (1 + debt_before));
    double held = 0;
    for (double h : holdings) {
      ASSERT_GE(h, 0.0);
      held += h;
    }
    ASSERT_NEAR(o.fee, held / (1 - rules.monthly_fee) * rules.monthly_fee, 1e-9 * (1 + held));
    ASSERT_NEAR(held - debt, o.wealth_after, 1e-6 * (1 + held + debt));
    ASSERT_GE(debt, 0.0);
    ASSERT_FALSE(debt > 0 && held > 0) << "debt is repaid before anything is held again, month " << month;
    if (held > 0) {
      // Rebalanced exactly to the targets, which then earned the month's returns.
      double drifted = 0;
      for (int j = 0; j < 5; ++j) drifted += targets[j] * gross[j];
      for (int j = 0; j < 5; ++j) ASSERT_NEAR(holdings[j] / held, targets[j] * gross[j] / drifted, 1e-12);
    }
    deficits += income < spending;
    borrowed += o.borrowed > 0;
    repaid += o.repaid > 0;
    if (held - debt < 1000 && rng.Uniform() < 0.05) {  // Start over now and then, so debt is both made and repaid.
      holdings = {5000, 20000, 30000, 40000, 5000};
      debt = 0;
    }
  }
  EXPECT_GT(deficits, 1000);
  EXPECT_GT(borrowed, 100);
  EXPECT_GT(repaid, 100);
}

TEST(PortfolioAccounting, CostsFeesAndDebtAreWhatTheRulesSay) {
  const std::vector<double> flat(2, 1.0);
  // Everything from cash into equities at 1%: 1000 traded in, 1000 out, 10 paid.
  std::vector<double> holdings = {1000, 0};
  double debt = 0;
  MonthOutcome o = AdvanceMonth(holdings, debt, flat, std::vector<double>{0, 1}, 0, 0, TestRules({0, 0.01}, 0, 0));
  EXPECT_DOUBLE_EQ(o.costs, 10.0);
  EXPECT_DOUBLE_EQ(holdings[1], 990.0);
  EXPECT_DOUBLE_EQ(o.turnover, 1.0);
  // The fee: 0.1% of 10000.
  holdings = {10000, 0};
  o = AdvanceMonth(holdings, debt, flat, std::vector<double>{1, 0}, 0, 0, TestRules({0, 0}, 0.001, 0));
  EXPECT_DOUBLE_EQ(o.fee, 10.0);
  EXPECT_DOUBLE_EQ(holdings[0], 9990.0);
  EXPECT_DOUBLE_EQ(o.turnover, 0.0);
  // A bill of 500 against 100 held and no income: 400 borrowed (equities sold at 1%: 1 more).
  holdings = {0, 100};
  o = AdvanceMonth(holdings, debt, flat, std::vector<double>{1, 0}, 0, 500, TestRules({0, 0.01}, 0, 0.01));
  EXPECT_DOUBLE_EQ(o.borrowed, 401.0);
  EXPECT_DOUBLE_EQ(debt, 401.0);
  EXPECT_DOUBLE_EQ(o.wealth_after, -401.0);
  // Next month: 1% interest, then 1000 of income repays all of it before 590 is invested.
  o = AdvanceMonth(holdings, debt, flat, std::vector<double>{1, 0}, 1000, 0, TestRules({0, 0.01}, 0, 0.01));
  EXPECT_DOUBLE_EQ(o.interest, 4.01);
  EXPECT_DOUBLE_EQ(o.repaid, 405.01);
  EXPECT_DOUBLE_EQ(debt, 0.0);
  EXPECT_NEAR(holdings[0], 1000 - 405.01, 1e-9);
}

TEST(PortfolioAccounting, TheObjectiveAndItsInverseAgree) {
  for (double r : {0.5, 1.0, 2.0, 5.0}) {
    for (double k : {0.0, 1.0, 3.0}) {
      const Objective u{ObjectiveKind::kCrraGoal, r, k, 0.01};
      for (double x : {-2.0, -0.1, 0.005, 0.3, 0.99, 1.0, 1.5, 40.0}) {
        if (k == 0 && x < 0.01) continue;  // Flat below the floor: no inverse to hit.
        EXPECT_NEAR(u.Inverse(u(x)), x, 1e-6 * (1 + std::abs(x))) << r << " " << k << " " << x;
      }
      EXPECT_GT(u(1.2), u(1.0));
      if (k > 0) {
        EXPECT_GT(u(-1.0), u(-2.0)) << "debt below the floor still costs";
      }
      // The kink: the slope just below the goal exceeds the slope just above by shortfall_aversion.
      const double h = 1e-6;
      EXPECT_NEAR((u(1.0) - u(1.0 - h)) / h - (u(1.0 + h) - u(1.0)) / h, k, 1e-3);
    }
  }
  const Objective goal{ObjectiveKind::kGoalProbability, 2.0, 1.0, 0.01};
  EXPECT_EQ(goal(1.0), 1.0);
  EXPECT_EQ(goal(0.999), 0.0);
  EXPECT_TRUE(std::isnan(goal.Inverse(0.5)));
}

// --- The environment -------------------------------------------------------

StatusOr<RunConfig> Preset(const std::string& name) {
  return LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/" + name);
}

const PortfolioConfig& ConfigOf(const RunConfig& config) { return *PortfolioConfigOf(*config.env); }

std::vector<float> RandomAllocations(Rng& rng, int agents, int k) {
  std::vector<float> weights;
  for (int i = 0; i < agents; ++i) {
    for (double w : RandomWeights(rng, k)) weights.push_back(static_cast<float>(w));
  }
  return weights;
}

TEST(PortfolioEnvironment, EveryMonthAddsUpToTheCentInRealTermsThroughAWholeEpisode) {
  for (const char* preset : {"advisors.toml", "household.toml"}) {
    const StatusOr<RunConfig> config = Preset(preset);
    ASSERT_TRUE(config.ok()) << config.message();
    EXPECT_EQ(config->env->spec().action_kind, ActionKind::kSimplex);
    PortfolioEnv env(ConfigOf(*config), false);
    env.Reset(5);
    Rng rng(3);
    const int n = config->env->spec().num_agents;
    double index_growth = 0;
    for (int episode = 0; episode < 20; ++episode) {
      while (!env.done()) {
        std::vector<std::vector<double>> before;
        std::vector<double> debt_before;
        for (int p = 0; p < env.config().num_portfolios(); ++p) {
          before.emplace_back(env.holdings(p).begin(), env.holdings(p).end());
          debt_before.push_back(env.debt(p));
        }
        const double index_before = env.price_index();
        env.StepAllocations(RandomAllocations(rng, n, 5));
        ASSERT_NEAR(env.price_index(), index_before * env.last_inflation_gross(), 1e-12 * env.price_index());
        for (int p = 0; p < env.config().num_portfolios(); ++p) {
          const MonthOutcome& o = env.last_outcome(p);
          const CustomerConfig& c = env.config().customers[p];
          // Income is real: in the month's money it is the index times the config's.
          ASSERT_NEAR(o.income, c.income * env.price_index(), 1e-9 * o.income);
          double held_before = 0;
          for (double h : before[p]) held_before += h;
          const double invested = held_before + o.income - o.spending - o.repaid - o.costs;
          double gain = 0;
          for (int j = 0; j < 5; ++j) {
            if (invested > 0) gain += env.last_targets(p)[j] * invested * (env.last_gross_returns()[j] - 1);
          }
          const double expected = held_before - debt_before[p] * (1 + 0.10 / 12) + o.income - o.spending - o.costs -
                                  o.fee + gain;
          ASSERT_NEAR(env.wealth(p), expected, 0.005) << preset << " month " << env.month();
          ASSERT_NEAR(env.real_wealth(p), env.wealth(p) / env.price_index(), 1e-9 * (1 + std::abs(env.wealth(p))));
        }
      }
      EXPECT_EQ(env.month(), 120);
      EXPECT_TRUE(env.all_terminated()) << "the horizon is terminal: nothing after it is bootstrapped";
      EXPECT_FALSE(env.truncated());
      index_growth += std::log(env.price_index()) / 10.0;
      env.ResetNext();
    }
    // About 3% a year of inflation, as the market's default says.
    EXPECT_NEAR(index_growth / 20, 0.03, 0.01) << preset;
  }
}

TEST(PortfolioEnvironment, TheRewardTelescopesToTheObjectiveOfRealTerminalNetWorth) {
  const StatusOr<RunConfig> config = Preset("advisors.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  PortfolioEnv env(ConfigOf(*config), false);
  env.Reset(9);
  Rng rng(4);
  std::vector<double> sums(3, 0.0);
  std::vector<double> initial;
  for (int i = 0; i < 3; ++i) initial.push_back(env.real_wealth(i) / env.config().customers[i].goal);
  while (!env.done()) {
    env.StepAllocations(RandomAllocations(rng, 3, 5));
    for (int i = 0; i < 3; ++i) sums[i] += env.rewards()[i];
  }
  for (int i = 0; i < 3; ++i) {
    const double terminal = env.real_wealth(i) / env.config().customers[i].goal;
    const double expected = env.objective(i)(terminal) - env.objective(i)(initial[i]);
    EXPECT_NEAR(sums[i], expected, 1e-4 * (1 + std::abs(expected))) << i;  // Float rewards summed.
  }
}

TEST(PortfolioEnvironment, AClassIsTheVertexAllInIt) {
  const StatusOr<RunConfig> config = Preset("household.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  PortfolioEnv a(ConfigOf(*config), false), b(ConfigOf(*config), false);
  a.Reset(2);
  b.Reset(2);
  while (!a.done()) {
    const int x = a.month() % 5, y = (a.month() * 3) % 5;
    a.Step(std::vector<int>{x, y});
    std::vector<float> vertices(10, 0.0f);
    vertices[static_cast<size_t>(x)] = 1.0f;
    vertices[static_cast<size_t>(5 + y)] = 1.0f;
    b.StepAllocations(vertices);
    ASSERT_EQ(a.state(), b.state());
    // The household's targets are the mean of its advisors'.
    EXPECT_DOUBLE_EQ(a.last_targets(0)[static_cast<size_t>(x)], x == y ? 1.0 : 0.5);
  }
}

// The first month's returns of a path identify it.
std::vector<double> FirstMonth(PortfolioEnv& env) {
  env.Step(std::vector<int>(static_cast<size_t>(env.spec().num_agents), 0));
  return {env.last_gross_returns().begin(), env.last_gross_returns().end()};
}

TEST(PortfolioEnvironment, EvaluationNeverMeetsATrainingPath) {
  const StatusOr<RunConfig> config = Preset("advisors.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  PortfolioEnv training(ConfigOf(*config), false);
  PortfolioEnv evaluation(ConfigOf(*config), true);
  std::set<std::vector<double>> training_paths;
  for (uint64_t seed = 0; seed < 2000; ++seed) {
    training.Reset(seed);
    training_paths.insert(FirstMonth(training));
  }
  ASSERT_EQ(training_paths.size(), 2000u);
  for (uint64_t seed = 0; seed < 2000; ++seed) {
    evaluation.Reset(seed);
    EXPECT_EQ(training_paths.count(FirstMonth(evaluation)), 0u) << "seed " << seed;
  }
  // The definition gives evaluation its own kind of environment.
  EXPECT_FALSE(dynamic_cast<PortfolioEnv&>(*config->env->Make()).evaluation());
  EXPECT_TRUE(dynamic_cast<PortfolioEnv&>(*config->env->MakeForEvaluation()).evaluation());
}

TEST(PortfolioEnvironment, ATableIsSplitIntoTrainingAndEvaluationMonths) {
  testing::TempDir dir;
  const std::string path = dir / "returns.csv";
  // Row r's crypto return is r / 1000: every drawn month says which row it is.
  WriteAll(path, Table(200));
  const StatusOr<RunConfig> config =
      ParseRunConfig(PortfolioConfigText("returns_csv = " + Quote(path) + "\nblock_months = 6\nreturn_lookback = 0"),
                     "c.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  ASSERT_EQ(ConfigOf(*config).training_rows(), 150);
  for (bool evaluation : {false, true}) {
    PortfolioEnv env(ConfigOf(*config), evaluation);
    env.Reset(1);
    std::set<int> rows;
    for (int episode = 0; episode < 40; ++episode) {
      int previous = -1, in_block = 0;
      while (!env.done()) {
        env.Step(std::vector<int>{0});
        const int row = static_cast<int>(std::lround((env.last_gross_returns()[4] - 1.0) * 1000));
        rows.insert(row);
        // Within a block of 6 the rows are consecutive.
        if (in_block > 0) {
          ASSERT_EQ(row, previous + 1);
        }
        in_block = (in_block + 1) % 6;
        previous = row;
      }
      env.ResetNext();
    }
    EXPECT_GE(*rows.begin(), evaluation ? 150 : 0);
    EXPECT_LE(*rows.rbegin(), evaluation ? 199 : 149);
    EXPECT_GT(rows.size(), evaluation ? 45u : 140u);  // Every row of the range is reached.
  }
}

TEST(PortfolioEnvironment, ACheckpointedEpisodeContinuesExactlyAndDamageIsRefused) {
  const StatusOr<RunConfig> config = Preset("household.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  PortfolioEnv a(ConfigOf(*config), false), b(ConfigOf(*config), false);
  a.Reset(4);
  for (int t = 0; t < 37; ++t) a.Step(std::vector<int>{t % 5, (t * 3) % 5});
  ByteWriter out;
  a.Save(out);
  ByteReader in(out.bytes(), 0, "env");
  ASSERT_TRUE(b.Load(in).ok());
  for (int episode = 0; episode < 3; ++episode) {
    while (!a.done()) {
      a.Step(std::vector<int>{1, 2});
      b.Step(std::vector<int>{1, 2});
      ASSERT_EQ(std::vector<float>(a.observations().begin(), a.observations().end()),
                std::vector<float>(b.observations().begin(), b.observations().end()));
      ASSERT_EQ(a.rewards()[0], b.rewards()[0]);
    }
    a.ResetNext();
    b.ResetNext();
  }
  const PortfolioState good = a.state();
  const auto refused = [&](PortfolioState s, const std::string& expected) {
    const Status status = b.RestoreState(s);
    EXPECT_FALSE(status.ok());
    EXPECT_NE(status.message().find(expected), std::string::npos) << status.message();
    EXPECT_EQ(b.state(), good);  // Unchanged.
  };
  ASSERT_TRUE(b.RestoreState(good).ok());
  PortfolioState s = good;
  s.month = 121;
  refused(s, "month 121 outside 0..120");
  s = good;
  s.regime = 2;
  refused(s, "regime 2");
  s = good;
  s.holdings[3] = -1;
  refused(s, "the holdings holds -1");
  s = good;
  s.debt[0] = std::nan("");
  refused(s, "the debt holds nan");
  s = good;
  s.price_index = 0;
  refused(s, "the price index is 0");
  s = good;
  s.upcoming.pop_back();
  refused(s, "the upcoming spending has 2 values, expected 3");
  s = good;
  s.history[0] = std::nan("");
  refused(s, "the return history holds nan");
  s = good;
  s.rng = RngState{};
  refused(s, "generator");
}

TEST(PortfolioEnvironment, StepRefusesBadActionsBeforeAnythingMoves) {
  const StatusOr<RunConfig> config = Preset("household.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  PortfolioEnv env(ConfigOf(*config), false);
  const PortfolioState before = env.state();
  EXPECT_THROW(env.Step(std::vector<int>{1}), std::invalid_argument);
  EXPECT_THROW(env.Step(std::vector<int>{1, 5}), std::out_of_range);
  EXPECT_THROW(env.Step(std::vector<int>{-1, 0}), std::out_of_range);
  std::vector<float> weights(10, 0.2f);
  EXPECT_THROW(env.StepAllocations(std::span<const float>(weights).first(5)), std::invalid_argument);
  weights[3] = -0.1f;
  EXPECT_THROW(env.StepAllocations(weights), std::invalid_argument);
  weights[3] = std::nanf("");
  EXPECT_THROW(env.StepAllocations(weights), std::invalid_argument);
  weights[3] = 0.3f;  // The first agent's sum 1.1.
  try {
    env.StepAllocations(weights);
    ADD_FAILURE() << "weights summing to 1.1 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("agent 0's weights sum to 1.1"), std::string::npos) << e.what();
  }
  EXPECT_EQ(env.state(), before);
}

// imbue oracle: the market's figures, each prior as a fixed mix, and per
// customer the constrained optimum beside its fixed mix in the same model,
// which the optimum can only equal or beat.
TEST(PortfolioOracle, ReportsTheOptimumBesideTheFixedMixPerCustomer) {
  const StatusOr<RunConfig> config = ParseRunConfig(
      PortfolioConfigText("horizon_months = 6\n[[env.customers]]\nname = \"tester\"\nrisk_aversion = 2.0"), "c.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  AnalysisContext context;
  context.priors = {config->agents[0].prior};
  const StatusOr<std::string> report = config->env->OracleReport(context);
  ASSERT_TRUE(report.ok()) << report.message();
  const size_t at = report->find("  tester: certainty equivalent ");
  ASSERT_NE(at, std::string::npos) << *report;
  double optimum = 0, clairvoyant = 0, fixed = 0;
  const std::string line = report->substr(at, report->find('\n', at) - at);
  ASSERT_EQ(std::sscanf(line.c_str() + line.find("equivalent") + 11, "%lf", &optimum), 1) << line;
  ASSERT_EQ(std::sscanf(line.c_str() + line.find("), ") + 3, "%lf", &clairvoyant), 1) << line;
  ASSERT_EQ(std::sscanf(line.c_str() + line.find("prior ") + 6, "%lf", &fixed), 1) << line;
  EXPECT_GE(optimum, fixed) << line;
  EXPECT_GE(clairvoyant, optimum - 1) << line;  // Printed to the unit.
}

// imbue eval --optimum: the constrained optimum's policy runs on the
// evaluation's paths beside the other baselines, within the character, and,
// deciding by month, wealth and the filtered regime, it beats a draw from the
// prior by far (its interval excludes a tie).
TEST(PortfolioOracle, TheOptimumsPolicyRunsAsABaselineWhenAskedFor) {
  const StatusOr<RunConfig> config = ParseRunConfig(
      PortfolioConfigText("horizon_months = 24\n[[env.customers]]\nrisk_aversion = 2.0"), "c.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  EvaluationOptions options;
  options.episodes = 200;
  options.policy = PolicyMode::kRandom;
  const std::vector<std::vector<double>> priors = {config->agents[0].prior};
  const StatusOr<Characterization> plain = CharacterizeBaseline(priors, *config->env, options);
  ASSERT_TRUE(plain.ok()) << plain.message();
  EXPECT_FALSE(plain->agents[0].environment["finance"]["strategies"].contains("optimum_policy"));
  options.costly_baselines = true;
  const StatusOr<Characterization> asked = CharacterizeBaseline(priors, *config->env, options);
  ASSERT_TRUE(asked.ok()) << asked.message();
  const nlohmann::json& strategies = asked->agents[0].environment["finance"]["strategies"];
  ASSERT_TRUE(strategies.contains("optimum_policy"));
  EXPECT_TRUE(strategies["optimum_policy"]["within_character"].get<bool>());
  const double optimum = strategies["optimum_policy"]["mean_objective"].get<double>();
  const double sampler = strategies["prior_sampler"]["mean_objective"].get<double>();
  EXPECT_GT(optimum, sampler);
  // The advisor here is the random vertex policy: the optimum's policy beats it, interval and all.
  EXPECT_LT(strategies["optimum_policy"]["advisor_minus_this"]["objective_high"].get<double>(), 0.0);
}

// --- The config -------------------------------------------------------------

TEST(PortfolioConfigReader, PresetsReadBackToTheSameConfig) {
  for (const char* preset : {"advisors.toml", "household.toml"}) {
    const StatusOr<RunConfig> config = Preset(preset);
    ASSERT_TRUE(config.ok()) << config.message();
    const std::string text = RunConfigToToml(*config);
    const StatusOr<RunConfig> again = ParseRunConfig(text, "again.toml");
    ASSERT_TRUE(again.ok()) << again.message();
    EXPECT_EQ(RunConfigToToml(*again), text);
    EXPECT_EQ(ConfigOf(*again).customers, ConfigOf(*config).customers);
  }
  const StatusOr<RunConfig> advisors = Preset("advisors.toml");
  EXPECT_EQ(ConfigOf(*advisors).customers[1].name, "adventurer");
  EXPECT_EQ(ConfigOf(*advisors).customers[1].spending, SpendingKind::kIrregular);
  // Weights, net worth, debt, 3 months of 5 returns and inflation, time left, 3 months of bills.
  EXPECT_EQ(advisors->env->spec().observation_sizes[0], 5 + 1 + 1 + 18 + 1 + 3);
}

// The history preset reads the shipped table from the repository's root, as
// its comment says: every evaluation episode is one real ten-year window of
// the table's last quarter.
TEST(PortfolioConfigReader, TheHistoryPresetReadsTheShippedTable) {
  const std::filesystem::path before = std::filesystem::current_path();
  std::filesystem::current_path(IMBUE_SOURCE_DIR);
  const StatusOr<RunConfig> config = LoadRunConfig("configs/advisors-history.toml");
  std::filesystem::current_path(before);
  ASSERT_TRUE(config.ok()) << config.message();
  const PortfolioConfig& c = ConfigOf(*config);
  ASSERT_TRUE(c.table);
  EXPECT_TRUE(c.table->has_inflation);
  EXPECT_EQ(c.block_months, c.horizon_months);
  EXPECT_GE(c.table->rows - c.training_rows(), c.horizon_months);
}

TEST(PortfolioConfigReader, MistakesAreNamedByKey) {
  const auto error = [](const std::string& env, int agents = 1) {
    const StatusOr<RunConfig> config = ParseRunConfig(PortfolioConfigText(env, agents), "c.toml");
    return config.ok() ? std::string("accepted") : config.message();
  };
  EXPECT_NE(error("mode = \"household\"").find("'env.mode': a household is managed by two or more advisors"),
            std::string::npos);
  EXPECT_NE(error("[[env.customers]]\nincome = 1\n[[env.customers]]\nincome = 2", 3).find("'env.customers'"),
            std::string::npos);
  EXPECT_NE(error("[[env.customers]]\nincom = 1").find("'env.customers[0].incom'"), std::string::npos)
      << error("[[env.customers]]\nincom = 1");
  EXPECT_NE(error("initial_weights = [0.5, 0.5, 0.5, 0, 0]").find("'env.initial_weights'"), std::string::npos);
  EXPECT_NE(error("liquidity_order = [\"cash\"]").find("'env.liquidity_order'"), std::string::npos);
  EXPECT_NE(error("rebalance_fraction = 0.03").find("'env.rebalance_fraction'"), std::string::npos);
  EXPECT_NE(error("[[env.customers]]\nunmet_penalty = 0.1").find("'env.customers[0].unmet_penalty'"),
            std::string::npos);
  EXPECT_NE(error("transaction_costs = [0, 0, 0, 0, 0.7]").find("'env.transaction_costs'"), std::string::npos);
  EXPECT_NE(error("objective = \"wealth\"").find("'env.objective'"), std::string::npos);
  EXPECT_NE(error("assets = [\"a\", \"b\"]").find("'env.market': the asset classes are not imbue's five defaults"),
            std::string::npos);
  EXPECT_NE(error("[env.market]\ntail_dof = 2").find("'env.market.tail_dof'"), std::string::npos);
  EXPECT_NE(error("[env.market]\ncorrelation = [[1, 0], [0, 1]]").find("'env.market.correlation'"), std::string::npos);
  const std::string indefinite =
      "[env.market]\ncorrelation = [[1,0,0,0,0],[0,1,0,0,0],[0,0,1,-0.9,0.9],[0,0,-0.9,1,0.9],[0,0,0.9,0.9,1]]";
  EXPECT_NE(error(indefinite).find("'env.market.correlation': not positive definite"), std::string::npos)
      << error(indefinite);
  EXPECT_NE(error("returns_csv = \"x.csv\"\n[env.market]\ntail_dof = 4").find("not both"), std::string::npos);
  EXPECT_NE(error("[[env.customers]]\nspending = \"lavish\"").find("'env.customers[0].spending'"), std::string::npos);
}


// Issue 33, class 7: a legal-looking config whose wealth outgrows what the
// environment (and a checkpoint) holds, or whose utility no critic can learn,
// is refused when read, naming its keys; a path that gets there anyway stops
// the environment, naming the month, instead of training on it.
TEST(PortfolioConfigReader, MarketsThatOutgrowTheEnvironmentAndUnlearnableUtilitiesAreRefused) {
  testing::TempDir dir;
  const std::string path = dir / "boom.csv";
  std::string boom = "month,cash,bonds,equities,property,crypto\n";
  for (int r = 0; r < 200; ++r) boom += fmt::format("2000-{:02d},10,10,10,10,10\n", r % 12 + 1);
  WriteAll(path, boom);
  StatusOr<RunConfig> config = ParseRunConfig(PortfolioConfigText("returns_csv = " + Quote(path) + "\nblock_months = 12"), "c.toml");
  ASSERT_FALSE(config.ok());
  EXPECT_NE(config.message().find("'env.returns_csv' (" + path + ") over 'env.horizon_months'"), std::string::npos)
      << config.message();

  const std::string explosive = "horizon_months = 1200\n[env.market]\nmean = [0.03, 0.045, 3.0, 0.085, 0.05]\n"
                                "stress_mean = [0.03, 0.045, 3.0, 0.085, 0.05]";
  config = ParseRunConfig(PortfolioConfigText(explosive), "c.toml");
  ASSERT_FALSE(config.ok());
  EXPECT_NE(config.message().find("'env.market.mean' over 'env.horizon_months' = 1200"), std::string::npos)
      << config.message();
  config = ParseRunConfig(PortfolioConfigText("horizon_months = 1200"), "c.toml");
  EXPECT_TRUE(config.ok()) << config.message();  // The default market over a century is fine.

  config = ParseRunConfig(PortfolioConfigText("[[env.customers]]\nrisk_aversion = 20"), "c.toml");
  ASSERT_FALSE(config.ok());
  EXPECT_NE(config.message().find("'env.customers[0].risk_aversion' = 20 with 'env.wealth_floor' = 0.01"),
            std::string::npos)
      << config.message();
  EXPECT_NE(config.message().find("at most 4"), std::string::npos) << config.message();
  config = ParseRunConfig(PortfolioConfigText("wealth_floor = 0.5\n[[env.customers]]\nrisk_aversion = 20"), "c.toml");
  EXPECT_TRUE(config.ok()) << config.message();

  // Past the reader (a table swapped in behind it, as a Python caller could):
  // the environment stops at the month the holdings pass its bound.
  WriteAll(path, Table(60));
  config = ParseRunConfig(PortfolioConfigText("returns_csv = " + Quote(path) + "\nblock_months = 12"), "c.toml");
  ASSERT_TRUE(config.ok()) << config.message();
  PortfolioConfig swapped = ConfigOf(*config);
  StatusOr<ReturnsTable> table = ParseReturnsCsv(boom, path, kFive);
  ASSERT_TRUE(table.ok()) << table.message();
  swapped.table = std::make_shared<const ReturnsTable>(*std::move(table));
  PortfolioEnv env(swapped, false);
  env.Reset(1);
  const std::vector<float> equities = {0, 0, 1, 0, 0};
  std::string message;
  for (int month = 0; month < swapped.horizon_months && message.empty(); ++month) {
    try {
      env.StepAllocations(equities);
    } catch (const std::runtime_error& error) {
      message = error.what();
    }
  }
  EXPECT_NE(message.find("holdings reached"), std::string::npos) << message;
  EXPECT_NE(message.find("in month"), std::string::npos) << message;
}

}  // namespace
}  // namespace imbue
