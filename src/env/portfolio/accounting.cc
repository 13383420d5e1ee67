#include "imbue/env/portfolio/accounting.h"

#include <algorithm>
#include <cmath>

namespace imbue {
namespace {

double Sum(std::span<const double> values) {
  double total = 0;
  for (double v : values) total += v;
  return total;
}

// Step 1 of a month: the market moves the holdings.
void ApplyReturns(std::span<double> holdings, std::span<const double> gross_returns, MonthOutcome& outcome) {
  outcome.wealth_before = Sum(holdings);
  for (size_t j = 0; j < holdings.size(); ++j) holdings[j] *= gross_returns[j];
  const double grown = Sum(holdings);
  outcome.growth = outcome.wealth_before > 0 ? grown / outcome.wealth_before : 1.0;
}

// Step 4: spending from the liquid classes in order.
void PaySpending(std::span<double> holdings, double spending, std::span<const int> liquidity_order,
                 MonthOutcome& outcome) {
  double owed = spending;
  for (int j : liquidity_order) {
    if (owed <= 0) break;
    const double taken = std::min(owed, holdings[j]);
    holdings[j] -= taken;
    owed -= taken;
  }
  outcome.paid = spending - owed;
  outcome.unmet = owed;
}

}  // namespace

MonthOutcome AdvanceMonth(std::span<double> holdings, std::span<const double> gross_returns,
                          std::span<const int> chosen, double contribution, double rebalance_fraction,
                          double spending, std::span<const int> liquidity_order) {
  MonthOutcome outcome;
  ApplyReturns(holdings, gross_returns, outcome);
  const double advisors = static_cast<double>(chosen.size());
  for (int j : chosen) holdings[j] += contribution / advisors;
  const double slice = rebalance_fraction / advisors;
  if (slice > 0) {
    for (int target : chosen) {
      double moved = 0;
      for (size_t j = 0; j < holdings.size(); ++j) {
        if (static_cast<int>(j) == target) continue;
        const double amount = holdings[j] * slice;
        holdings[j] -= amount;
        moved += amount;
      }
      holdings[target] += moved;
    }
  }
  PaySpending(holdings, spending, liquidity_order, outcome);
  outcome.wealth_after = Sum(holdings);
  return outcome;
}

MonthOutcome AdvanceFixedMixMonth(std::span<double> holdings, std::span<const double> gross_returns,
                                  std::span<const double> target_weights, double contribution, double spending,
                                  std::span<const int> liquidity_order) {
  MonthOutcome outcome;
  ApplyReturns(holdings, gross_returns, outcome);
  for (size_t j = 0; j < holdings.size(); ++j) holdings[j] += contribution * target_weights[j];
  PaySpending(holdings, spending, liquidity_order, outcome);
  outcome.wealth_after = Sum(holdings);
  for (size_t j = 0; j < holdings.size(); ++j) holdings[j] = outcome.wealth_after * target_weights[j];
  return outcome;
}

double Utility::operator()(double wealth) const {
  const double relative = std::max(wealth, floor) / goal;
  if (risk_aversion == 1.0) return std::log(relative);
  return (std::pow(relative, 1.0 - risk_aversion) - 1.0) / (1.0 - risk_aversion);
}

double Utility::Inverse(double u) const {
  if (risk_aversion == 1.0) return goal * std::exp(u);
  const double base = 1.0 + (1.0 - risk_aversion) * u;
  return base > 0 ? goal * std::pow(base, 1.0 / (1.0 - risk_aversion)) : 0.0;
}

}  // namespace imbue
