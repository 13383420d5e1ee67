#pragma once
// The paper's own application behind imbue's environment interface
// (env/env.h): investment advisors whose customers have spending
// personalities. Each month every agent (an advisor) sets its customer's
// portfolio weights over K asset classes (a simplex action: ActionKind::
// kSimplex); the portfolio is rebalanced to them, paying transaction costs,
// after the market, the fee, the customer's income and the customer's bills
// (env/portfolio/accounting.h). A prior over the classes is therefore what a
// customer means by one: "hold on average 40% property and 30% bonds, never
// crypto".
//
// Two settings:
//   advisors   every agent manages its own customer's portfolio; the customers
//              share one market path, and each agent's reward is its own
//              customer's;
//   household  the agents manage one portfolio together: each directs an
//              equal share of it (the targets are the mean of their weights),
//              and all share one reward, so that what one holds changes what
//              the other should (MADDPG's centralized critic sees both).
//
// The objective is the customer's utility of real terminal net worth, with
// the goal in it (accounting.h's Objective); episodes end at the horizon,
// terminally. docs/environments/portfolio.md states every rule.

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "imbue/core/rng.h"
#include "imbue/env/env.h"
#include "imbue/env/portfolio/accounting.h"
#include "imbue/env/portfolio/market.h"

namespace imbue {

enum class SpendingKind { kSteady, kSeasonal, kIrregular };
const char* SpendingKindName(SpendingKind kind);
bool ParseSpendingKind(const std::string& name, SpendingKind* kind);

// One customer: money in, money out, and what they want at the end.
struct CustomerConfig {
  std::string name;               // For reports ("security seeker"); may be empty.
  // Money in real terms (today's): income and spending grow with the price
  // index, the goal is real net worth at the horizon.
  double initial_wealth = 20000;  // Held at the start as env.initial_weights says.
  double income = 1000;           // Received every month.
  double goal = 250000;           // The real net worth the customer wants at the horizon.
  SpendingKind spending = SpendingKind::kSteady;
  double spending_amount = 300;   // Paid every month from the income and the portfolio (the base).
  // Seasonal: the base times 1 + amplitude cos(2 pi (month - peak) / 12),
  // months 1..12 from a January start; amplitude in [0, 1].
  double seasonal_amplitude = 1.0;
  int seasonal_peak_month = 12;
  // Irregular: on top of the base, a large purchase with this probability
  // each month, of lognormal size with this mean and log-scale spread.
  double purchase_probability = 0.02;
  double purchase_size = 15000;
  double purchase_spread = 0.5;
  double risk_aversion = 1.0;       // CRRA; 1 is log utility.
  double shortfall_aversion = 1.0;  // Utility lost per goal of shortfall at the horizon (crra_goal).
  friend bool operator==(const CustomerConfig&, const CustomerConfig&) = default;
};

enum class PortfolioMode { kAdvisors, kHousehold };

inline constexpr int kMaxPortfolioAssets = 16;        // kMaxActions: one action per class.
inline constexpr int kMaxPortfolioHorizon = 1200;     // Months: a century.
inline constexpr double kMaxPortfolioMoney = 1e12;    // Any amount a config gives.
// The most a portfolio may hold in a saved state: far beyond any path's
// compounding of clamped months over a century of a config's money, and far
// from overflow.
inline constexpr double kMaxPortfolioWealth = 1e100;

struct PortfolioConfig {
  int num_agents = 1;
  PortfolioMode mode = PortfolioMode::kAdvisors;
  std::vector<std::string> assets = {"cash", "bonds", "equities", "property", "crypto"};
  int horizon_months = 120;
  int return_lookback = 3;     // Months of every class's returns (and inflation) in an observation.
  int spending_notice = 3;     // Months of upcoming spending in an observation (>= 1).
  std::vector<double> initial_weights;    // Per class, summing to 1.
  std::vector<double> transaction_costs;  // Per class, a fraction of each trade's value.
  double advisory_fee = 0.005;            // A year, of the holdings.
  double borrowing_rate = 0.10;           // A year, nominal, on debt.
  ObjectiveKind objective = ObjectiveKind::kCrraGoal;
  double wealth_floor = 0.01;             // In goals: where crra_goal's curvature stops.
  std::vector<CustomerConfig> customers;  // One per portfolio.
  // The market: the simulator's parameters unless returns_csv names a table.
  MarketParameters market;
  std::string returns_csv;
  int block_months = 12;
  double evaluation_fraction = 0.25;  // The table's last rows, kept for evaluation.
  // Derived when the config is read: the calibrated simulator, or the table.
  std::shared_ptr<const CalibratedMarket> calibrated;
  std::shared_ptr<const ReturnsTable> table;
  std::string table_hash;  // xxh64 of the table file, hex.

  int num_assets() const { return static_cast<int>(assets.size()); }
  // The class's index in assets, or -1.
  int asset_index(const std::string& name) const;
  // The objective of portfolio p's customer.
  Objective objective_of(int portfolio) const;
  int num_portfolios() const { return mode == PortfolioMode::kHousehold ? 1 : num_agents; }
  int portfolio_of(int agent) const { return mode == PortfolioMode::kHousehold ? 0 : agent; }
  // The table's rows [0, training_rows()) are for training, the rest for evaluation.
  int training_rows() const;
};

// A portfolio's character, for its baselines and optima: the mean of its
// advisors' priors (priors[i] per agent; one advisor outside a household);
// empty where none of its advisors has a prior given.
std::vector<double> PortfolioPrior(const PortfolioConfig& config, int portfolio,
                                   const std::vector<std::vector<double>>& priors);
// The contract it is held to: the strictest mean-policy tolerance of its
// advisors (tolerances[i] per agent, where given); negative where none is.
double PortfolioContractTolerance(const PortfolioConfig& config, int portfolio, const std::vector<double>& tolerances);

// Per agent: weights (K), log(max(real net worth / goal, floor)) (1), debt
// over goal, at most 10 (1), the last return_lookback months' log returns of
// every class and log inflation, most recent first, times 10 (L x (K + 1)),
// the fraction of the horizon left (1), the next spending_notice months'
// spending over current holdings, at most 10 (S).
int PortfolioObservationSize(const PortfolioConfig& config);
EnvSpec PortfolioSpec(const PortfolioConfig& config);

// The running episode and the generator.
struct PortfolioState {
  RngState rng;
  int month = 0;
  int regime = 0;
  int sampler_row = 0;
  int sampler_remaining = 0;
  double price_index = 1;           // Of the month; 1 at the start.
  std::vector<double> holdings;     // Portfolios x K, nominal.
  std::vector<double> debt;         // Per portfolio, nominal.
  std::vector<double> history;      // return_lookback x (K + 1) log returns and inflation, most recent first.
  std::vector<double> upcoming;     // Portfolios x spending_notice, real.
  std::vector<double> rewards;      // Per agent, of the last step.
  friend bool operator==(const PortfolioState&, const PortfolioState&) = default;
};

class PortfolioEnv final : public MultiAgentEnv {
 public:
  // evaluation: draw the market from evaluation's paths (odd generator
  // seeds, or the table's last rows), never the ones training sees.
  PortfolioEnv(const PortfolioConfig& config, bool evaluation);

  const EnvSpec& spec() const override { return spec_; }
  void Reset(uint64_t seed) override;
  void ResetNext() override;
  // One class per agent, read as the weights "all in that class"; anything
  // else throws before the state changes (std::invalid_argument for the
  // count, std::out_of_range for a class), and a step after the horizon
  // std::logic_error.
  void Step(std::span<const int> actions) override;
  // K weights per agent: non-negative, finite, summing to 1 within 1e-3
  // (renormalized); std::invalid_argument naming the agent otherwise.
  void StepAllocations(std::span<const float> weights) override;

  std::span<const float> observations() const override { return observations_; }
  std::span<const float> rewards() const override { return rewards_float_; }
  // Every agent at the horizon: the customer's objective is of the last
  // month's net worth, so nothing after it is bootstrapped.
  std::span<const uint8_t> terminated() const override { return terminated_; }
  bool truncated() const override { return false; }
  int step_count() const override { return month_; }
  // Per agent: its portfolio's real net worth has reached its customer's goal.
  std::span<const uint8_t> succeeded() const override { return succeeded_; }

  void Save(ByteWriter& out) const override;
  Status Load(ByteReader& in) override;

  const PortfolioConfig& config() const { return config_; }
  bool evaluation() const { return evaluation_; }
  int month() const { return month_; }
  std::span<const double> holdings(int portfolio) const;
  double debt(int portfolio) const { return debt_[portfolio]; }
  double wealth(int portfolio) const;  // Nominal net worth: holdings less debt.
  double price_index() const { return price_index_; }
  double real_wealth(int portfolio) const { return wealth(portfolio) / price_index_; }
  // The last step's gross returns of every class (1 + the month's return), and of the price index.
  std::span<const double> last_gross_returns() const { return last_gross_; }
  double last_inflation_gross() const { return last_inflation_gross_; }
  // The last step's target weights of a portfolio, and its accounting.
  std::span<const double> last_targets(int portfolio) const;
  const MonthOutcome& last_outcome(int portfolio) const { return last_outcomes_[portfolio]; }
  // The real spending due in each of the next spending_notice months.
  std::span<const double> upcoming_spending(int portfolio) const;
  int regime() const { return market_ ? market_->regime() : -1; }
  const Objective& objective(int portfolio) const { return objectives_[portfolio]; }
  // The month's money rules (transaction costs, fee, borrowing), which the baselines share.
  const MonthRules& rules() const { return rules_; }

  PortfolioState state() const;
  // Checks the state against the config first (sizes, finite non-negative
  // money, the month, the regime or table row, the generator): on failure the
  // environment is unchanged and the Status names the problem.
  Status RestoreState(const PortfolioState& state);

 private:
  void DrawMonth(std::span<double> log_returns, double* log_inflation);
  double DrawSpending(const CustomerConfig& customer, int month);
  void CheckRepresentable() const;
  void Advance(std::span<const double> targets);  // One month, targets: portfolios x K.
  void WriteObservations();

  PortfolioConfig config_;
  bool evaluation_ = false;
  EnvSpec spec_;
  Rng rng_;
  std::unique_ptr<RegimeMarket> market_;  // Null for a table.
  BlockSampler sampler_;
  MonthRules rules_;
  int month_ = 0;
  double price_index_ = 1;
  std::vector<double> holdings_;
  std::vector<double> debt_;
  std::vector<double> history_;
  std::vector<double> upcoming_;
  std::vector<double> rewards_;
  std::vector<Objective> objectives_;
  std::vector<float> rewards_float_;
  std::vector<float> observations_;
  std::vector<uint8_t> terminated_;
  std::vector<uint8_t> succeeded_;
  std::vector<double> last_gross_;
  double last_inflation_gross_ = 1;
  std::vector<double> log_scratch_;
  std::vector<double> targets_;  // Portfolios x K: the last step's.
  std::vector<int> advisors_;     // Per portfolio: how many agents direct it.
  std::vector<float> vertices_;   // Step's discrete actions as weights.
  std::vector<MonthOutcome> last_outcomes_;
};

void WritePortfolioState(const PortfolioState& state, ByteWriter& out);
PortfolioState ReadPortfolioState(ByteReader& in);

std::string RenderPortfolioText(const PortfolioEnv& env);

}  // namespace imbue
