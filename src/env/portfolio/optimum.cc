#include "imbue/env/portfolio/optimum.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <Eigen/Cholesky>
#include <fmt/format.h>

namespace imbue {
namespace {

// A solve's cost is months x mixes x 2 draws x wealth_points x (columns +
// 12) steps of about this long (columns: probability_points for the filter,
// 1 for the clairvoyant), measured as CPU time on one core of an AMD EPYC
// (-O3, no -march=native) over the advisors preset's customers: 6.2 ns per
// mix, draw and node for the filter at 11 points, 3.5 ns for the clairvoyant.
constexpr double kSecondsPerStep = 0.27e-9;
// Tables held at once (values, and a month's draws x wealth x probability): 256 MiB of doubles each.
constexpr double kMaxTableEntries = double{1 << 25};
// The positive part of the wealth grid starts near this many goals.
constexpr double kSmallestPositiveGoals = 1e-3;

double Binomial(int n, int k) {
  double result = 1;
  for (int i = 1; i <= k; ++i) result = result * (n - k + i) / i;
  return result;
}

int CountAllowed(const std::vector<double>& prior) {
  int n = 0;
  for (double p : prior) n += p > 0 ? 1 : 0;
  return n;
}

void AppendMixes(const std::vector<int>& allowed, size_t position, int left, int steps, std::vector<double>& mix,
                 std::vector<std::vector<double>>& out) {
  const int j = allowed[position];
  if (position + 1 == allowed.size()) {
    mix[j] = static_cast<double>(left) / steps;
    out.push_back(mix);
    mix[j] = 0;
    return;
  }
  for (int units = left; units >= 0; --units) {
    mix[j] = static_cast<double>(units) / steps;
    AppendMixes(allowed, position + 1, left - units, steps, mix, out);
  }
  mix[j] = 0;
}

// The regime's log density of a month up to a constant both regimes share.
double RegimeLogDensity(const Regime& regime, int tail_dof, std::span<const double> log_returns,
                        double log_inflation) {
  const int k = static_cast<int>(regime.mean.size());
  Eigen::VectorXd centered(k);
  for (int i = 0; i < k; ++i) centered(i) = log_returns[i] - regime.mean(i);
  const Eigen::VectorXd shock = regime.cholesky.triangularView<Eigen::Lower>().solve(centered);
  const double q = shock.squaredNorm();
  double log_density = -regime.cholesky.diagonal().array().log().sum();
  // A Student-t scaled to unit variance: density ~ (1 + q / (dof - 2))^(-(dof + K) / 2).
  log_density += tail_dof > 0 ? -0.5 * (tail_dof + k) * std::log1p(q / (tail_dof - 2.0)) : -0.5 * q;
  if (std::isfinite(log_inflation) && regime.inflation_volatility > 0) {
    const double z = (log_inflation - regime.inflation_mean) / regime.inflation_volatility;
    log_density += -std::log(regime.inflation_volatility) - 0.5 * z * z;
  }
  return log_density;
}

double PredictStress(const CalibratedMarket& market, double p) {
  return p * market.stress_persistence + (1.0 - p) * (1.0 - market.calm_persistence);
}

// Bayes with a log likelihood ratio (stress over calm).
double Posterior(double predicted, double log_ratio) {
  if (predicted <= 0.0 || predicted >= 1.0) return predicted;
  const double logit = std::log(predicted) - std::log1p(-predicted) + log_ratio;
  return logit >= 0 ? 1.0 / (1.0 + std::exp(-logit)) : std::exp(logit) / (1.0 + std::exp(logit));
}

// The wealth grid: linear from min_goals up to 0 (debt), then geometric from
// about kSmallestPositiveGoals to max_goals with 1 (the goal) a node.
std::vector<double> WealthGrid(int points, double min_goals, double max_goals) {
  std::vector<double> grid;
  const int negative = min_goals < 0 ? std::max(2, points / 10) : 0;
  for (int i = 0; i < negative; ++i) grid.push_back(min_goals * (negative - i) / negative);
  grid.push_back(0.0);
  const int positive = points - negative - 1;
  const double up = std::log(max_goals), down = -std::log(kSmallestPositiveGoals);
  const int above = std::clamp(static_cast<int>(std::lround((positive - 1) * up / (up + down))), 1, positive - 2);
  const int below = positive - 1 - above;
  const double step = up / above;
  for (int m = -below; m <= above; ++m) grid.push_back(m == 0 ? 1.0 : std::exp(step * m));
  grid.back() = max_goals;
  return grid;
}

// Where x falls in an increasing grid: the segment [grid[j], grid[j + 1]]
// (the end segments beyond it) and the fraction along it.
inline void Locate(const std::vector<double>& grid, double x, int& j, double& fraction) {
  const int last = static_cast<int>(grid.size()) - 2;
  if (x <= grid[0]) {
    j = 0;
  } else if (x >= grid[last + 1]) {
    j = last;
  } else {
    j = static_cast<int>(std::upper_bound(grid.begin(), grid.end(), x) - grid.begin()) - 1;
    j = std::min(j, last);
  }
  fraction = (x - grid[j]) / (grid[j + 1] - grid[j]);
}

// A mix's classes with weight, for the month's arithmetic.
struct MixTerms {
  std::vector<int> classes;           // j with w_j > 0.
  std::vector<double> weights;        // w_j.
  std::vector<double> weighted_cost;  // cost_j w_j.
  double cost = 0;                    // sum_j cost_j w_j: buying the mix from nothing.
};

// One month in real goals, as AdvanceMonth does it with the month's price
// index 1 at its start: x > 0 is x held at the mix, x <= 0 a debt of -x (the
// two never coexist: debt arises only when everything is sold). In
// AdvanceMonth's order: interest on the debt; the flow (income - bill, in the
// month's money), a surplus repaying debt first; rebalancing to the mix, its
// trades (w_j times the flow, the holdings being at the mix) at each class's
// cost; the month's returns (growth = sum_j w_j gross_j) and the fee. Then,
// where the model departs from the environment, the drifted holdings are
// rebalanced back to the mix at their cost (the environment charges that
// trade at the next month's start, netted with the next flow and the next
// mix), so that every month starts at its mix. inflation: the month's gross
// price index.
struct MonthArithmetic {
  double keep = 1;        // 1 - monthly fee.
  double interest = 1;    // 1 + monthly borrowing rate.
};

// The month's end for `invested` put into the mix after the flow: returns,
// the fee, and the drift back to the mix (drift: sum_j cost_j w_j |growth - gross_j|).
inline double GrowAndRebalance(double invested, double growth, double drift, const MonthArithmetic& month) {
  return std::max(invested * month.keep * (growth - drift), 0.0);
}

inline double DriftCost(const MixTerms& mix, const double* gross, double growth) {
  double drift = 0;
  for (size_t l = 0; l < mix.classes.size(); ++l) {
    drift += mix.weighted_cost[l] * std::abs(growth - gross[mix.classes[l]]);
  }
  return drift;
}

inline double NextGoals(double x, const MixTerms& mix, const double* gross, double growth, double flow,
                        double inflation, const MonthArithmetic& month) {
  const double drift = DriftCost(mix, gross, growth);
  double next;
  if (x > 0) {
    const double value = x + flow;
    if (value > 0) {
      // The trades are the flow's share of each class.
      next = GrowAndRebalance(std::max(value - mix.cost * std::abs(flow), 0.0), growth, drift, month);
    } else {
      // The bill exceeds everything: all sold at its costs, the rest borrowed.
      next = value - mix.cost * x;
    }
  } else {
    // Debt grows by its interest; a surplus repays it, and what is left buys the mix.
    const double owed = -x * month.interest;
    next = flow > owed ? GrowAndRebalance((flow - owed) * (1.0 - mix.cost), growth, drift, month) : flow - owed;
  }
  return next / inflation;
}

// NextGoals for one mix and one draw as a function of x: piecewise linear
// (the debt's rule below 0; above it, everything sold below x = -flow,
// nothing left to invest up to where the flow's costs are covered, and one
// line beyond), so each x costs a comparison and a multiply-add.
class NextWealthPieces {
 public:
  NextWealthPieces(const MixTerms& mix, const double* gross, double flow, double inflation,
                   const MonthArithmetic& month)
      : mix_(mix), gross_(gross), flow_(flow), inflation_(inflation), month_(month) {
    growth_ = 0;
    for (size_t l = 0; l < mix.classes.size(); ++l) growth_ += mix.weights[l] * gross[mix.classes[l]];
    drift_ = DriftCost(mix, gross, growth_);
    sold_below_ = -flow;
    invested_from_ = mix.cost * std::abs(flow) - flow;
    slope_ = std::max(month.keep * (growth_ - drift_), 0.0);
  }

  double Next(double x) const {
    if (x <= 0) return NextGoals(x, mix_, gross_, growth_, flow_, inflation_, month_);
    double next;
    if (x <= sold_below_) next = x + flow_ - mix_.cost * x;
    else if (x <= invested_from_) next = 0;
    else next = slope_ * (x - invested_from_);
    return next / inflation_;
  }

 private:
  const MixTerms& mix_;
  const double* gross_;
  double flow_, inflation_;
  const MonthArithmetic& month_;
  double growth_ = 0, drift_ = 0;
  double sold_below_ = 0, invested_from_ = 0, slope_ = 0;
};

Status CheckSettings(const OptimumSettings& s, int k) {
  const auto bad = [](const std::string& what) { return Status::Error("optimum: " + what); };
  if (s.weight_steps < 1 || s.weight_steps > 1000) {
    return bad(fmt::format("weight_steps {} is outside 1..1000", s.weight_steps));
  }
  if (s.wealth_points < 16 || s.wealth_points > 100000) {
    return bad(fmt::format("wealth_points {} is outside 16..100000", s.wealth_points));
  }
  if (s.probability_points < 2 || s.probability_points > 1001) {
    return bad(fmt::format("probability_points {} is outside 2..1001", s.probability_points));
  }
  const int fewest = s.match_moments ? k + 1 : 1;
  if (s.draws < fewest || s.draws > 1000000) {
    return bad(fmt::format("draws {} is outside {}..1000000{}", s.draws, fewest,
                           s.match_moments ? " (matching the moments of K classes needs K + 1)" : ""));
  }
  if (!(s.min_goals <= 0) || s.min_goals < -1e6) {
    return bad(fmt::format("min_goals {} is not in [-1e6, 0]", s.min_goals));
  }
  if (!(s.max_goals > 1) || s.max_goals > 1e6) {
    return bad(fmt::format("max_goals {} is not in (1, 1e6]: the goal (1) must be inside the grid", s.max_goals));
  }
  if (!(s.max_seconds > 0) || !std::isfinite(s.max_seconds)) {
    return bad(fmt::format("max_seconds {} is not a positive number of seconds", s.max_seconds));
  }
  return OkStatus();
}

// The solve. mixes are checked; settings are checked.
OptimumSolution Solve(const PortfolioConfig& config, int portfolio, const std::vector<std::vector<double>>& mixes,
                      const OptimumSettings& settings, bool clairvoyant, OptimumDraws draws) {
  const CalibratedMarket& market = *config.calibrated;
  const CustomerConfig& customer = config.customers[portfolio];
  const int k = config.num_assets();
  const int months = config.horizon_months;
  const int n = draws.count;

  OptimumSolution solution;
  solution.clairvoyant = clairvoyant;
  solution.months = months;
  solution.num_assets = k;
  solution.wealth_grid = WealthGrid(settings.wealth_points, settings.min_goals, settings.max_goals);
  const std::vector<double>& grid = solution.wealth_grid;
  const int w = static_cast<int>(grid.size());
  const int p = clairvoyant ? 2 : settings.probability_points;
  for (int i = 0; i < p; ++i) solution.probability_grid.push_back(static_cast<double>(i) / (p - 1));
  solution.mixes = mixes;
  solution.objective = {config.objective, customer.risk_aversion, customer.shortfall_aversion, config.wealth_floor};
  solution.goal = customer.goal;
  const int m_count = static_cast<int>(mixes.size());
  const double bottom = grid.front(), top = grid.back();
  solution.slope_below = (solution.objective(grid[1]) - solution.objective(bottom)) / (grid[1] - bottom);
  solution.slope_above = (solution.objective(top) - solution.objective(grid[w - 2])) / (top - grid[w - 2]);

  std::vector<MixTerms> terms(m_count);
  for (int m = 0; m < m_count; ++m) {
    for (int j = 0; j < k; ++j) {
      if (mixes[m][j] > 0) {
        terms[m].classes.push_back(j);
        terms[m].weights.push_back(mixes[m][j]);
        terms[m].weighted_cost.push_back(config.transaction_costs[j] * mixes[m][j]);
        terms[m].cost += config.transaction_costs[j] * mixes[m][j];
      }
    }
  }
  MonthArithmetic arithmetic;
  arithmetic.keep = 1.0 - config.advisory_fee / 12.0;
  arithmetic.interest = 1.0 + config.borrowing_rate / 12.0;

  // Per regime and draw: gross returns [N, K] and the price index's gross.
  std::array<std::vector<double>, 2> gross, inflation;
  for (int r = 0; r < 2; ++r) {
    gross[r].resize(draws.log_returns[r].size());
    for (size_t i = 0; i < gross[r].size(); ++i) gross[r][i] = std::exp(draws.log_returns[r][i]);
    inflation[r].resize(static_cast<size_t>(n));
    for (int d = 0; d < n; ++d) inflation[r][d] = std::exp(draws.log_inflation[r][d]);
  }

  // The probability's transition: the chain's prediction at each node, and
  // per node and draw where Bayes puts it (the clairvoyant: on its regime).
  std::vector<double> predicted(static_cast<size_t>(p));
  for (int q = 0; q < p; ++q) predicted[q] = PredictStress(market, solution.probability_grid[q]);
  // Columns of a month's table: the filter's probability nodes, or one (the
  // clairvoyant's next value does not depend on what it knew).
  const int columns = clairvoyant ? 1 : p;
  std::vector<int> next_node;        // [2, N, columns]
  std::vector<double> next_fraction;  // [2, N, columns]
  if (!clairvoyant) {
    next_node.resize(static_cast<size_t>(2 * n * p));
    next_fraction.resize(next_node.size());
    for (int r = 0; r < 2; ++r) {
      for (int d = 0; d < n; ++d) {
        for (int q = 0; q < p; ++q) {
          const double posterior = Posterior(predicted[q], draws.log_likelihood_ratio[r][d]);
          const double scaled = posterior * (p - 1);
          const int node = std::clamp(static_cast<int>(scaled), 0, p - 2);
          next_node[(r * n + d) * p + q] = node;
          next_fraction[(r * n + d) * p + q] = std::clamp(scaled - node, 0.0, 1.0);
        }
      }
    }
  }

  solution.values.assign(static_cast<size_t>(months + 1) * w * p, 0.0);
  solution.policy.assign(static_cast<size_t>(months) * w * p, 0);
  for (int i = 0; i < w; ++i) {
    const double terminal = solution.objective(grid[i]);
    for (int q = 0; q < p; ++q) solution.values[(static_cast<size_t>(months) * w + i) * p + q] = terminal;
  }

  // A month's table: V(t + 1, x_i, p') at each row's posterior, [rows, W, columns]:
  // rows are (regime, draw) for the filter, the regime for the clairvoyant.
  const int rows = clairvoyant ? 2 : 2 * n;
  std::vector<double> table(static_cast<size_t>(rows) * w * columns);
  std::array<std::vector<double>, 2> sums;  // [W, columns] per next regime.
  for (auto& s : sums) s.resize(static_cast<size_t>(w) * columns);
  std::vector<double> best(static_cast<size_t>(w) * p);
  std::vector<int32_t> arg(best.size());
  std::vector<double> inverse_spacing(static_cast<size_t>(w - 1));
  for (int i = 0; i + 1 < w; ++i) inverse_spacing[i] = 1.0 / (grid[i + 1] - grid[i]);

  for (int t = months - 1; t >= 0; --t) {
    const double* next = solution.values.data() + static_cast<size_t>(t + 1) * w * p;
    if (clairvoyant) {
      for (int r = 0; r < 2; ++r) {
        for (int i = 0; i < w; ++i) table[r * w + i] = next[i * p + r];
      }
    } else {
      for (int row = 0; row < rows; ++row) {
        double* out = table.data() + static_cast<size_t>(row) * w * p;
        const int* nodes = next_node.data() + row * p;
        const double* fractions = next_fraction.data() + row * p;
        for (int i = 0; i < w; ++i) {
          const double* v = next + i * p;
          for (int q = 0; q < p; ++q) out[i * p + q] = v[nodes[q]] + fractions[q] * (v[nodes[q] + 1] - v[nodes[q]]);
        }
      }
    }
    // Real income less the expected real bill, in goals.
    const double net = (customer.income - ExpectedRealBill(customer, t)) / customer.goal;
    std::fill(best.begin(), best.end(), -std::numeric_limits<double>::infinity());
    std::fill(arg.begin(), arg.end(), 0);
    for (int m = 0; m < m_count; ++m) {
      const MixTerms& mix = terms[m];
      for (auto& s : sums) std::fill(s.begin(), s.end(), 0.0);
      for (int r = 0; r < 2; ++r) {
        double* sum = sums[r].data();
        for (int d = 0; d < n; ++d) {
          const double* g = gross[r].data() + static_cast<size_t>(d) * k;
          const double index = inflation[r][d];
          const double flow = net * index;
          const double* v = table.data() + static_cast<size_t>(clairvoyant ? r : r * n + d) * w * columns;
          NextWealthPieces pieces(mix, g, flow, index, arithmetic);
          int j = 0;
          for (int i = 0; i < w; ++i) {
            const double x = pieces.Next(grid[i]);
            double* out = sum + i * columns;
            if (x < bottom || x > top) {
              const bool below = x < bottom;
              const double* end = v + (below ? 0 : w - 1) * columns;
              const double extension = below ? solution.slope_below * (x - bottom) : solution.slope_above * (x - top);
              for (int c = 0; c < columns; ++c) out[c] += end[c] + extension;
              continue;
            }
            // Next wealth increases with wealth: walk the segment along.
            while (j < w - 2 && grid[j + 1] <= x) ++j;
            while (j > 0 && grid[j] > x) --j;
            const double f = (x - grid[j]) * inverse_spacing[j];
            const double* low = v + j * columns;
            const double* high = low + columns;
            for (int c = 0; c < columns; ++c) out[c] += low[c] + f * (high[c] - low[c]);
          }
        }
      }
      for (int i = 0; i < w; ++i) {
        for (int q = 0; q < p; ++q) {
          const int c = clairvoyant ? 0 : q;
          const double value =
              ((1.0 - predicted[q]) * sums[0][i * columns + c] + predicted[q] * sums[1][i * columns + c]) / n;
          if (value > best[i * p + q]) {
            best[i * p + q] = value;
            arg[i * p + q] = m;
          }
        }
      }
    }
    std::copy(best.begin(), best.end(), solution.values.begin() + static_cast<ptrdiff_t>(t) * w * p);
    std::copy(arg.begin(), arg.end(), solution.policy.begin() + static_cast<ptrdiff_t>(t) * w * p);
  }

  // The start, exactly: one Bellman step at (x0, p0) on V(1).
  solution.start_goals = customer.initial_wealth / customer.goal;
  solution.start_stress_probability = market.stress_share();
  const auto step_at = [&](double x0, double p0, int* best_mix) {
    const double net = (customer.income - ExpectedRealBill(customer, 0)) / customer.goal;
    const double stress_next = PredictStress(market, p0);
    double best_value = -std::numeric_limits<double>::infinity();
    for (int m = 0; m < m_count; ++m) {
      const MixTerms& mix = terms[m];
      double value = 0;
      for (int r = 0; r < 2; ++r) {
        double sum = 0;
        for (int d = 0; d < n; ++d) {
          const double* g = gross[r].data() + static_cast<size_t>(d) * k;
          double grows = 0;
          for (size_t l = 0; l < mix.classes.size(); ++l) grows += mix.weights[l] * g[mix.classes[l]];
          const double index = inflation[r][d];
          const double x = NextGoals(x0, mix, g, grows, net * index, index, arithmetic);
          const double posterior = clairvoyant ? r : Posterior(stress_next, draws.log_likelihood_ratio[r][d]);
          sum += months > 1 ? solution.Value(1, x, posterior) : solution.objective(x);
        }
        value += (r == 0 ? 1.0 - stress_next : stress_next) * sum / n;
      }
      if (value > best_value) {
        best_value = value;
        *best_mix = m;
      }
    }
    return best_value;
  };
  int start_mix = 0;
  if (clairvoyant) {
    int stress_mix = 0;
    const double calm = step_at(solution.start_goals, 0.0, &start_mix);
    const double stress = step_at(solution.start_goals, 1.0, &stress_mix);
    solution.value_at_start = (1.0 - solution.start_stress_probability) * calm + solution.start_stress_probability * stress;
  } else {
    solution.value_at_start = step_at(solution.start_goals, solution.start_stress_probability, &start_mix);
  }
  solution.weights_at_start = mixes[start_mix];
  solution.certainty_equivalent_goals_at_start = solution.objective.Inverse(solution.value_at_start);
  solution.certainty_equivalent_at_start = customer.goal * solution.certainty_equivalent_goals_at_start;
  solution.draws = std::move(draws);
  return solution;
}

}  // namespace

double OptimumSolution::Value(int month, double goals, double stress_probability) const {
  const int w = static_cast<int>(wealth_grid.size());
  const int p = static_cast<int>(probability_grid.size());
  month = std::clamp(month, 0, months);
  int j = 0;
  double f = 0;
  Locate(wealth_grid, goals, j, f);
  const double scaled = std::clamp(stress_probability, 0.0, 1.0) * (p - 1);
  const int q = std::clamp(static_cast<int>(scaled), 0, p - 2);
  const double g = scaled - q;
  const double* v = values.data() + static_cast<size_t>(month) * w * p;
  const auto at = [&](int i) { return v[i * p + q] + g * (v[i * p + q + 1] - v[i * p + q]); };
  if (goals < wealth_grid.front()) return at(0) + slope_below * (goals - wealth_grid.front());
  if (goals > wealth_grid.back()) return at(w - 1) + slope_above * (goals - wealth_grid.back());
  return at(j) + f * (at(j + 1) - at(j));
}

std::vector<double> OptimumSolution::Weights(int month, double goals, double stress_probability) const {
  const int w = static_cast<int>(wealth_grid.size());
  const int p = static_cast<int>(probability_grid.size());
  month = std::clamp(month, 0, months - 1);
  int j = 0;
  double f = 0;
  Locate(wealth_grid, goals, j, f);
  const int i = f > 0.5 ? j + 1 : j;
  const int q = static_cast<int>(std::lround(std::clamp(stress_probability, 0.0, 1.0) * (p - 1)));
  return mixes[policy[(static_cast<size_t>(month) * w + i) * p + q]];
}

std::vector<std::vector<double>> WeightGrid(const std::vector<double>& prior, int steps) {
  std::vector<int> allowed;
  for (size_t j = 0; j < prior.size(); ++j) {
    if (prior[j] > 0) allowed.push_back(static_cast<int>(j));
  }
  std::vector<std::vector<double>> out;
  if (allowed.empty() || steps < 1) return out;
  std::vector<double> mix(prior.size(), 0.0);
  AppendMixes(allowed, 0, steps, steps, mix, out);
  return out;
}

std::vector<std::vector<double>> MixesWithinTotalVariation(const std::vector<double>& prior, double epsilon, int steps) {
  std::vector<std::vector<double>> out = {prior};
  for (std::vector<double>& mix : WeightGrid(prior, steps)) {
    double distance = 0;
    for (size_t j = 0; j < prior.size(); ++j) distance += 0.5 * std::abs(mix[j] - prior[j]);
    // A grid mix equal to the prior is there already; 1e-9 absorbs the grid's rounding.
    if (distance <= epsilon + 1e-9 && distance > 1e-9) out.push_back(std::move(mix));
  }
  return out;
}

double ExpectedRealBill(const CustomerConfig& customer, int month) {
  switch (customer.spending) {
    case SpendingKind::kSteady: return customer.spending_amount;
    case SpendingKind::kSeasonal: {
      // As PortfolioEnv::DrawSpending: episodes start in January.
      const int calendar = month % 12 + 1;
      const double phase = 2.0 * std::numbers::pi * (calendar - customer.seasonal_peak_month) / 12.0;
      return customer.spending_amount * (1.0 + customer.seasonal_amplitude * std::cos(phase));
    }
    case SpendingKind::kIrregular:
      // The lognormal purchase's mean is purchase_size.
      return customer.spending_amount + customer.purchase_probability * customer.purchase_size;
  }
  return customer.spending_amount;
}

StatusOr<OptimumDraws> DrawOptimumMonths(const CalibratedMarket& market, int count, uint64_t seed,
                                         bool match_moments) {
  const int k = market.num_assets();
  if (count < (match_moments ? k + 1 : 1)) {
    return Status::Error(fmt::format("optimum: draws {} cannot match the covariance of {} classes: give at least {}",
                                     count, k, k + 1));
  }
  // Standard shocks as RegimeMarket::Next draws them (K normals, then the
  // chi-square's, then inflation's normal), without its regime step.
  Rng rng(seed);
  Eigen::MatrixXd shocks(count, k);  // [N, K]: unit-variance Student-t (or Gaussian).
  Eigen::VectorXd inflation(count);  // [N]: standard normal.
  for (int d = 0; d < count; ++d) {
    for (int i = 0; i < k; ++i) shocks(d, i) = rng.Normal();
    double scale = 1.0;
    if (market.tail_dof > 0) {
      double chi_square = 0;
      for (int e = 0; e < market.tail_dof; ++e) {
        const double z = rng.Normal();
        chi_square += z * z;
      }
      scale = std::sqrt((market.tail_dof - 2.0) / std::max(chi_square, 1e-300));
    }
    shocks.row(d) *= scale;
    inflation(d) = rng.Normal();
  }
  if (match_moments) {
    // Centre, then whiten by the sample covariance's Cholesky factor: the
    // sample mean becomes 0 and the sample covariance the identity.
    shocks.rowwise() -= shocks.colwise().mean();
    const Eigen::MatrixXd covariance = shocks.transpose() * shocks / count;
    const Eigen::LLT<Eigen::MatrixXd> llt(covariance);
    if (llt.info() != Eigen::Success || !(llt.matrixL().toDenseMatrix().diagonal().minCoeff() > 1e-12)) {
      return Status::Error(fmt::format("optimum: draws {} are too few to match the covariance of {} classes", count, k));
    }
    // rows u' <- u' L^-T, i.e. u <- L^-1 u.
    shocks = llt.matrixL().solve(shocks.transpose()).transpose();
    if (count > 1) {
      inflation.array() -= inflation.mean();
      const double spread = std::sqrt(inflation.squaredNorm() / count);
      if (spread > 0) inflation /= spread;
    }
  }
  OptimumDraws draws;
  draws.count = count;
  draws.num_assets = k;
  for (int r = 0; r < 2; ++r) {
    const Regime& regime = r == RegimeMarket::kCalm ? market.calm : market.stress;
    draws.log_returns[r].resize(static_cast<size_t>(count) * k);
    draws.log_inflation[r].resize(static_cast<size_t>(count));
    draws.log_likelihood_ratio[r].resize(static_cast<size_t>(count));
    for (int d = 0; d < count; ++d) {
      double* row = draws.log_returns[r].data() + static_cast<size_t>(d) * k;
      for (int i = 0; i < k; ++i) {
        double value = regime.mean(i);
        for (int j = 0; j <= i; ++j) value += regime.cholesky(i, j) * shocks(d, j);
        row[i] = std::clamp(value, kMinMonthlyLogReturn, kMaxMonthlyLogReturn);
      }
      draws.log_inflation[r][d] = regime.inflation_mean + regime.inflation_volatility * inflation(d);
      draws.log_likelihood_ratio[r][d] =
          StressLogLikelihoodRatio(market, std::span<const double>(row, k), draws.log_inflation[r][d]);
    }
  }
  return draws;
}

StatusOr<OptimumSolution> SolveOptimum(const PortfolioConfig& config, int portfolio, const std::vector<double>& prior,
                                       const OptimumSettings& settings, bool clairvoyant) {
  if (static_cast<int>(prior.size()) != config.num_assets()) {
    return Status::Error(fmt::format("optimum: the prior has {} probabilities, the config {} asset classes",
                                     prior.size(), config.num_assets()));
  }
  for (double q : prior) {
    if (!std::isfinite(q) || q < 0) return Status::Error(fmt::format("optimum: the prior holds {}, not a probability", q));
  }
  const int allowed = CountAllowed(prior);
  if (allowed == 0) return Status::Error("optimum: the prior allows no class");
  if (settings.weight_steps < 1 || settings.weight_steps > 1000) {
    return Status::Error(fmt::format("optimum: weight_steps {} is outside 1..1000", settings.weight_steps));
  }
  // Refuse before building a grid of mixes too large to solve.
  const double mixes = Binomial(settings.weight_steps + allowed - 1, allowed - 1);
  if (mixes > 1e6) {
    return Status::Error(fmt::format("optimum: weight_steps {} gives {:.3g} mixes of the {} allowed classes; "
                                     "lower weight_steps",
                                     settings.weight_steps, mixes, allowed));
  }
  return SolveOptimumOverMixes(config, portfolio, WeightGrid(prior, settings.weight_steps), settings, clairvoyant);
}

StatusOr<OptimumSolution> SolveOptimumOverMixes(const PortfolioConfig& config, int portfolio,
                                                const std::vector<std::vector<double>>& mixes,
                                                const OptimumSettings& settings, bool clairvoyant) {
  const int k = config.num_assets();
  if (config.table || !config.calibrated) {
    return Status::Error("optimum: only the simulator market is supported, not a returns table (env.returns_csv): "
                         "its months have no regimes to integrate over");
  }
  if (portfolio < 0 || portfolio >= config.num_portfolios() || portfolio >= static_cast<int>(config.customers.size())) {
    return Status::Error(fmt::format("optimum: portfolio {} is not one of the config's {}", portfolio,
                                     config.num_portfolios()));
  }
  if (static_cast<int>(config.transaction_costs.size()) != k || config.calibrated->num_assets() != k) {
    return Status::Error("optimum: a config not resolved by its reader (transaction_costs or the market's classes)");
  }
  if (config.horizon_months < 1) return Status::Error("optimum: horizon_months must be at least 1");
  const CustomerConfig& customer = config.customers[portfolio];
  if (!(customer.goal > 0)) return Status::Error(fmt::format("optimum: the customer's goal {} is not positive", customer.goal));
  if (mixes.empty()) return Status::Error("optimum: no mixes to choose from");
  for (size_t m = 0; m < mixes.size(); ++m) {
    double total = 0;
    bool valid = static_cast<int>(mixes[m].size()) == k;
    for (double x : mixes[m]) {
      valid = valid && std::isfinite(x) && x >= 0;
      total += x;
    }
    if (!valid || std::abs(total - 1.0) > 1e-9) {
      return Status::Error(fmt::format("optimum: mix {} is not {} non-negative weights summing to 1", m, k));
    }
  }
  IMBUE_RETURN_IF_ERROR(CheckSettings(settings, k));

  const double columns = clairvoyant ? 1 : settings.probability_points;
  const double points = clairvoyant ? 2 : settings.probability_points;
  const double steps = static_cast<double>(config.horizon_months) * static_cast<double>(mixes.size()) *
                       settings.wealth_points * 2.0 * settings.draws * (columns + 12.0);
  const double seconds = steps * kSecondsPerStep;
  if (seconds > settings.max_seconds) {
    return Status::Error(fmt::format(
        "optimum: {} months x {} mixes (weight_steps {}) x wealth_points {} x 2 regimes x draws {} x "
        "(probability_points {} + 12) is {:.3g} steps, about {:.0f} s on one core, more than max_seconds {:.0f} "
        "(about a minute by default): lower weight_steps, wealth_points, draws or probability_points",
        config.horizon_months, mixes.size(), settings.weight_steps, settings.wealth_points, settings.draws,
        clairvoyant ? 1 : settings.probability_points, steps, seconds, settings.max_seconds));
  }
  const double values = (config.horizon_months + 1.0) * settings.wealth_points * points;
  const double table = (clairvoyant ? 2.0 : 2.0 * settings.draws) * settings.wealth_points * columns;
  if (values > kMaxTableEntries || table > kMaxTableEntries) {
    return Status::Error(fmt::format("optimum: wealth_points {} with probability_points {} and draws {} need tables "
                                     "of {:.3g} values, more than {:.3g}: lower them",
                                     settings.wealth_points, settings.probability_points, settings.draws,
                                     std::max(values, table), kMaxTableEntries));
  }
  StatusOr<OptimumDraws> draws = DrawOptimumMonths(*config.calibrated, settings.draws, settings.seed, settings.match_moments);
  if (!draws.ok()) return draws.status();
  return Solve(config, portfolio, mixes, settings, clairvoyant, std::move(*draws));
}

double StressLogLikelihoodRatio(const CalibratedMarket& market, std::span<const double> log_returns,
                                double log_inflation) {
  return RegimeLogDensity(market.stress, market.tail_dof, log_returns, log_inflation) -
         RegimeLogDensity(market.calm, market.tail_dof, log_returns, log_inflation);
}

double FilterStressProbability(const CalibratedMarket& market, double prior_probability,
                               std::span<const double> log_returns) {
  return FilterStressProbability(market, prior_probability, log_returns, std::numeric_limits<double>::quiet_NaN());
}

double FilterStressProbability(const CalibratedMarket& market, double prior_probability,
                               std::span<const double> log_returns, double log_inflation) {
  const double predicted = PredictStress(market, std::clamp(prior_probability, 0.0, 1.0));
  return Posterior(predicted, StressLogLikelihoodRatio(market, log_returns, log_inflation));
}

}  // namespace imbue
