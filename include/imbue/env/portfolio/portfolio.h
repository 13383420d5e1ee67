#pragma once
// The paper's own application behind imbue's environment interface
// (env/env.h): investment advisors whose customers have spending
// personalities. Each month every agent (an advisor) picks one of K asset
// classes; the month's contribution goes to it and a fixed slice of the rest
// of the portfolio moves toward it (env/portfolio/accounting.h). A prior over
// the classes is therefore what a customer means by one: "put my money into
// property and bonds, never into crypto".
//
// Two settings:
//   advisors   every agent manages its own customer's portfolio; the customers
//              share one market path, and each agent's reward is its own
//              customer's;
//   household  the agents manage one portfolio together: each directs an
//              equal share of the contribution and of the rebalancing, and all
//              share one reward, so that what one buys changes what the other
//              should (MADDPG's centralized critic sees both).
//
// docs/environments/portfolio.md states every rule, the reward and the market.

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
  double initial_wealth = 20000;  // Held at the start as env.initial_weights says.
  double income = 1000;           // Invested every month.
  double goal = 250000;           // The wealth the customer wants at the horizon.
  SpendingKind spending = SpendingKind::kSteady;
  double spending_amount = 300;   // Paid from the portfolio every month (the base).
  // Seasonal: the base times 1 + amplitude cos(2 pi (month - peak) / 12),
  // months 1..12 from a January start; amplitude in [0, 1].
  double seasonal_amplitude = 1.0;
  int seasonal_peak_month = 12;
  // Irregular: on top of the base, a large purchase with this probability
  // each month, of lognormal size with this mean and log-scale spread.
  double purchase_probability = 0.02;
  double purchase_size = 15000;
  double purchase_spread = 0.5;
  double risk_aversion = 1.0;  // CRRA; 1 is log utility.
  // Reward lost per month of income of spending left unmet.
  double unmet_penalty = 0.1;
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
  int return_lookback = 3;     // Months of every class's returns in an observation.
  int spending_notice = 3;     // Months of upcoming spending in an observation (>= 1).
  double rebalance_fraction = 0.03;
  std::vector<double> initial_weights;  // Per class, summing to 1.
  std::vector<int> liquidity_order;     // Classes spending is paid from, in order.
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
  int num_portfolios() const { return mode == PortfolioMode::kHousehold ? 1 : num_agents; }
  int portfolio_of(int agent) const { return mode == PortfolioMode::kHousehold ? 0 : agent; }
  // The table's rows [0, training_rows()) are for training, the rest for evaluation.
  int training_rows() const;
};

// Per agent: weights (K), log(wealth / goal) (1), the last return_lookback
// months' log returns of every class, most recent first, times 10 (L x K),
// the fraction of the horizon left (1), the next spending_notice months'
// spending over current wealth, at most 10 (S).
int PortfolioObservationSize(const PortfolioConfig& config);
EnvSpec PortfolioSpec(const PortfolioConfig& config);

// The running episode and the generator.
struct PortfolioState {
  RngState rng;
  int month = 0;
  int regime = 0;
  int sampler_row = 0;
  int sampler_remaining = 0;
  std::vector<double> holdings;     // Portfolios x K.
  std::vector<double> history;      // return_lookback x K log returns, most recent first.
  std::vector<double> upcoming;     // Portfolios x spending_notice.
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
  // One class per agent; anything else throws before the state changes
  // (std::invalid_argument for the count, std::out_of_range for a class), and
  // a step after the horizon std::logic_error.
  void Step(std::span<const int> actions) override;

  std::span<const float> observations() const override { return observations_; }
  std::span<const float> rewards() const override { return rewards_float_; }
  std::span<const uint8_t> terminated() const override { return terminated_; }
  bool truncated() const override { return month_ >= config_.horizon_months; }
  int step_count() const override { return month_; }
  // Per agent: its portfolio's wealth has reached its customer's goal.
  std::span<const uint8_t> succeeded() const override { return succeeded_; }

  void Save(ByteWriter& out) const override;
  Status Load(ByteReader& in) override;

  const PortfolioConfig& config() const { return config_; }
  bool evaluation() const { return evaluation_; }
  int month() const { return month_; }
  std::span<const double> holdings(int portfolio) const;
  double wealth(int portfolio) const;
  // The last step's gross returns of every class (1 + the month's return).
  std::span<const double> last_gross_returns() const { return last_gross_; }
  // The last step's accounting of a portfolio; its spending demanded is paid + unmet.
  const MonthOutcome& last_outcome(int portfolio) const { return last_outcomes_[portfolio]; }
  // The spending due in each of the next spending_notice months.
  std::span<const double> upcoming_spending(int portfolio) const;
  int regime() const { return market_ ? market_->regime() : -1; }
  const Utility& utility(int portfolio) const { return utilities_[portfolio]; }
  // The wealth below which a customer's utility counts as this floor (their monthly income, at least 1).
  static double WealthFloor(const CustomerConfig& customer);

  PortfolioState state() const;
  // Checks the state against the config first (sizes, finite non-negative
  // money, the month, the regime or table row, the generator): on failure the
  // environment is unchanged and the Status names the problem.
  Status RestoreState(const PortfolioState& state);

 private:
  void DrawMonth(std::span<double> log_returns);
  double DrawSpending(const CustomerConfig& customer, int month);
  void WriteObservations();

  PortfolioConfig config_;
  bool evaluation_ = false;
  EnvSpec spec_;
  Rng rng_;
  std::unique_ptr<RegimeMarket> market_;  // Null for a table.
  BlockSampler sampler_;
  int month_ = 0;
  std::vector<double> holdings_;
  std::vector<double> history_;
  std::vector<double> upcoming_;
  std::vector<double> rewards_;
  std::vector<Utility> utilities_;
  std::vector<float> rewards_float_;
  std::vector<float> observations_;
  std::vector<uint8_t> terminated_;  // Always 0: episodes end by truncation.
  std::vector<uint8_t> succeeded_;
  std::vector<double> last_gross_;
  std::vector<double> log_scratch_;
  std::vector<MonthOutcome> last_outcomes_;
  std::vector<int> chosen_;
};

void WritePortfolioState(const PortfolioState& state, ByteWriter& out);
PortfolioState ReadPortfolioState(ByteReader& in);

std::string RenderPortfolioText(const PortfolioEnv& env);

}  // namespace imbue
