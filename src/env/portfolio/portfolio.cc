#include "imbue/env/portfolio/portfolio.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include <fmt/format.h>

namespace imbue {
namespace {

// Log returns enter observations times this, so that a typical month's
// (a few percent) is of order 0.1-1, like the other inputs.
constexpr double kReturnScale = 10.0;
// Upcoming spending enters as a fraction of current wealth, capped here: a
// purchase many times the portfolio is "far beyond what it holds" already.
constexpr double kMaxSpendingShare = 10.0;

}  // namespace

const char* SpendingKindName(SpendingKind kind) {
  switch (kind) {
    case SpendingKind::kSteady: return "steady";
    case SpendingKind::kSeasonal: return "seasonal";
    case SpendingKind::kIrregular: return "irregular";
  }
  return "?";
}

bool ParseSpendingKind(const std::string& name, SpendingKind* kind) {
  for (SpendingKind k : {SpendingKind::kSteady, SpendingKind::kSeasonal, SpendingKind::kIrregular}) {
    if (name == SpendingKindName(k)) {
      *kind = k;
      return true;
    }
  }
  return false;
}

int PortfolioConfig::training_rows() const {
  if (!table) return 0;
  const int evaluation_rows = static_cast<int>(std::lround(evaluation_fraction * table->rows));
  return table->rows - evaluation_rows;
}

int PortfolioConfig::asset_index(const std::string& name) const {
  const auto it = std::find(assets.begin(), assets.end(), name);
  return it == assets.end() ? -1 : static_cast<int>(it - assets.begin());
}

Objective PortfolioConfig::objective_of(int portfolio) const {
  const CustomerConfig& customer = customers[portfolio];
  return {objective, customer.risk_aversion, customer.shortfall_aversion, wealth_floor};
}

int PortfolioObservationSize(const PortfolioConfig& config) {
  const int k = config.num_assets();
  return k + 2 + config.return_lookback * (k + 1) + 1 + config.spending_notice;
}

EnvSpec PortfolioSpec(const PortfolioConfig& config) {
  EnvSpec spec;
  spec.num_agents = config.num_agents;
  spec.action_kind = ActionKind::kSimplex;
  spec.observation_sizes.assign(static_cast<size_t>(config.num_agents), PortfolioObservationSize(config));
  spec.num_actions = config.num_assets();
  spec.action_names = config.assets;
  spec.max_steps = config.horizon_months;
  spec.defines_success = true;
  return spec;
}

PortfolioEnv::PortfolioEnv(const PortfolioConfig& config, bool evaluation)
    : config_(config), evaluation_(evaluation), spec_(PortfolioSpec(config)) {
  const int k = config_.num_assets();
  const int portfolios = config_.num_portfolios();
  if (static_cast<int>(config_.customers.size()) != portfolios || static_cast<int>(config_.initial_weights.size()) != k ||
      static_cast<int>(config_.transaction_costs.size()) != k) {
    throw std::invalid_argument("portfolio environment: a config not resolved by its reader");
  }
  if (config_.table) {
    sampler_.block_months = config_.block_months;
    sampler_.begin = evaluation ? config_.training_rows() : 0;
    sampler_.end = evaluation ? config_.table->rows : config_.training_rows();
  } else {
    if (!config_.calibrated) throw std::invalid_argument("portfolio environment: no market");
    market_ = std::make_unique<RegimeMarket>(*config_.calibrated);
  }
  rules_.transaction_costs = config_.transaction_costs;
  rules_.monthly_fee = config_.advisory_fee / 12.0;
  rules_.monthly_borrowing_rate = config_.borrowing_rate / 12.0;
  holdings_.assign(static_cast<size_t>(portfolios * k), 0.0);
  debt_.assign(static_cast<size_t>(portfolios), 0.0);
  history_.assign(static_cast<size_t>(config_.return_lookback * (k + 1)), 0.0);
  upcoming_.assign(static_cast<size_t>(portfolios * config_.spending_notice), 0.0);
  rewards_.assign(static_cast<size_t>(config_.num_agents), 0.0);
  rewards_float_.assign(rewards_.size(), 0.0f);
  observations_.assign(static_cast<size_t>(spec_.total_observation_size()), 0.0f);
  terminated_.assign(rewards_.size(), 0);
  succeeded_.assign(rewards_.size(), 0);
  last_gross_.assign(static_cast<size_t>(k), 1.0);
  log_scratch_.assign(static_cast<size_t>(k), 0.0);
  targets_.assign(static_cast<size_t>(portfolios * k), 0.0);
  last_outcomes_.assign(static_cast<size_t>(portfolios), MonthOutcome{});
  for (int p = 0; p < portfolios; ++p) objectives_.push_back(config_.objective_of(p));
  advisors_.assign(static_cast<size_t>(portfolios), 0);
  for (int i = 0; i < config_.num_agents; ++i) ++advisors_[config_.portfolio_of(i)];
  vertices_.assign(static_cast<size_t>(config_.num_agents * k), 0.0f);
  Reset(0);
}

void PortfolioEnv::Reset(uint64_t seed) {
  // Training's generators are seeded with even numbers, evaluation's with odd
  // ones: no seed a user picks makes an evaluation path a training one.
  rng_.Seed(seed * 2 + (evaluation_ ? 1 : 0));
  ResetNext();
}

void PortfolioEnv::DrawMonth(std::span<double> log_returns, double* log_inflation) {
  if (market_) {
    market_->Next(rng_, log_returns, log_inflation);
    return;
  }
  const int row = sampler_.Next(rng_);
  const int k = config_.num_assets();
  for (int j = 0; j < k; ++j) log_returns[j] = std::log(config_.table->gross[static_cast<size_t>(row * k + j)]);
  *log_inflation = std::log(config_.table->inflation_gross[static_cast<size_t>(row)]);
}

double PortfolioEnv::DrawSpending(const CustomerConfig& customer, int month) {
  switch (customer.spending) {
    case SpendingKind::kSteady: return customer.spending_amount;
    case SpendingKind::kSeasonal: {
      const int calendar = month % 12 + 1;  // Episodes start in January.
      const double phase = 2.0 * std::numbers::pi * (calendar - customer.seasonal_peak_month) / 12.0;
      return customer.spending_amount * (1.0 + customer.seasonal_amplitude * std::cos(phase));
    }
    case SpendingKind::kIrregular: {
      double amount = customer.spending_amount;
      if (rng_.Uniform() < customer.purchase_probability) {
        // Lognormal with mean purchase_size: exp(s z - s^2 / 2) has mean 1.
        const double s = customer.purchase_spread;
        amount += customer.purchase_size * std::exp(s * rng_.Normal() - 0.5 * s * s);
      }
      return amount;
    }
  }
  return 0;
}

void PortfolioEnv::ResetNext() {
  const int k = config_.num_assets();
  const int notice = config_.spending_notice;
  month_ = 0;
  price_index_ = 1.0;
  if (market_) market_->Start(rng_);
  sampler_.remaining = 0;
  // The observation's history is real: the path's first months are drawn
  // before the customer arrives.
  for (int lag = config_.return_lookback - 1; lag >= 0; --lag) {
    double log_inflation = 0;
    DrawMonth(log_scratch_, &log_inflation);
    double* row = history_.data() + lag * (k + 1);
    std::copy(log_scratch_.begin(), log_scratch_.end(), row);
    row[k] = log_inflation;
  }
  for (int p = 0; p < config_.num_portfolios(); ++p) {
    const CustomerConfig& customer = config_.customers[p];
    for (int j = 0; j < k; ++j) {
      holdings_[p * k + j] = customer.initial_wealth * config_.initial_weights[j];
      targets_[p * k + j] = config_.initial_weights[j];
    }
    debt_[p] = 0;
    for (int m = 0; m < notice; ++m) upcoming_[p * notice + m] = DrawSpending(customer, m);
    MonthOutcome start;
    start.wealth_before = start.wealth_after = customer.initial_wealth;
    last_outcomes_[p] = start;
  }
  std::fill(rewards_.begin(), rewards_.end(), 0.0);
  std::fill(rewards_float_.begin(), rewards_float_.end(), 0.0f);
  std::fill(terminated_.begin(), terminated_.end(), 0);
  std::fill(last_gross_.begin(), last_gross_.end(), 1.0);
  last_inflation_gross_ = 1.0;
  WriteObservations();
}

void PortfolioEnv::Step(std::span<const int> actions) {
  const int n = config_.num_agents;
  const int k = config_.num_assets();
  if (static_cast<int>(actions.size()) != n) {
    throw std::invalid_argument(fmt::format("portfolio: Step takes {} actions (one per agent), got {}", n, actions.size()));
  }
  for (int i = 0; i < n; ++i) {
    if (actions[i] < 0 || actions[i] >= k) {
      throw std::out_of_range(fmt::format("portfolio: agent {}'s action {} is not an asset class in 0..{}", i,
                                          actions[i], k - 1));
    }
  }
  std::fill(vertices_.begin(), vertices_.end(), 0.0f);
  for (int i = 0; i < n; ++i) vertices_[static_cast<size_t>(i * k + actions[i])] = 1.0f;
  StepAllocations(vertices_);
}

void PortfolioEnv::StepAllocations(std::span<const float> weights) {
  const int n = config_.num_agents;
  const int k = config_.num_assets();
  if (static_cast<int>(weights.size()) != n * k) {
    throw std::invalid_argument(fmt::format("portfolio: StepAllocations takes {} weights ({} per agent), got {}", n * k,
                                            k, weights.size()));
  }
  for (int i = 0; i < n; ++i) {
    double total = 0;
    for (int j = 0; j < k; ++j) {
      const float w = weights[static_cast<size_t>(i * k + j)];
      if (!std::isfinite(w) || w < 0) {
        throw std::invalid_argument(fmt::format("portfolio: agent {}'s weight on \"{}\" is {}, not a finite "
                                                "non-negative number",
                                                i, config_.assets[j], w));
      }
      total += w;
    }
    if (std::abs(total - 1.0) > 1e-3) {
      throw std::invalid_argument(fmt::format("portfolio: agent {}'s weights sum to {}, not 1", i, total));
    }
  }
  if (done()) throw std::logic_error("portfolio: Step after the horizon; call ResetNext");
  // Each portfolio's targets: its advisor's weights, or the mean of a household's.
  std::fill(targets_.begin(), targets_.end(), 0.0);
  for (int i = 0; i < n; ++i) {
    const int p = config_.portfolio_of(i);
    double total = 0;
    for (int j = 0; j < k; ++j) total += weights[static_cast<size_t>(i * k + j)];
    for (int j = 0; j < k; ++j) targets_[p * k + j] += weights[static_cast<size_t>(i * k + j)] / total / advisors_[p];
  }
  Advance(targets_);
}

void PortfolioEnv::Advance(std::span<const double> targets) {
  const int n = config_.num_agents;
  const int k = config_.num_assets();
  double log_inflation = 0;
  DrawMonth(log_scratch_, &log_inflation);
  for (int j = 0; j < k; ++j) last_gross_[j] = std::exp(log_scratch_[j]);
  last_inflation_gross_ = std::exp(log_inflation);
  const double previous_index = price_index_;
  price_index_ *= last_inflation_gross_;
  if (!history_.empty()) {
    std::copy_backward(history_.begin(), history_.end() - (k + 1), history_.end());
    std::copy(log_scratch_.begin(), log_scratch_.end(), history_.begin());
    history_[static_cast<size_t>(k)] = log_inflation;
  }

  const int notice = config_.spending_notice;
  const bool last_month = month_ + 1 >= config_.horizon_months;
  for (int p = 0; p < config_.num_portfolios(); ++p) {
    const CustomerConfig& customer = config_.customers[p];
    std::span<double> holdings(holdings_.data() + p * k, static_cast<size_t>(k));
    double* due = upcoming_.data() + p * notice;
    // Income and bills are real: in the month's money they follow the index.
    const MonthOutcome outcome = AdvanceMonth(holdings, debt_[p], last_gross_, targets.subspan(static_cast<size_t>(p * k), k),
                                              customer.income * price_index_, due[0] * price_index_, rules_);
    last_outcomes_[p] = outcome;
    // The spending schedule moves one month on; the newly visible month is drawn.
    std::copy(due + 1, due + notice, due);
    due[notice - 1] = DrawSpending(customer, month_ + notice);
    // The objective of real net worth, paid as its monthly differences: their
    // sum over an episode is the objective at the horizon less at the start,
    // so with gamma 1 the return is the customer's objective, and the learner
    // hears of it every month.
    const Objective& objective = objectives_[p];
    const double before = objective(outcome.wealth_before / previous_index / customer.goal);
    const double after = objective(outcome.wealth_after / price_index_ / customer.goal);
    for (int i = 0; i < n; ++i) {
      if (config_.portfolio_of(i) == p) rewards_[i] = after - before;
    }
  }
  for (int i = 0; i < n; ++i) rewards_float_[i] = static_cast<float>(rewards_[i]);
  CheckRepresentable();
  ++month_;
  if (last_month) std::fill(terminated_.begin(), terminated_.end(), 1);
  WriteObservations();
}

// The config reader refuses markets that can compound past
// kMaxPortfolioWealth (portfolio_config.cc); a path beyond its bound, or an
// environment driven from Python, stops here, naming the month, rather than
// training on values a checkpoint of this state would refuse to load.
void PortfolioEnv::CheckRepresentable() const {
  const auto refuse = [&](const std::string& what, double value) {
    throw std::runtime_error(fmt::format(
        "portfolio: {} reached {:.3g} in month {}, beyond the {:.0e} the environment represents: the market "
        "compounds past any portfolio (lower env.market's means or the returns table's, or env.horizon_months)",
        what, value, month_ + 1, kMaxPortfolioWealth));
  };
  if (!(price_index_ <= kMaxPortfolioWealth)) refuse("the price index", price_index_);
  for (int p = 0; p < config_.num_portfolios(); ++p) {
    const std::string& name = config_.customers[p].name;
    for (double h : holdings(p)) {
      if (!(h <= kMaxPortfolioWealth)) refuse(fmt::format("customer \"{}\"'s holdings", name), h);
    }
    if (!(debt_[p] <= kMaxPortfolioWealth)) refuse(fmt::format("customer \"{}\"'s debt", name), debt_[p]);
  }
}

std::span<const double> PortfolioEnv::holdings(int portfolio) const {
  const size_t k = static_cast<size_t>(config_.num_assets());
  return std::span<const double>(holdings_).subspan(static_cast<size_t>(portfolio) * k, k);
}

std::span<const double> PortfolioEnv::last_targets(int portfolio) const {
  const size_t k = static_cast<size_t>(config_.num_assets());
  return std::span<const double>(targets_).subspan(static_cast<size_t>(portfolio) * k, k);
}

double PortfolioEnv::wealth(int portfolio) const {
  double total = -debt_[portfolio];
  for (double h : holdings(portfolio)) total += h;
  return total;
}

std::span<const double> PortfolioEnv::upcoming_spending(int portfolio) const {
  const size_t notice = static_cast<size_t>(config_.spending_notice);
  return std::span<const double>(upcoming_).subspan(static_cast<size_t>(portfolio) * notice, notice);
}

void PortfolioEnv::WriteObservations() {
  const int k = config_.num_assets();
  const int size = PortfolioObservationSize(config_);
  const float time_left =
      static_cast<float>(config_.horizon_months - month_) / static_cast<float>(config_.horizon_months);
  for (int i = 0; i < config_.num_agents; ++i) {
    const int p = config_.portfolio_of(i);
    const CustomerConfig& customer = config_.customers[p];
    float* out = observations_.data() + static_cast<size_t>(i) * size;
    const std::span<const double> h = holdings(p);
    double held = 0;
    for (double x : h) held += x;
    for (int j = 0; j < k; ++j) *out++ = held > 0 ? static_cast<float>(h[j] / held) : 0.0f;
    const double goals = real_wealth(p) / customer.goal;
    *out++ = static_cast<float>(std::log(std::max(goals, config_.wealth_floor)));
    *out++ = static_cast<float>(std::min(debt_[p] / price_index_ / customer.goal, kMaxSpendingShare));
    for (double r : history_) *out++ = static_cast<float>(r * kReturnScale);
    *out++ = time_left;
    // Upcoming (real) bills against what is held (real), floored at a month's income.
    const double base = std::max(held / price_index_, std::max(customer.income, 1.0));
    for (double due : upcoming_spending(p)) *out++ = static_cast<float>(std::min(due / base, kMaxSpendingShare));
    succeeded_[i] = goals >= 1.0;
  }
}

PortfolioState PortfolioEnv::state() const {
  PortfolioState s;
  s.rng = rng_.state();
  s.month = month_;
  s.regime = market_ ? market_->regime() : 0;
  s.sampler_row = sampler_.row;
  s.sampler_remaining = sampler_.remaining;
  s.price_index = price_index_;
  s.holdings = holdings_;
  s.debt = debt_;
  s.history = history_;
  s.upcoming = upcoming_;
  s.rewards = rewards_;
  return s;
}

Status PortfolioEnv::RestoreState(const PortfolioState& s) {
  const auto bad = [](const std::string& what) { return Status::Error("portfolio environment state: " + what); };
  if (s.month < 0 || s.month > config_.horizon_months) {
    return bad(fmt::format("month {} outside 0..{} (env.horizon_months)", s.month, config_.horizon_months));
  }
  if (market_ && s.regime != RegimeMarket::kCalm && s.regime != RegimeMarket::kStress) {
    return bad(fmt::format("regime {} is neither calm (0) nor stress (1)", s.regime));
  }
  if (!market_ && s.regime != 0) return bad("a regime for a market read from a table");
  if (s.sampler_remaining < 0 || s.sampler_remaining > config_.block_months) {
    return bad(fmt::format("{} months left in a block of {}", s.sampler_remaining, config_.block_months));
  }
  if (!market_ && s.sampler_remaining > 0 &&
      (s.sampler_row < sampler_.begin || s.sampler_row + s.sampler_remaining > sampler_.end)) {
    return bad(fmt::format("table row {} outside this environment's rows {}..{}", s.sampler_row, sampler_.begin,
                           sampler_.end - 1));
  }
  if (!std::isfinite(s.price_index) || s.price_index <= 0 || s.price_index > kMaxPortfolioWealth) {
    return bad(fmt::format("the price index is {}, not a positive number", s.price_index));
  }
  const auto check = [&](const std::vector<double>& v, size_t size, const char* name, bool money) -> Status {
    if (v.size() != size) return bad(fmt::format("{} has {} values, expected {}", name, v.size(), size));
    for (double x : v) {
      if (!std::isfinite(x) || (money && (x < 0 || x > kMaxPortfolioWealth))) {
        return bad(fmt::format("{} holds {}, not {}", name, x, money ? "an amount of money" : "a finite number"));
      }
    }
    return OkStatus();
  };
  IMBUE_RETURN_IF_ERROR(check(s.holdings, holdings_.size(), "the holdings", true));
  IMBUE_RETURN_IF_ERROR(check(s.debt, debt_.size(), "the debt", true));
  IMBUE_RETURN_IF_ERROR(check(s.history, history_.size(), "the return history", false));
  IMBUE_RETURN_IF_ERROR(check(s.upcoming, upcoming_.size(), "the upcoming spending", true));
  IMBUE_RETURN_IF_ERROR(check(s.rewards, rewards_.size(), "the rewards", false));
  for (double r : s.history) {
    if (std::abs(r) > 50) return bad(fmt::format("the return history holds a log return of {}", r));
  }
  Rng probe;
  if (!probe.set_state(s.rng)) return bad("its generator's state is invalid");

  rng_.set_state(s.rng);
  month_ = s.month;
  if (market_) market_->set_regime(s.regime);
  sampler_.row = s.sampler_row;
  sampler_.remaining = s.sampler_remaining;
  price_index_ = s.price_index;
  holdings_ = s.holdings;
  debt_ = s.debt;
  history_ = s.history;
  upcoming_ = s.upcoming;
  rewards_ = s.rewards;
  for (size_t i = 0; i < rewards_.size(); ++i) rewards_float_[i] = static_cast<float>(rewards_[i]);
  std::fill(terminated_.begin(), terminated_.end(), month_ >= config_.horizon_months ? 1 : 0);
  // The last month's returns are the history's first row; without a history
  // they are not kept (only the evaluation hooks read them, after a Step).
  const int k = config_.num_assets();
  for (int j = 0; j < k; ++j) last_gross_[j] = history_.empty() ? 1.0 : std::exp(history_[j]);
  last_inflation_gross_ = history_.empty() ? 1.0 : std::exp(history_[static_cast<size_t>(k)]);
  WriteObservations();
  return OkStatus();
}

void WritePortfolioState(const PortfolioState& s, ByteWriter& out) {
  out.PutRng(s.rng);
  out.Put<int32_t>(s.month);
  out.Put<int32_t>(s.regime);
  out.Put<int32_t>(s.sampler_row);
  out.Put<int32_t>(s.sampler_remaining);
  out.Put<double>(s.price_index);
  out.PutDoubles(s.holdings);
  out.PutDoubles(s.debt);
  out.PutDoubles(s.history);
  out.PutDoubles(s.upcoming);
  out.PutDoubles(s.rewards);
}

PortfolioState ReadPortfolioState(ByteReader& in) {
  PortfolioState s;
  s.rng = in.GetRng("the portfolio environment's generator");
  s.month = in.Get<int32_t>("the portfolio environment's month");
  s.regime = in.Get<int32_t>("the market's regime");
  s.sampler_row = in.Get<int32_t>("the returns table's row");
  s.sampler_remaining = in.Get<int32_t>("the months left in the table's block");
  s.price_index = in.Get<double>("the price index");
  s.holdings = in.GetDoubles("the portfolios' holdings");
  s.debt = in.GetDoubles("the portfolios' debt");
  s.history = in.GetDoubles("the return history");
  s.upcoming = in.GetDoubles("the upcoming spending");
  s.rewards = in.GetDoubles("the portfolio rewards");
  return s;
}

void PortfolioEnv::Save(ByteWriter& out) const { WritePortfolioState(state(), out); }

Status PortfolioEnv::Load(ByteReader& in) {
  const PortfolioState loaded = ReadPortfolioState(in);
  IMBUE_RETURN_IF_ERROR(in.status());
  return RestoreState(loaded);
}

std::string RenderPortfolioText(const PortfolioEnv& env) {
  const PortfolioConfig& config = env.config();
  std::string out = fmt::format("month {}/{}", env.month(), config.horizon_months);
  if (env.regime() >= 0) out += env.regime() == RegimeMarket::kStress ? ", market in stress" : ", market calm";
  out += "\n  returns:";
  for (int j = 0; j < config.num_assets(); ++j) {
    out += fmt::format(" {} {:+.1f}%", config.assets[j], 100.0 * (env.last_gross_returns()[j] - 1.0));
  }
  out += "\n";
  for (int p = 0; p < config.num_portfolios(); ++p) {
    const CustomerConfig& customer = config.customers[p];
    const double real = env.real_wealth(p);
    double held = 0;
    for (double h : env.holdings(p)) held += h;
    out += fmt::format("  {}: real net worth {:.0f} ({:.0f}% of goal)",
                       customer.name.empty() ? fmt::format("portfolio {}", p) : customer.name, real,
                       100.0 * real / customer.goal);
    for (int j = 0; j < config.num_assets(); ++j) {
      out += fmt::format(" {} {:.0f}%", config.assets[j], held > 0 ? 100.0 * env.holdings(p)[j] / held : 0.0);
    }
    if (env.debt(p) > 0) out += fmt::format(", debt {:.0f}", env.debt(p));
    out += "\n";
  }
  return out;
}

}  // namespace imbue
