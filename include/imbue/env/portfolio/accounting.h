#pragma once
// A customer's month, as pure functions the environment and the evaluation's
// baselines both run: the market moves the holdings, the advisors direct the
// month's contribution and a slice of the portfolio to the classes they
// chose, and the customer's spending is paid from liquid classes. And the
// customer's utility, from which the reward and the certainty-equivalent
// wealth are both computed. docs/environments/portfolio.md states each rule.

#include <span>
#include <vector>

namespace imbue {

// What the month did to one portfolio.
struct MonthOutcome {
  double wealth_before = 0;  // At the start of the month.
  double wealth_after = 0;   // At its end: after returns, contribution and spending.
  double growth = 1;         // The holdings' own gross return (time-weighted: flows excluded).
  double paid = 0;           // Spending paid.
  double unmet = 0;          // Spending that liquid assets could not meet.
};

// One month of one portfolio, in this order:
//  1. returns: holdings[j] *= gross_returns[j];
//  2. contribution: each advisor's equal share of `contribution` goes to the
//     class it chose (chosen: one class per advisor);
//  3. rebalancing: each advisor in turn moves rebalance_fraction / advisors
//     of every other class's holdings into its chosen class;
//  4. spending: paid from the classes in liquidity_order, each in turn until
//     it is empty; what they cannot cover is unmet.
// So wealth_after = sum_j holdings_before[j] * gross_returns[j] + contribution - paid.
MonthOutcome AdvanceMonth(std::span<double> holdings, std::span<const double> gross_returns,
                          std::span<const int> chosen, double contribution, double rebalance_fraction,
                          double spending, std::span<const int> liquidity_order);

// The same month for a fixed-mix baseline: steps 1, 2 (the contribution in
// proportion to target_weights) and 4, then the whole portfolio is set to
// target_weights (exact rebalancing, at no cost, any class sold).
MonthOutcome AdvanceFixedMixMonth(std::span<double> holdings, std::span<const double> gross_returns,
                                  std::span<const double> target_weights, double contribution, double spending,
                                  std::span<const int> liquidity_order);

// Constant relative risk aversion over wealth measured in goals:
// u(w) = ln(w / goal) for risk_aversion 1, ((w / goal)^(1 - r) - 1) / (1 - r)
// otherwise; wealth below `floor` counts as `floor` (a customer left with
// nothing keeps their income, and the utility stays finite).
struct Utility {
  double risk_aversion = 1.0;
  double goal = 1.0;
  double floor = 1.0;

  double operator()(double wealth) const;
  // The wealth whose utility is u: the certainty equivalent of a mean utility.
  double Inverse(double u) const;
};

}  // namespace imbue
