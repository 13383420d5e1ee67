#include "imbue/env/portfolio/accounting.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace imbue {
namespace {

double Sum(std::span<const double> values) {
  double total = 0;
  for (double v : values) total += v;
  return total;
}

}  // namespace

MonthOutcome AdvanceMonth(std::span<double> holdings, double& debt, std::span<const double> gross_returns,
                          std::span<const double> target_weights, double income, double spending,
                          const MonthRules& rules) {
  MonthOutcome outcome;
  const size_t k = holdings.size();
  const double held_before = Sum(holdings);
  outcome.wealth_before = held_before - debt;

  // 1. The interest on what is carried into the month.
  outcome.interest = debt * rules.monthly_borrowing_rate;
  debt += outcome.interest;

  // 2. Flows: a surplus repays debt before anything is invested.
  outcome.income = income;
  outcome.spending = spending;
  double invested = income - spending;
  if (invested > 0 && debt > 0) {
    outcome.repaid = std::min(invested, debt);
    debt -= outcome.repaid;
    invested -= outcome.repaid;
  }

  // 3. Rebalancing to the targets, the flow included; costs on each trade.
  const double value = held_before + invested;
  if (value <= 0) {
    // The holdings cannot pay the bill: all of it is sold and the rest borrowed.
    for (size_t j = 0; j < k; ++j) {
      outcome.costs += rules.transaction_costs[j] * holdings[j];
      holdings[j] = 0;
    }
    outcome.turnover = held_before > 0 ? 1.0 : 0.0;
    outcome.borrowed = outcome.costs - value;
    debt += outcome.borrowed;
  } else {
    double traded = 0;
    for (size_t j = 0; j < k; ++j) {
      const double trade = target_weights[j] * value - holdings[j];
      traded += std::abs(trade);
      outcome.costs += rules.transaction_costs[j] * std::abs(trade);
    }
    // The costs are paid from the rebalanced portfolio; the cost of
    // trading the costs themselves (below cost^2 of the turnover) is not charged.
    const double after = std::max(value - outcome.costs, 0.0);
    outcome.costs = value - after;
    for (size_t j = 0; j < k; ++j) holdings[j] = target_weights[j] * after;
    outcome.turnover = 0.5 * traded / value;
  }

  // 4. The month's returns on the weights just set, then the fee on what is held.
  const double invested_value = Sum(holdings);
  for (size_t j = 0; j < k; ++j) holdings[j] *= gross_returns[j];
  const double grown = Sum(holdings);
  outcome.growth = invested_value > 0 ? grown / invested_value : 1.0;
  outcome.fee = grown * rules.monthly_fee;
  for (double& h : holdings) h *= 1.0 - rules.monthly_fee;

  outcome.debt = debt;
  outcome.wealth_after = Sum(holdings) - debt;
  return outcome;
}

const char* ObjectiveKindName(ObjectiveKind kind) {
  return kind == ObjectiveKind::kGoalProbability ? "goal_probability" : "crra_goal";
}

bool ParseObjectiveKind(const std::string& name, ObjectiveKind* kind) {
  for (ObjectiveKind k : {ObjectiveKind::kCrraGoal, ObjectiveKind::kGoalProbability}) {
    if (name == ObjectiveKindName(k)) {
      *kind = k;
      return true;
    }
  }
  return false;
}

namespace {

double Crra(double y, double r) { return r == 1.0 ? std::log(y) : (std::pow(y, 1.0 - r) - 1.0) / (1.0 - r); }

}  // namespace

double Objective::operator()(double goals) const {
  if (kind == ObjectiveKind::kGoalProbability) return goals >= 1.0 ? 1.0 : 0.0;
  return Crra(std::max(goals, floor), risk_aversion) - shortfall_aversion * std::max(0.0, 1.0 - goals);
}

double Objective::Inverse(double u) const {
  if (kind == ObjectiveKind::kGoalProbability || !std::isfinite(u)) return std::numeric_limits<double>::quiet_NaN();
  // u is increasing in x (strictly, but flat below the floor when
  // shortfall_aversion is 0): bracket, then bisect to double precision.
  // Where u is flat the answer is the smallest x with u(x) >= u, the
  // cautious one (the caller bounds it by the worst outcome).
  double low = -1.0, high = 2.0;
  while ((*this)(low) >= u && low > -1e12) low *= 2.0;
  while ((*this)(high) < u && high < 1e12) high *= 2.0;
  for (int i = 0; i < 200 && high - low > 1e-15 * std::max(1.0, std::abs(high)); ++i) {
    const double middle = 0.5 * (low + high);
    ((*this)(middle) < u ? low : high) = middle;
  }
  return 0.5 * (low + high);
}

}  // namespace imbue
