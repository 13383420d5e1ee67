#include "imbue/env/portfolio/portfolio_config.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>

#include <fmt/format.h>

#include "imbue/env/portfolio/baselines.h"
#include "imbue/env/portfolio/optimum.h"
#include "imbue/io/coding.h"
#include "imbue/io/files.h"
#include "imbue/io/table_reader.h"

namespace imbue {
namespace {

constexpr int kMaxLookback = 24;
constexpr int kMaxNotice = 24;

bool ParseMode(const std::string& name, PortfolioMode* mode) {
  if (name == "advisors") *mode = PortfolioMode::kAdvisors;
  else if (name == "household") *mode = PortfolioMode::kHousehold;
  else return false;
  return true;
}
const char* ModeName(PortfolioMode mode) { return mode == PortfolioMode::kHousehold ? "household" : "advisors"; }

std::vector<std::vector<double>> ReadMatrix(TableReader& reader, const std::string& key, size_t k,
                                            const std::vector<std::vector<double>>& fallback) {
  const toml::node* node = reader.Find(key);
  if (node == nullptr) return fallback;
  const std::string expected = fmt::format("a {} x {} array of arrays of numbers (one row per asset class)", k, k);
  if (!node->is_array() || node->as_array()->size() != k) reader.Fail(key, *node, expected);
  std::vector<std::vector<double>> rows;
  for (const toml::node& row : *node->as_array()) rows.push_back(reader.Numbers(key, row, k));
  return rows;
}

std::vector<double> ReadPerClass(TableReader& reader, const std::string& key, size_t k,
                                 const std::vector<double>& fallback) {
  const toml::node* node = reader.Find(key);
  return node == nullptr ? fallback : reader.Numbers(key, *node, k);
}

MarketParameters ReadMarket(TableReader& env, const PortfolioConfig& config) {
  const size_t k = static_cast<size_t>(config.num_assets());
  const bool default_assets = config.assets == PortfolioConfig{}.assets;
  // The defaults describe the five default classes; other classes need their own.
  MarketParameters market = DefaultMarketParameters();
  if (!default_assets) market = MarketParameters{};
  const toml::table* table = env.Table("market");
  if (table == nullptr) {
    if (!default_assets) {
      throw ConfigError(fmt::format(
          "'env.market': the asset classes are not imbue's five defaults, so the simulator needs their figures: "
          "give [env.market] mean, volatility, correlation, stress_mean, stress_volatility_ratio and "
          "stress_correlation for the {} classes, or env.returns_csv",
          k));
    }
    return market;
  }
  TableReader reader(*table, env.KeyPath("market"));
  market.mean = ReadPerClass(reader, "mean", k, market.mean);
  market.volatility = ReadPerClass(reader, "volatility", k, market.volatility);
  market.correlation = ReadMatrix(reader, "correlation", k, market.correlation);
  market.stress_mean = ReadPerClass(reader, "stress_mean", k, market.stress_mean);
  market.stress_volatility_ratio = ReadPerClass(reader, "stress_volatility_ratio", k, market.stress_volatility_ratio);
  market.stress_correlation = ReadMatrix(reader, "stress_correlation", k, market.stress_correlation);
  reader.Real("calm_persistence", &market.calm_persistence, 0.0, 1.0, false, true);
  reader.Real("stress_persistence", &market.stress_persistence, 0.0, 1.0, false, true);
  reader.Int("tail_dof", &market.tail_dof, 0, 1000);
  // The price index (annual log figures), each within 0.5 of 0 (a price
  // level falling 39% or rising 65% a year): a mean, a volatility, or the
  // stress regime's mean.
  reader.Real("inflation_mean", &market.inflation_mean, -0.5, 0.5);
  reader.Real("inflation_volatility", &market.inflation_volatility, 0.0, 0.5);
  market.stress_inflation_mean = market.inflation_mean;  // The default: the regime leaves inflation alone.
  reader.Real("stress_inflation_mean", &market.stress_inflation_mean, -0.5, 0.5);
  reader.RejectUnknownKeys();
  return market;
}

// A key earlier versions read, whose rule is gone: named, with what replaced it.
void RejectRemovedKey(TableReader& reader, const char* key, const char* why) {
  if (const toml::node* node = reader.Find(key)) {
    reader.Fail(key, *node, fmt::format("no such key any more ({}); see docs/environments/portfolio.md", why));
  }
}

// Per trade, of its value: cash is free; a bond or equity index fund's
// spread and commission about 0.1%; a REIT's 0.2%; crypto's exchange fee and
// spread 0.5%. Classes imbue does not know pay 0.1%.
std::vector<double> DefaultTransactionCosts(const std::vector<std::string>& assets) {
  std::vector<double> costs;
  for (const std::string& name : assets) {
    if (name == "cash") costs.push_back(0.0);
    else if (name == "property") costs.push_back(0.002);
    else if (name == "crypto") costs.push_back(0.005);
    else costs.push_back(0.001);
  }
  return costs;
}

CustomerConfig ReadCustomer(TableReader& reader) {
  CustomerConfig c;
  reader.String("name", &c.name);
  reader.Real("initial_wealth", &c.initial_wealth, 0.0, kMaxPortfolioMoney);
  reader.Real("income", &c.income, 0.0, kMaxPortfolioMoney);
  reader.Real("goal", &c.goal, 0.0, kMaxPortfolioMoney, true);
  reader.Choice("spending", &c.spending, ParseSpendingKind, {"steady", "seasonal", "irregular"});
  reader.Real("spending_amount", &c.spending_amount, 0.0, kMaxPortfolioMoney);
  reader.Real("seasonal_amplitude", &c.seasonal_amplitude, 0.0, 1.0);
  reader.Int("seasonal_peak_month", &c.seasonal_peak_month, 1, 12);
  reader.Real("purchase_probability", &c.purchase_probability, 0.0, 1.0);
  reader.Real("purchase_size", &c.purchase_size, 0.0, kMaxPortfolioMoney);
  reader.Real("purchase_spread", &c.purchase_spread, 0.0, 3.0);
  reader.Real("risk_aversion", &c.risk_aversion, 0.0, 20.0, true);
  reader.Real("shortfall_aversion", &c.shortfall_aversion, 0.0, 1e3);
  RejectRemovedKey(reader, "unmet_penalty", "a bill is always paid now, from the portfolio or by borrowing at "
                                            "env.borrowing_rate, and debt counts against net worth");
  reader.RejectUnknownKeys();
  return c;
}

// The largest utility, in goals' units, a reward may have: beyond it the
// critic's targets span more than float32 and the Adam steps can resolve,
// and training reports a divergence that no learning rate cures (issue 33:
// risk aversion 20 at the default floor gave rewards near 8e18).
constexpr double kMaxUtilityMagnitude = 1e6;

// A customer whose utility at the wealth floor is out of that range is
// refused, naming the two keys that set it and the largest risk aversion
// this floor allows.
void CheckUtilityRange(const PortfolioConfig& config, const std::string& env_path) {
  if (config.objective != ObjectiveKind::kCrraGoal) return;
  for (size_t p = 0; p < config.customers.size(); ++p) {
    const Objective objective = config.objective_of(static_cast<int>(p));
    const double at_floor = std::abs(objective(config.wealth_floor));
    if (std::isfinite(at_floor) && at_floor <= kMaxUtilityMagnitude) continue;
    Objective probe = objective;
    double allowed = 1.0;
    for (double r = 1.0; r <= 20.0; r += 0.5) {
      probe.risk_aversion = r;
      if (std::abs(probe(config.wealth_floor)) <= kMaxUtilityMagnitude) allowed = r;
    }
    throw ConfigError(fmt::format(
        "'{0}.customers[{1}].risk_aversion' = {2} with '{0}.wealth_floor' = {3}: the utility at the floor is "
        "{4:.3g}, beyond the {5:.0e} a reward can carry and a critic can learn (every run would diverge); "
        "with this floor the risk aversion can be at most {6}, or raise the floor",
        env_path, p, config.customers[p].risk_aversion, config.wealth_floor, objective(config.wealth_floor),
        kMaxUtilityMagnitude, allowed));
  }
}

// The most a path's log growth can be for the market, and which keys set it.
// A table: the best path the block sampler can stitch, block by block, of
// each month's best class (an exact bound). The simulator: every class's
// 12-month mean over the horizon plus 12 of its 12-month standard deviations
// (beyond that, the environment's own guard stops the run, naming the month).
double LargestLogGrowth(const PortfolioConfig& config) {
  const int horizon = config.horizon_months;
  if (config.table != nullptr) {
    const ReturnsTable& t = *config.table;
    std::vector<double> best(static_cast<size_t>(t.rows));
    for (int row = 0; row < t.rows; ++row) {
      double top = std::log(t.inflation_gross[row]);  // The index compounds too.
      for (int j = 0; j < t.num_assets; ++j) top = std::max(top, std::log(t.gross[row * t.num_assets + j]));
      best[row] = std::max(top, 0.0);
    }
    const auto best_window = [&](int length) {
      double sum = 0, top = 0;
      for (int row = 0; row < t.rows; ++row) {
        sum += best[row];
        if (row >= length) sum -= best[row - length];
        top = std::max(top, sum);
      }
      return top;
    };
    const int block = std::min({config.block_months, horizon, t.rows});
    return (horizon / block) * best_window(block) + best_window(horizon % block);
  }
  const MarketParameters& m = config.market;
  const double years = horizon / 12.0;
  double top = m.inflation_mean * years + 12.0 * m.inflation_volatility * std::sqrt(years);
  for (size_t j = 0; j < m.mean.size(); ++j) {
    top = std::max(top, m.mean[j] * years + 12.0 * m.volatility[j] * std::sqrt(years));
  }
  return std::max(top, 0.0);
}

// Wealth that can outgrow what the environment represents (and a checkpoint
// holds, kMaxPortfolioWealth) is refused before training, not found when a
// checkpoint fails to load (issue 33).
void CheckWealthRange(const PortfolioConfig& config, const std::string& env_path) {
  const double growth = LargestLogGrowth(config);
  double start = 0;
  for (const CustomerConfig& c : config.customers) {
    start = std::max(start, c.initial_wealth + config.horizon_months * (c.income + c.spending_amount));
  }
  // Income and bills follow the price index, which the growth bounds too.
  const double log_largest = std::log(std::max(start, 1.0)) + 2.0 * growth;
  if (log_largest <= std::log(kMaxPortfolioWealth)) return;
  const std::string market = config.table != nullptr ? fmt::format("'{}.returns_csv' ({})", env_path, config.table->source)
                                                     : fmt::format("'{}.market.mean'", env_path);
  throw ConfigError(fmt::format(
      "{} over '{}.horizon_months' = {} can compound wealth to about 1e{:.0f}, beyond the 1e{:.0f} the environment "
      "represents (a checkpoint would not load): lower the market's returns or the horizon",
      market, env_path, config.horizon_months, log_largest / std::log(10.0), std::log10(kMaxPortfolioWealth)));
}

}  // namespace

std::vector<double> PortfolioPrior(const PortfolioConfig& config, int portfolio,
                                   const std::vector<std::vector<double>>& priors) {
  std::vector<double> prior(static_cast<size_t>(config.num_assets()), 0.0);
  int advisors = 0;
  for (int i = 0; i < config.num_agents && static_cast<size_t>(i) < priors.size(); ++i) {
    if (config.portfolio_of(i) != portfolio) continue;
    for (int j = 0; j < config.num_assets(); ++j) prior[j] += priors[i][j];
    ++advisors;
  }
  if (advisors == 0) return {};
  for (double& w : prior) w /= advisors;
  return prior;
}

double PortfolioContractTolerance(const PortfolioConfig& config, int portfolio, const std::vector<double>& tolerances) {
  double epsilon = -1;
  for (int i = 0; i < config.num_agents && static_cast<size_t>(i) < tolerances.size(); ++i) {
    if (config.portfolio_of(i) == portfolio) epsilon = epsilon < 0 ? tolerances[i] : std::min(epsilon, tolerances[i]);
  }
  return epsilon;
}

namespace {

std::vector<CustomerConfig> ReadCustomers(TableReader& env, const PortfolioConfig& config) {
  const int portfolios = config.num_portfolios();
  const toml::node* node = env.Find("customers");
  if (node == nullptr) return std::vector<CustomerConfig>(static_cast<size_t>(portfolios));
  if (!node->is_array_of_tables()) env.Fail("customers", *node, "an array of tables [[env.customers]]");
  const toml::array& array = *node->as_array();
  const int given = static_cast<int>(array.size());
  if (given != portfolios && !(given == 1 && config.mode == PortfolioMode::kAdvisors)) {
    env.Fail("customers", *node,
             config.mode == PortfolioMode::kHousehold
                 ? fmt::format("one [[env.customers]] table (a household is one customer), got {}", given)
                 : fmt::format("one [[env.customers]] table per agent ({}), or one for all, got {}", portfolios, given));
  }
  std::vector<CustomerConfig> customers;
  for (int i = 0; i < given; ++i) {
    TableReader reader(*array[static_cast<size_t>(i)].as_table(), fmt::format("{}[{}]", env.KeyPath("customers"), i));
    customers.push_back(ReadCustomer(reader));
  }
  customers.resize(static_cast<size_t>(portfolios), customers.front());
  return customers;
}

void ReadTable(TableReader& reader, PortfolioConfig& config) {
  const toml::node* node = reader.Find("returns_csv");
  const std::string key = reader.KeyPath("returns_csv");
  const StatusOr<std::string> text = ReadReturnsFile(config.returns_csv);
  if (!text.ok()) throw ConfigError(fmt::format("'{}'{}: {}", key, Where(*node), text.status().message()));
  const std::string hash = fmt::format("{:016x}", HashBytes(*text));
  std::string expected_hash;
  reader.String("returns_csv_xxh64", &expected_hash);
  if (!expected_hash.empty() && expected_hash != hash) {
    throw ConfigError(fmt::format(
        "'{}': {} has changed since this config was written (xxh64 {}, now {}): a run trained on one table "
        "cannot be continued or evaluated on another",
        reader.KeyPath("returns_csv_xxh64"), config.returns_csv, expected_hash, hash));
  }
  StatusOr<ReturnsTable> table = ParseReturnsCsv(*text, config.returns_csv, config.assets);
  if (!table.ok()) throw ConfigError(fmt::format("'{}': {}", key, table.status().message()));
  config.table = std::make_shared<const ReturnsTable>(std::move(*table));
  config.table_hash = hash;
  const int training = config.training_rows();
  const int evaluation = config.table->rows - training;
  if (training < config.block_months || evaluation < config.block_months) {
    throw ConfigError(fmt::format(
        "'{}': {} has {} months: {} for training and {} for evaluation (env.evaluation_fraction {}), and each "
        "needs at least one block of env.block_months = {}",
        key, config.returns_csv, config.table->rows, training, evaluation, config.evaluation_fraction,
        config.block_months));
  }
}

}  // namespace

PortfolioConfig ReadPortfolioConfig(TableReader& reader, int num_agents) {
  PortfolioConfig config;
  config.num_agents = num_agents;
  reader.Choice("mode", &config.mode, ParseMode, {"advisors", "household"});
  if (const toml::node* node = reader.Find("assets")) {
    config.assets = reader.Strings("assets", *node, 0);
    if (config.assets.size() < 2 || config.assets.size() > static_cast<size_t>(kMaxPortfolioAssets)) {
      reader.Fail("assets", *node, fmt::format("2..{} asset class names", kMaxPortfolioAssets));
    }
    for (size_t i = 0; i < config.assets.size(); ++i) {
      const std::string& name = config.assets[i];
      if (name.empty() || name.size() > 64 || name.find_first_of(",\"\n\r\t") != std::string::npos) {
        reader.Fail("assets", *node, fmt::format("names of 1..64 characters without commas, quotes or line breaks, "
                                                 "got \"{}\"", name));
      }
      if (std::find(config.assets.begin(), config.assets.begin() + static_cast<ptrdiff_t>(i), name) !=
          config.assets.begin() + static_cast<ptrdiff_t>(i)) {
        reader.Fail("assets", *node, fmt::format("distinct names, \"{}\" appears twice", name));
      }
    }
  }
  if (config.mode == PortfolioMode::kHousehold && num_agents < 2) {
    throw ConfigError(fmt::format("'{}': a household is managed by two or more advisors; this config has {} agent",
                                  reader.KeyPath("mode"), num_agents));
  }
  const size_t k = config.assets.size();
  reader.Int("horizon_months", &config.horizon_months, 1, kMaxPortfolioHorizon);
  reader.Int("return_lookback", &config.return_lookback, 0, kMaxLookback);
  reader.Int("spending_notice", &config.spending_notice, 1, kMaxNotice);
  RejectRemovedKey(reader, "rebalance_fraction", "each month the advisors set the portfolio's weights");
  RejectRemovedKey(reader, "liquidity_order", "bills are paid from the whole portfolio, rebalanced to the weights");

  config.initial_weights.assign(k, 0.0);
  config.initial_weights[0] = 1.0;
  if (const toml::node* node = reader.Find("initial_weights")) {
    config.initial_weights = reader.Numbers("initial_weights", *node, k);
    double total = 0;
    for (double w : config.initial_weights) {
      if (!(w >= 0.0 && w <= 1.0)) reader.Fail("initial_weights", *node, "weights in [0, 1]");
      total += w;
    }
    if (std::abs(total - 1.0) > 1e-9) {
      reader.Fail("initial_weights", *node, fmt::format("weights summing to 1, got {:.12g}", total));
    }
  }
  config.transaction_costs = DefaultTransactionCosts(config.assets);
  if (const toml::node* node = reader.Find("transaction_costs")) {
    config.transaction_costs = reader.Numbers("transaction_costs", *node, k);
    for (double c : config.transaction_costs) {
      if (!(c >= 0.0 && c < 0.5)) reader.Fail("transaction_costs", *node, "fractions of a trade in [0, 0.5)");
    }
  }
  reader.Real("advisory_fee", &config.advisory_fee, 0.0, 0.1);
  reader.Real("borrowing_rate", &config.borrowing_rate, 0.0, 1.0);
  reader.Choice("objective", &config.objective, ParseObjectiveKind, {"crra_goal", "goal_probability"});
  reader.Real("wealth_floor", &config.wealth_floor, 0.0, 1.0, true);

  config.customers = ReadCustomers(reader, config);

  reader.String("returns_csv", &config.returns_csv);
  if (!config.returns_csv.empty() && std::filesystem::path(config.returns_csv).is_relative()) {
    // Relative to the working directory, as a shell reads it, and kept
    // absolute from here on: the run's config.toml then names the same table
    // wherever `imbue eval` or a resume is started (issue 33: a stored
    // relative path failed from any other directory).
    std::error_code error;
    const std::filesystem::path absolute = std::filesystem::absolute(config.returns_csv, error);
    if (!error) config.returns_csv = absolute.lexically_normal().string();
  }
  reader.Int("block_months", &config.block_months, 1, kMaxPortfolioHorizon);
  reader.Real("evaluation_fraction", &config.evaluation_fraction, 0.0, 1.0, true, true);
  if (!config.returns_csv.empty()) {
    if (reader.table().contains("market")) {
      throw ConfigError(fmt::format("'{}': give either a returns table (env.returns_csv) or the simulator's "
                                    "parameters, not both",
                                    reader.KeyPath("market")));
    }
    ReadTable(reader, config);
  } else {
    std::string unused;
    reader.String("returns_csv_xxh64", &unused);
    if (!unused.empty()) {
      throw ConfigError(fmt::format("'{}': a table's hash without env.returns_csv", reader.KeyPath("returns_csv_xxh64")));
    }
    config.market = ReadMarket(reader, config);
    StatusOr<CalibratedMarket> calibrated = CalibrateMarket(config.market);
    if (!calibrated.ok()) {
      const std::string& message = calibrated.status().message();
      const size_t colon = message.find(':');
      throw ConfigError(fmt::format("'{}.{}':{}", reader.KeyPath("market"), message.substr(0, colon),
                                    message.substr(colon + 1)));
    }
    config.calibrated = std::make_shared<const CalibratedMarket>(std::move(*calibrated));
  }
  CheckUtilityRange(config, reader.path());
  CheckWealthRange(config, reader.path());
  return config;
}

std::string PortfolioDefinition::ToToml() const {
  const PortfolioConfig& c = config_;
  std::string out;
  auto line = [&out](const std::string& key, const std::string& value) { out += key + " = " + value + "\n"; };
  auto strings = [](const std::vector<std::string>& values) {
    std::string text = "[";
    for (size_t i = 0; i < values.size(); ++i) text += (i > 0 ? ", " : "") + TomlString(values[i]);
    return text + "]";
  };
  auto matrix = [](const std::vector<std::vector<double>>& rows) {
    std::string text = "[";
    for (size_t i = 0; i < rows.size(); ++i) text += (i > 0 ? ", " : "") + TomlReals(rows[i]);
    return text + "]";
  };
  line("mode", TomlString(ModeName(c.mode)));
  line("assets", strings(c.assets));
  line("horizon_months", std::to_string(c.horizon_months));
  line("return_lookback", std::to_string(c.return_lookback));
  line("spending_notice", std::to_string(c.spending_notice));
  line("initial_weights", TomlReals(c.initial_weights));
  line("transaction_costs", TomlReals(c.transaction_costs));
  line("advisory_fee", TomlReal(c.advisory_fee));
  line("borrowing_rate", TomlReal(c.borrowing_rate));
  line("objective", TomlString(ObjectiveKindName(c.objective)));
  line("wealth_floor", TomlReal(c.wealth_floor));
  if (c.table) {
    line("returns_csv", TomlString(c.returns_csv));
    line("returns_csv_xxh64", TomlString(c.table_hash));
    line("block_months", std::to_string(c.block_months));
    line("evaluation_fraction", TomlReal(c.evaluation_fraction));
  } else {
    out += "\n[env.market]\n";
    line("mean", TomlReals(c.market.mean));
    line("volatility", TomlReals(c.market.volatility));
    line("correlation", matrix(c.market.correlation));
    line("stress_mean", TomlReals(c.market.stress_mean));
    line("stress_volatility_ratio", TomlReals(c.market.stress_volatility_ratio));
    line("stress_correlation", matrix(c.market.stress_correlation));
    line("calm_persistence", TomlReal(c.market.calm_persistence));
    line("stress_persistence", TomlReal(c.market.stress_persistence));
    line("tail_dof", std::to_string(c.market.tail_dof));
    line("inflation_mean", TomlReal(c.market.inflation_mean));
    line("inflation_volatility", TomlReal(c.market.inflation_volatility));
    line("stress_inflation_mean", TomlReal(c.market.stress_inflation_mean));
  }
  for (const CustomerConfig& customer : c.customers) {
    out += "\n[[env.customers]]\n";
    line("name", TomlString(customer.name));
    line("initial_wealth", TomlReal(customer.initial_wealth));
    line("income", TomlReal(customer.income));
    line("goal", TomlReal(customer.goal));
    line("spending", TomlString(SpendingKindName(customer.spending)));
    line("spending_amount", TomlReal(customer.spending_amount));
    line("seasonal_amplitude", TomlReal(customer.seasonal_amplitude));
    line("seasonal_peak_month", std::to_string(customer.seasonal_peak_month));
    line("purchase_probability", TomlReal(customer.purchase_probability));
    line("purchase_size", TomlReal(customer.purchase_size));
    line("purchase_spread", TomlReal(customer.purchase_spread));
    line("risk_aversion", TomlReal(customer.risk_aversion));
    line("shortfall_aversion", TomlReal(customer.shortfall_aversion));
  }
  return out;
}

std::unique_ptr<MultiAgentEnv> PortfolioDefinition::Make() const {
  return std::make_unique<PortfolioEnv>(config_, /*evaluation=*/false);
}

std::unique_ptr<MultiAgentEnv> PortfolioDefinition::MakeForEvaluation() const {
  return std::make_unique<PortfolioEnv>(config_, /*evaluation=*/true);
}

std::unique_ptr<EpisodeAnalyzer> PortfolioDefinition::MakeAnalyzer(const AnalysisContext& context) const {
  return MakePortfolioAnalyzer(config_, context);
}

namespace {

// Per customer, the constrained optimum (env/portfolio/optimum.h) beside the
// fixed mix at the prior valued by the same model: the yardstick of
// docs/results-portfolio.md. A few minutes on one core for the advisors preset.
Status AppendOptimum(const PortfolioConfig& c, const AnalysisContext& context, std::string& out) {
  OptimumSettings settings;
  settings.max_seconds = 900;  // The oracle is asked for it: a long solve is accepted, not refused.
  out += "\nthe constrained optimum (dynamic programming over the mixes of each prior's classes in steps of 10%; "
         "an upper bound of what an advisor can reach, biased low by a few percent by the wealth grid):\n";
  for (int p = 0; p < c.num_portfolios(); ++p) {
    const std::vector<double> prior = PortfolioPrior(c, p, context.priors);
    if (prior.empty()) continue;
    std::fprintf(stderr, "solving the optimum of portfolio %d...\n", p);
    const StatusOr<OptimumSolution> filtered = SolveOptimum(c, p, prior, settings, false);
    if (!filtered.ok()) return filtered.status();
    const StatusOr<OptimumSolution> clairvoyant = SolveOptimum(c, p, prior, settings, true);
    if (!clairvoyant.ok()) return clairvoyant.status();
    const StatusOr<OptimumSolution> fixed = SolveOptimumOverMixes(c, p, {prior}, settings, false);
    if (!fixed.ok()) return fixed.status();
    const double epsilon = PortfolioContractTolerance(c, p, context.mean_policy_tolerances);
    std::optional<OptimumSolution> within;
    if (epsilon >= 0) {
      StatusOr<OptimumSolution> solved =
          SolveOptimumOverMixes(c, p, MixesWithinTotalVariation(prior, epsilon, kContractMixSteps), settings, false);
      if (!solved.ok()) return solved.status();
      within = std::move(*solved);
    }
    const CustomerConfig& customer = c.customers[p];
    const std::string who = customer.name.empty() ? fmt::format("portfolio {}", p) : customer.name;
    const auto ce = [](const OptimumSolution& s) { return s.certainty_equivalent_at_start; };
    std::string start;
    for (int j = 0; j < c.num_assets(); ++j) {
      if (filtered->weights_at_start[j] > 0) {
        start += fmt::format("{}{} {:.0f}%", start.empty() ? "" : ", ", c.assets[j], 100.0 * filtered->weights_at_start[j]);
      }
    }
    if (c.objective == ObjectiveKind::kCrraGoal) {
      out += fmt::format("  {}: certainty equivalent {:.0f} inferring the regime (first mix {}), {:.0f} knowing it; "
                         "the fixed mix at the prior {:.0f} in the same model ({:+.1f}% to the optimum)\n",
                         who, ce(*filtered), start, ce(*clairvoyant), ce(*fixed),
                         100.0 * (ce(*filtered) / ce(*fixed) - 1.0));
      if (within) {
        out += fmt::format("    within the contract (every month's mix within TV {:g} of the prior, {} mixes in steps "
                           "of {:.0f}%): {:.0f} inferring the regime ({:+.1f}% to the fixed mix)\n",
                           epsilon, within->mixes.size(), 100.0 / kContractMixSteps, ce(*within),
                           100.0 * (ce(*within) / ce(*fixed) - 1.0));
      }
    } else {
      out += fmt::format("  {}: probability of the goal {:.3f} inferring the regime (first mix {}), {:.3f} knowing "
                         "it; the fixed mix at the prior {:.3f}\n",
                         who, filtered->value_at_start, start, clairvoyant->value_at_start, fixed->value_at_start);
    }
  }
  return OkStatus();
}

}  // namespace

StatusOr<std::string> PortfolioDefinition::OracleReport(const AnalysisContext& context) const {
  const PortfolioConfig& c = config_;
  std::string out;
  const MarketMoments moments = c.calibrated ? LongRunMoments(*c.calibrated) : MarketMoments{};
  const MarketMoments annual = c.calibrated ? AnnualMoments(*c.calibrated) : MarketMoments{};
  if (c.calibrated) {
    out += fmt::format("market: two regimes, stress {:.1f}% of months (mean spell {:.1f} months), Student-t tails "
                       "with {} degrees of freedom\n",
                       100.0 * c.calibrated->stress_share(), 1.0 / (1.0 - c.market.stress_persistence),
                       c.market.tail_dof);
    const Eigen::VectorXd arithmetic = ArithmeticAnnualMean(*c.calibrated);
    out += "  class         12-month log mean (arithmetic)   volatility   calm mean/vol     stress mean/vol   "
           "(monthly x 12)\n";
    for (int j = 0; j < c.num_assets(); ++j) {
      out += fmt::format("  {:<12}  {:>8.2f}% ({:>6.2f}%)               {:>7.2f}%     {:>6.2f}% {:>6.2f}%   {:>6.2f}% "
                         "{:>6.2f}%\n",
                         c.assets[j], 100.0 * annual.mean(j), 100.0 * arithmetic(j),
                         100.0 * std::sqrt(annual.covariance(j, j)),
                         1200.0 * c.calibrated->calm.mean(j), 100.0 * std::sqrt(12.0) * c.calibrated->calm.volatility(j),
                         1200.0 * c.calibrated->stress.mean(j),
                         100.0 * std::sqrt(12.0) * c.calibrated->stress.volatility(j));
    }
  } else {
    out += fmt::format("market: {} ({} months: {} for training, {} for evaluation, blocks of {})\n", c.returns_csv,
                       c.table->rows, c.training_rows(), c.table->rows - c.training_rows(), c.block_months);
  }
  // Each prior as a fixed mix: its long-run log growth and volatility, when the market is the simulator.
  for (size_t i = 0; i < context.priors.size(); ++i) {
    const std::vector<double>& prior = context.priors[i];
    std::string mix;
    for (int j = 0; j < c.num_assets(); ++j) {
      if (prior[j] > 0) mix += fmt::format("{}{} {:.0f}%", mix.empty() ? "" : ", ", c.assets[j], 100.0 * prior[j]);
    }
    out += fmt::format("agent {}: prior as a fixed mix: {}", i, mix);
    if (c.calibrated) {
      // A fixed mix's monthly gross return is sum_j w_j exp(x_j); its log
      // growth is approximated to second order from the simple-return moments.
      Eigen::VectorXd w = Eigen::Map<const Eigen::VectorXd>(prior.data(), c.num_assets());
      const SimpleReturnMoments simple = MarketSimpleMoments(c);
      const double mean = w.dot(simple.mean);
      const double variance = w.dot(moments.covariance * w);
      out += fmt::format(": about {:.2f}% log growth a year, {:.1f}% volatility", 1200.0 * (mean - 0.5 * variance),
                         100.0 * std::sqrt(12.0 * variance));
    }
    out += "\n";
  }
  if (c.calibrated) IMBUE_RETURN_IF_ERROR(AppendOptimum(c, context, out));
  return out;
}

EnvKind PortfolioEnvKind() {
  return {"portfolio",
          "investment advisors whose customers have spending personalities: each month each agent sets its "
          "customer's portfolio weights",
          [](TableReader& reader, int num_agents) -> std::shared_ptr<const EnvDefinition> {
            return std::make_shared<PortfolioDefinition>(ReadPortfolioConfig(reader, num_agents));
          }};
}

const PortfolioConfig* PortfolioConfigOf(const EnvDefinition& definition) {
  const auto* portfolio = dynamic_cast<const PortfolioDefinition*>(&definition);
  return portfolio != nullptr ? &portfolio->config() : nullptr;
}

}  // namespace imbue
