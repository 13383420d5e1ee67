#pragma once
// Monthly returns of K asset classes for the portfolio environment, from one
// of two sources:
//
//   RegimeMarket   a two-regime Markov-switching simulator (calm and stress),
//                  multivariate Student-t within a regime: correlated classes,
//                  fat tails, and volatility that clusters because regimes
//                  persist. Its parameters are stated as the long-run figures
//                  a user finds published (annual mean and volatility of log
//                  returns, correlations) plus the shape of the stress regime;
//                  CalibrateMarket derives the two regimes so that the mixture
//                  has exactly those long-run moments.
//   ReturnsTable   a user's own table of monthly returns (one CSV column per
//                  class), sampled by blocks of consecutive months so that
//                  regimes in the data survive the resampling.
//
// docs/environments/portfolio.md states the model, the default parameters
// and their sources.

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "imbue/core/rng.h"
#include "imbue/core/status.h"

namespace imbue {

// The simulator's parameters as a config states them. Means and volatilities
// are of monthly log returns, annualized (mean x 12, volatility x sqrt 12).
struct MarketParameters {
  std::vector<double> mean;                            // Long-run, per class.
  std::vector<double> volatility;                      // Long-run, per class (> 0).
  std::vector<std::vector<double>> correlation;        // Long-run, K x K.
  std::vector<double> stress_mean;                     // Within the stress regime, per class.
  std::vector<double> stress_volatility_ratio;         // Stress over calm volatility, per class (> 0).
  std::vector<std::vector<double>> stress_correlation; // Within the stress regime, K x K.
  double calm_persistence = 0.98;    // P(calm next month | calm now).
  double stress_persistence = 0.90;  // P(stress next month | stress now).
  int tail_dof = 5;                  // Student-t degrees of freedom (>= 3); 0 draws Gaussian returns.
};

// The defaults for imbue's five classes (cash, bonds, equities, property,
// crypto), with their sources in docs/environments/portfolio.md.
MarketParameters DefaultMarketParameters();

// The simulator's months are clamped to these log returns (-99% and +1000%).
inline constexpr double kMinMonthlyLogReturn = -4.605170185988091;  // log(0.01)
inline constexpr double kMaxMonthlyLogReturn = 2.3978952727983707;  // log(11)

// One regime in monthly units.
struct Regime {
  Eigen::VectorXd mean;         // Monthly log-return mean.
  Eigen::VectorXd volatility;   // Monthly standard deviation.
  Eigen::MatrixXd correlation;
  Eigen::MatrixXd cholesky;     // Lower factor of diag(volatility) correlation diag(volatility).
};

struct CalibratedMarket {
  Regime calm;
  Regime stress;
  double calm_persistence = 0.98;
  double stress_persistence = 0.90;
  int tail_dof = 5;

  int num_assets() const { return static_cast<int>(calm.mean.size()); }
  // The stationary probability of the stress regime.
  double stress_share() const;
};

// The two regimes whose stationary mixture has the parameters' long-run mean,
// volatility and correlation. An error (naming the parameter, as
// "correlation" or "stress_mean") where the parameters are malformed or no
// pair of regimes reaches them: a correlation matrix not symmetric, not unit
// on its diagonal or not positive definite; a stress regime so far from the
// long-run mean that its spread alone exceeds the long-run variance; a calm
// correlation that would have to be indefinite.
StatusOr<CalibratedMarket> CalibrateMarket(const MarketParameters& parameters);

// The stationary (long-run) moments of monthly log returns that a calibrated
// market implies: what its simulator's samples converge to.
struct MarketMoments {
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
};
MarketMoments LongRunMoments(const CalibratedMarket& market);

// The regime chain and the draws. The market's state is the regime alone;
// the generator is the caller's (the environment's, so that a checkpoint
// holds one generator).
class RegimeMarket {
 public:
  enum : uint8_t { kCalm = 0, kStress = 1 };

  explicit RegimeMarket(const CalibratedMarket& market);

  // A new path: the regime drawn from the stationary distribution, so that
  // every month of every path has the long-run moments.
  void Start(Rng& rng);
  // Moves the regime one month, then draws the month's log returns in it
  // (log_returns: num_assets).
  void Next(Rng& rng, std::span<double> log_returns);

  int regime() const { return regime_; }
  // For checkpoints; false (and no change) for a value that is not a regime.
  bool set_regime(int regime);

 private:
  const CalibratedMarket* market_;
  int regime_ = kCalm;
  Eigen::VectorXd normals_;  // Scratch: a month's standard normals.
};

// A user's table of monthly simple returns, one column per class.
struct ReturnsTable {
  std::string source;         // The file, for messages.
  int rows = 0;
  int num_assets = 0;
  std::vector<double> gross;  // rows x num_assets, row-major: 1 + the month's return.
  std::vector<int> lines;     // The file's line of each row, for messages.
};

// A returns table is read whole at config time: bounded, as every input is.
inline constexpr uintmax_t kMaxReturnsTableBytes = uintmax_t{64} << 20;
// The file's bytes, or an error naming it (missing, a directory, too large).
StatusOr<std::string> ReadReturnsFile(const std::string& path);

// Reads FILE: a header naming columns, then one row per month, comma
// separated. Every name in asset_names must be a column (other columns, a
// date for instance, are ignored); every value a finite decimal fraction in
// (-1, 10] (0.012 is 1.2%). Errors name the file, the line and the column.
StatusOr<ReturnsTable> ReadReturnsCsv(const std::string& path, const std::vector<std::string>& asset_names);
// The same from text already read (tests, fuzzers); `source` names it in messages.
StatusOr<ReturnsTable> ParseReturnsCsv(std::string_view text, const std::string& source,
                                       const std::vector<std::string>& asset_names);

// Months drawn from rows [begin, end) of a table by blocks: a block starts
// at a uniformly drawn row and runs block_months consecutive rows; then
// another block starts. Training and evaluation sample disjoint ranges.
struct BlockSampler {
  int begin = 0;
  int end = 0;
  int block_months = 12;
  int row = 0;        // The row the next month reads.
  int remaining = 0;  // Months left in the current block; 0 starts a new one.

  int Next(Rng& rng);
};

}  // namespace imbue
