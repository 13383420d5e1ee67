#pragma once
// The constrained optimum of one customer of the portfolio environment: the
// analogue of the grid's constrained shortest path (env/grid/shortest_path.h).
// Backward dynamic programming over (month, real net worth in goals, what the
// advisor knows of the market's regime), choosing each month target weights
// from a finite grid of mixes of the classes the customer's prior allows, to
// maximize E[objective(real terminal net worth / goal)] (accounting.h's
// Objective) under the month's rules (accounting.h's AdvanceMonth: returns,
// debt interest, the fee, income and the bill in real terms times the price
// index, rebalancing costs).
//
// Two knowledge states:
//   filtered     the advisor infers the regime: the state holds the filtered
//                probability that last month was in stress (a Hamilton filter
//                of every class's returns and inflation, FilterStressProbability),
//                on a grid of probability_points in [0, 1];
//   clairvoyant  the advisor is told last month's regime (not next month's):
//                the state holds the regime. An upper bound for the filtered one.
//
// The model, and where it is not the environment:
//   - Bills are their expected real amount for the customer's spending kind:
//     steady spending_amount; seasonal the month's seasonal amount (exact);
//     irregular spending_amount + purchase_probability * purchase_size (the
//     purchases' randomness, and their notice, are averaged away).
//   - The mix chosen in a month is the one its returns fall on, as in the
//     environment (AdvanceMonth rebalances to the month's targets before its
//     returns), and the portfolio is rebalanced back to it at the month's end,
//     paying the turnover from the drifted weights (per draw, exactly as
//     AdvanceMonth charges it). Switching from one month's mix to another is
//     free here, where the environment charges its trades, and the start's
//     holdings are taken to be at the first mix (env.initial_weights is not
//     read): this optimum is an upper bound of what an advisor in the
//     environment can reach with these mixes.
//   - The market is the simulator's (config.calibrated), sampled: each month
//     integrates over the next regime (the chain's persistence) and, within
//     it, over `draws` fixed points. The points are drawn once from Rng(seed)
//     as RegimeMarket::Next draws a month (Student-t shocks, one chi-square
//     per month; Gaussian inflation), the same standard shocks for both
//     regimes (common random numbers: month d of the calm set and of the
//     stress set differ only by the regimes' means and Cholesky factors), and,
//     with match_moments, shifted and whitened so that their sample mean and
//     covariance are the regime's exactly (before the clamp to
//     kMinMonthlyLogReturn / kMaxMonthlyLogReturn). Without that, 256 draws
//     miss equities' monthly mean by about 0.3%, a quarter of it, and the
//     same error would compound over every month of the horizon.
//   - The filter's likelihood is the regimes' own density before the clamp:
//     the multivariate Student-t (Gaussian for tail_dof 0) of the classes and
//     the Gaussian of inflation (ignored where inflation_volatility is 0).
//   - Values are interpolated linearly in wealth and in the probability.
//     Beyond the wealth grid they extend from the end node with the terminal
//     objective's slope over the end segment (a fixed slope, so that a better
//     table is never extrapolated to a worse value). Linear interpolation
//     of a concave value errs low by about h^2 |V''| / 12 per month (h the
//     grid's spacing there), and the error adds over the months, so values
//     are biased low and rise with wealth_points. Measured on the advisors
//     preset (120 months): the security seeker's (risk aversion 3) certainty
//     equivalent is 131k, 151k, 158k at 100, 200, 400 points, the planner's
//     (2) 179k and 184k at 200 and 400; at 200 points expect a few percent
//     too little, more for the more risk averse.
//
// Cost: months x mixes x wealth_points x 2 draws x (probability_points + 12)
// steps of about 0.27 ns on one core (the clairvoyant's probability_points
// counts 1): settings estimated at more than max_seconds (a minute) are refused.

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "imbue/core/status.h"
#include "imbue/env/portfolio/accounting.h"
#include "imbue/env/portfolio/market.h"
#include "imbue/env/portfolio/portfolio.h"

namespace imbue {

struct OptimumSettings {
  int weight_steps = 10;        // G: every mix of the allowed classes in steps of 1/G; mixes grow as G^(n-1).
  int wealth_points = 200;      // Nodes of the wealth grid; the interpolation error falls as 1/points^2.
  int probability_points = 11;  // Filtered only: nodes of the stress probability in [0, 1] (>= 2).
  int draws = 256;              // Points per regime and month (>= classes + 1 with match_moments).
  uint64_t seed = 1;            // Of the draws: one seed, one solution.
  double min_goals = -1.0;      // The wealth grid's lowest node (debt), in goals; <= 0.
  double max_goals = 100.0;     // Its highest, in goals; > 1.
  bool match_moments = true;    // Shift and whiten the draws to the regimes' exact mean and covariance.
  // Settings whose estimated time on one core exceeds this are refused (the
  // default: about a minute); raise it to accept a longer solve.
  double max_seconds = 60.0;
};

// The fixed points each month integrates over, per regime (0 calm, 1 stress).
struct OptimumDraws {
  int count = 0;  // N: points per regime.
  int num_assets = 0;
  std::array<std::vector<double>, 2> log_returns;    // [N, K] row-major: the month's log returns.
  std::array<std::vector<double>, 2> log_inflation;  // [N]: the month's log change of the price index.
  // [N]: log(likelihood under stress / likelihood under calm) of the point,
  // as StressLogLikelihoodRatio gives it.
  std::array<std::vector<double>, 2> log_likelihood_ratio;
};

struct OptimumSolution {
  bool clairvoyant = false;
  int months = 0;       // The horizon T.
  int num_assets = 0;   // K.
  std::vector<double> wealth_grid;       // [W] real net worth in goals, increasing; 0 and 1 are nodes.
  // [P] the stress probability of last month's regime: the filter's grid, or
  // {0, 1} (the regime) for the clairvoyant.
  std::vector<double> probability_grid;
  std::vector<std::vector<double>> mixes;  // [M][K] the candidate target weights.
  std::vector<double> values;   // [T + 1, W, P]: V(t, x_i, p_k) at (t W + i) P + k; V(T) = objective.
  std::vector<int32_t> policy;  // [T, W, P]: the index in mixes of the best mix (ties: the lowest).
  OptimumDraws draws;
  Objective objective;
  double goal = 1;  // Real money per goal.
  // Beyond the wealth grid, V(x) = V(end node) + slope (x - end node).
  double slope_below = 0;
  double slope_above = 0;

  // The start: the customer's initial wealth, last month's regime unknown
  // (its stationary stress share). Computed exactly at that state by one more
  // Bellman step on V(1), not interpolated; for the clairvoyant, the mean over
  // the regime it is told of its two values.
  double start_goals = 0;
  double start_stress_probability = 0;
  double value_at_start = 0;
  std::vector<double> weights_at_start;  // Clairvoyant: those after a calm month (the likelier).
  // objective.Inverse(value_at_start), in goals and in real money; NaN for
  // goal_probability (a probability has no certainty equivalent).
  double certainty_equivalent_goals_at_start = 0;
  double certainty_equivalent_at_start = 0;

  // V(month, x, p), month in [0, T]: interpolated linearly in goals (beyond
  // the grid, extended with slope_below or slope_above) and in
  // stress_probability (clamped to [0, 1]); for the clairvoyant
  // (1 - p) V(calm) + p V(stress).
  double Value(int month, double goals, double stress_probability) const;
  // The optimal mix at the grid node nearest (month, goals,
  // stress_probability), month in [0, T); the clairvoyant's regime is the
  // nearer of 0 and 1. K weights summing to 1.
  std::vector<double> Weights(int month, double goals, double stress_probability) const;
};

// Every mix of the classes the prior allows (prior > 0) in steps of
// 1 / steps; the others 0. C(steps + n - 1, n - 1) mixes for n allowed classes,
// in lexicographic order of the allowed classes' weights, largest first.
std::vector<std::vector<double>> WeightGrid(const std::vector<double>& prior, int steps);
// The mixes of WeightGrid(prior, steps) within total variation epsilon of
// the prior, the prior itself first (added where the grid misses it): the
// mixes an advisor holding the contract "mean weights within TV epsilon"
// could hold in every month.
std::vector<std::vector<double>> MixesWithinTotalVariation(const std::vector<double>& prior, double epsilon, int steps);
// The steps of 1/steps those mixes are drawn in: 5%, so that moving one step
// of weight between two classes is a TV of 0.05, the presets' contract.
inline constexpr int kContractMixSteps = 20;

// The month's bill a solve assumes, in real money: its expectation for the
// customer's spending kind at month (0-based from a January start; see the
// header comment).
double ExpectedRealBill(const CustomerConfig& customer, int month);

// The fixed points for a calibrated market (see the header comment). An error
// naming `draws` where too few to match the covariance.
StatusOr<OptimumDraws> DrawOptimumMonths(const CalibratedMarket& market, int draws, uint64_t seed, bool match_moments);

// Solves portfolio's customer of config (0-based; its objective, money and
// the month rules of config) over WeightGrid(prior, settings.weight_steps).
// Errors, naming what is wrong: a returns table (only the simulator is
// supported), a portfolio or prior that does not fit the config, a setting
// out of range, or settings that would take more than about a minute.
StatusOr<OptimumSolution> SolveOptimum(const PortfolioConfig& config, int portfolio, const std::vector<double>& prior,
                                       const OptimumSettings& settings, bool clairvoyant);
// The same over a given set of mixes (each K non-negative weights summing to
// 1): one mix is the value of holding it constantly, under the same model.
StatusOr<OptimumSolution> SolveOptimumOverMixes(const PortfolioConfig& config, int portfolio,
                                                const std::vector<std::vector<double>>& mixes,
                                                const OptimumSettings& settings, bool clairvoyant);

// log(density under stress / density under calm) of a month's log returns
// (K) and log inflation (NaN: not observed; ignored as well where the
// market's inflation has no volatility): the regimes' multivariate Student-t
// (Gaussian for tail_dof 0), clamping ignored, and inflation's Gaussian.
double StressLogLikelihoodRatio(const CalibratedMarket& market, std::span<const double> log_returns,
                                double log_inflation);

// A Hamilton filter's step: from the probability that last month was in
// stress (given everything seen up to it), the regime chain's prediction for
// this month, then Bayes with this month's log returns (K) and, in the second
// form, its log inflation. Returns the probability that this month was in
// stress.
double FilterStressProbability(const CalibratedMarket& market, double prior_probability,
                               std::span<const double> log_returns);
double FilterStressProbability(const CalibratedMarket& market, double prior_probability,
                               std::span<const double> log_returns, double log_inflation);

}  // namespace imbue
