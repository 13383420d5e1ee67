#include "imbue/env/portfolio/market.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <fmt/format.h>

#include "imbue/io/files.h"

namespace imbue {
namespace {

constexpr double kMonthsPerYear = 12.0;

// A correlation matrix a config gave: K x K, symmetric, unit diagonal,
// entries in [-1, 1], positive definite.
Status CheckCorrelation(const std::vector<std::vector<double>>& rows, int k, const char* name, Eigen::MatrixXd* out) {
  if (static_cast<int>(rows.size()) != k) {
    return Status::Error(fmt::format("{}: needs {} rows (one per asset class), got {}", name, k, rows.size()));
  }
  out->resize(k, k);
  for (int i = 0; i < k; ++i) {
    if (static_cast<int>(rows[i].size()) != k) {
      return Status::Error(fmt::format("{}: row {} needs {} entries, got {}", name, i + 1, k, rows[i].size()));
    }
    for (int j = 0; j < k; ++j) {
      const double c = rows[i][j];
      if (!std::isfinite(c) || c < -1.0 || c > 1.0) {
        return Status::Error(fmt::format("{}: entry ({}, {}) is {}, not a correlation in [-1, 1]", name, i + 1, j + 1, c));
      }
      (*out)(i, j) = c;
    }
  }
  for (int i = 0; i < k; ++i) {
    if ((*out)(i, i) != 1.0) return Status::Error(fmt::format("{}: diagonal entry {} must be 1", name, i + 1));
    for (int j = 0; j < i; ++j) {
      if ((*out)(i, j) != (*out)(j, i)) {
        return Status::Error(fmt::format("{}: not symmetric: ({}, {}) is {} but ({}, {}) is {}", name, i + 1, j + 1,
                                         (*out)(i, j), j + 1, i + 1, (*out)(j, i)));
      }
    }
  }
  const double smallest = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(*out).eigenvalues().minCoeff();
  if (!(smallest > 1e-9)) {
    return Status::Error(
        fmt::format("{}: not positive definite (smallest eigenvalue {:.3g}): no joint distribution has these "
                    "correlations",
                    name, smallest));
  }
  return OkStatus();
}

Status CheckPerClass(const std::vector<double>& values, int k, const char* name, bool positive) {
  if (static_cast<int>(values.size()) != k) {
    return Status::Error(fmt::format("{}: needs {} values (one per asset class), got {}", name, k, values.size()));
  }
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i]) || (positive && !(values[i] > 0))) {
      return Status::Error(fmt::format("{}: value {} is {}, not a {}number", name, i + 1, values[i],
                                       positive ? "positive " : "finite "));
    }
  }
  return OkStatus();
}

Eigen::MatrixXd Covariance(const Eigen::VectorXd& volatility, const Eigen::MatrixXd& correlation) {
  return volatility.asDiagonal() * correlation * volatility.asDiagonal();
}

// The regime chain's share of the variance of a sum of `months` consecutive
// months: Var(sum of the regime means) = pi_c pi_s gap gap' times
//   months + 2 sum_{k=1}^{months-1} (months - k) lambda^k,
// since the regime means' lag-k autocovariance is pi_c pi_s lambda^k gap gap'
// (lambda = p_cc + p_ss - 1, the chain's second eigenvalue). 1 for a month;
// 12 for a year of independent regimes; more when regimes persist.
double RegimeSumWeight(double calm_persistence, double stress_persistence, int months) {
  const double lambda = calm_persistence + stress_persistence - 1.0;
  double weight = months;
  double power = 1.0;
  for (int k = 1; k < months; ++k) {
    power *= lambda;
    weight += 2.0 * (months - k) * power;
  }
  return weight;
}

// The calm regime's mean given the long-run and the stress regime's (both
// monthly): pi_c mu_c + pi_s mu_s = mean. A stress mean equal to the long-run
// one gives a calm mean equal to both exactly, not up to rounding: regimes
// that do not differ then add nothing to any variance.
double CalmMean(double mean, double stress_mean, double pi_stress) {
  if (stress_mean == mean) return mean;
  return (mean - pi_stress * stress_mean) / (1.0 - pi_stress);
}

// The stationary moments of the sum of `months` consecutive months.
MarketMoments SumMoments(const CalibratedMarket& market, int months) {
  const double pi_stress = market.stress_share();
  const double pi_calm = 1.0 - pi_stress;
  const double spread =
      pi_calm * pi_stress * RegimeSumWeight(market.calm_persistence, market.stress_persistence, months);
  const Eigen::VectorXd gap = market.calm.mean - market.stress.mean;
  const double inflation_gap = market.calm.inflation_mean - market.stress.inflation_mean;
  MarketMoments moments;
  moments.mean = months * (pi_calm * market.calm.mean + pi_stress * market.stress.mean);
  moments.covariance = months * (pi_calm * Covariance(market.calm.volatility, market.calm.correlation) +
                                 pi_stress * Covariance(market.stress.volatility, market.stress.correlation)) +
                       spread * gap * gap.transpose();
  moments.inflation_mean =
      months * (pi_calm * market.calm.inflation_mean + pi_stress * market.stress.inflation_mean);
  moments.inflation_variance =
      months * (pi_calm * market.calm.inflation_volatility * market.calm.inflation_volatility +
                pi_stress * market.stress.inflation_volatility * market.stress.inflation_volatility) +
      spread * inflation_gap * inflation_gap;
  moments.inflation_covariance = spread * inflation_gap * gap;
  return moments;
}

// E[exp(clamp(mean + volatility e))] for e a unit-variance Student-t with
// `dof` degrees of freedom (Gaussian for 0): one month's gross return within
// a regime. Integrated over theta in (-pi/2, pi/2) with e = sqrt(dof - 2)
// tan(theta), under which the t density is proportional to cos^(dof-1), a
// smooth bounded weight (e = tan(theta), weight phi(tan) sec^2 for the
// Gaussian); composite Simpson, the weight's own integral as normalizer.
double MonthlyGrossMean(double mean, double volatility, int dof) {
  constexpr int kIntervals = 200000;  // Even.
  constexpr double kHalfPi = 1.5707963267948966;
  const double h = 2.0 * kHalfPi / kIntervals;
  const double scale = dof > 0 ? std::sqrt(dof - 2.0) : 1.0;
  double weighted = 0, total = 0;
  for (int n = 1; n < kIntervals; ++n) {  // The end points have weight 0.
    const double theta = -kHalfPi + n * h;
    const double c = std::cos(theta);
    const double t = std::tan(theta);
    double weight = 0;
    if (dof > 0) {
      weight = std::pow(c, dof - 1);
    } else if (std::abs(t) < 40.0) {
      weight = std::exp(-0.5 * t * t) / (c * c);
    }
    const double x = std::clamp(mean + volatility * scale * t, kMinMonthlyLogReturn, kMaxMonthlyLogReturn);
    const double simpson = n % 2 == 1 ? 4.0 : 2.0;
    weighted += simpson * weight * std::exp(x);
    total += simpson * weight;
  }
  return weighted / total;
}

// E[prod over a year's 12 months of g(regime)] for the stationary chain:
// pi' G (P G)^11 1, G = diag(g_calm, g_stress), P the transition matrix.
double AnnualProduct(const CalibratedMarket& market, double calm_factor, double stress_factor) {
  const double pc = market.calm_persistence;
  const double ps = market.stress_persistence;
  double calm = calm_factor, stress = stress_factor;  // G 1: the year's last month.
  for (int month = 1; month < 12; ++month) {
    const double next_calm = calm_factor * (pc * calm + (1.0 - pc) * stress);
    const double next_stress = stress_factor * ((1.0 - ps) * calm + ps * stress);
    calm = next_calm;
    stress = next_stress;
  }
  const double pi_stress = market.stress_share();
  return (1.0 - pi_stress) * calm + pi_stress * stress;
}

}  // namespace

MarketParameters DefaultMarketParameters() {
  // Classes: cash, bonds, equities, property, crypto. Annualized log-return
  // figures; docs/environments/portfolio.md gives the source of each.
  MarketParameters p;
  p.mean = {0.032, 0.045, 0.094, 0.085, 0.05};
  p.volatility = {0.01, 0.077, 0.195, 0.18, 0.75};
  p.correlation = {{1.0, 0.2, 0.0, 0.0, 0.0},
                   {0.2, 1.0, 0.1, 0.2, 0.0},
                   {0.0, 0.1, 1.0, 0.6, 0.3},
                   {0.0, 0.2, 0.6, 1.0, 0.2},
                   {0.0, 0.0, 0.3, 0.2, 1.0}};
  // Stress: equities, property and crypto fall and swing twice as hard and
  // move together; government bonds gain (the flight to quality) and
  // decouple from equities; bills earn what they earn in any year. Persistent
  // regimes put (12 + 2 sum_k (12 - k) 0.88^k) / 12 = 7.7 times a month's
  // regime spread into a year's variance: falls steeper than these, or bills
  // that fall in stress, would leave the calm regime an indefinite
  // correlation (docs/environments/portfolio.md, "The market").
  p.stress_mean = {0.032, 0.06, -0.20, -0.15, -0.40};
  p.stress_volatility_ratio = {1.0, 1.3, 2.0, 2.0, 1.6};
  p.stress_correlation = {{1.0, 0.2, 0.0, 0.0, 0.0},
                          {0.2, 1.0, -0.2, 0.0, -0.1},
                          {0.0, -0.2, 1.0, 0.8, 0.5},
                          {0.0, 0.0, 0.8, 1.0, 0.4},
                          {0.0, -0.1, 0.5, 0.4, 1.0}};
  p.calm_persistence = 0.98;
  p.stress_persistence = 0.90;
  p.tail_dof = 5;
  return p;
}

double CalibratedMarket::stress_share() const {
  const double leave_calm = 1.0 - calm_persistence;
  const double leave_stress = 1.0 - stress_persistence;
  return leave_calm / (leave_calm + leave_stress);
}

StatusOr<CalibratedMarket> CalibrateMarket(const MarketParameters& p) {
  const int k = static_cast<int>(p.mean.size());
  if (k < 1) return Status::Error("mean: needs one value per asset class");
  IMBUE_RETURN_IF_ERROR(CheckPerClass(p.mean, k, "mean", false));
  IMBUE_RETURN_IF_ERROR(CheckPerClass(p.volatility, k, "volatility", true));
  IMBUE_RETURN_IF_ERROR(CheckPerClass(p.stress_mean, k, "stress_mean", false));
  IMBUE_RETURN_IF_ERROR(CheckPerClass(p.stress_volatility_ratio, k, "stress_volatility_ratio", true));
  Eigen::MatrixXd correlation, stress_correlation;
  IMBUE_RETURN_IF_ERROR(CheckCorrelation(p.correlation, k, "correlation", &correlation));
  IMBUE_RETURN_IF_ERROR(CheckCorrelation(p.stress_correlation, k, "stress_correlation", &stress_correlation));
  for (const auto& [value, name] : {std::pair{p.calm_persistence, "calm_persistence"},
                                    std::pair{p.stress_persistence, "stress_persistence"}}) {
    if (!(value >= 0.0 && value < 1.0)) {
      return Status::Error(fmt::format("{}: {} is not a probability in [0, 1)", name, value));
    }
  }
  if (p.tail_dof != 0 && (p.tail_dof < 3 || p.tail_dof > 1000)) {
    return Status::Error(fmt::format("tail_dof: {} degrees of freedom; give 3..1000 (0 for Gaussian returns): "
                                     "below 3 a Student-t has no variance",
                                     p.tail_dof));
  }
  for (const auto& [value, name] : {std::pair{p.inflation_mean, "inflation_mean"},
                                    std::pair{p.stress_inflation_mean, "stress_inflation_mean"}}) {
    if (!std::isfinite(value)) return Status::Error(fmt::format("{}: {} is not a finite number", name, value));
  }
  if (!(p.inflation_volatility >= 0.0) || !std::isfinite(p.inflation_volatility)) {
    return Status::Error(
        fmt::format("inflation_volatility: {} is not a volatility (a finite number >= 0)", p.inflation_volatility));
  }

  CalibratedMarket market;
  market.calm_persistence = p.calm_persistence;
  market.stress_persistence = p.stress_persistence;
  market.tail_dof = p.tail_dof;
  const double pi_stress = market.stress_share();
  const double pi_calm = 1.0 - pi_stress;
  // The regimes' share of a year's variance, per unit of gap gap' (see
  // RegimeSumWeight): pi_c pi_s times 12 if the regime were drawn anew each
  // month, times about 92 at the default persistences (0.98, 0.90).
  const double spread =
      pi_calm * pi_stress * RegimeSumWeight(p.calm_persistence, p.stress_persistence, static_cast<int>(kMonthsPerYear));

  // The 12-month targets, and the stress regime as given.
  const Eigen::VectorXd annual_mean = Eigen::Map<const Eigen::VectorXd>(p.mean.data(), k);
  const Eigen::VectorXd annual_volatility = Eigen::Map<const Eigen::VectorXd>(p.volatility.data(), k);
  const Eigen::VectorXd ratio = Eigen::Map<const Eigen::VectorXd>(p.stress_volatility_ratio.data(), k);
  market.stress.mean = Eigen::Map<const Eigen::VectorXd>(p.stress_mean.data(), k) / kMonthsPerYear;

  // Means: 12 (pi_c mu_c + pi_s mu_s) = annual mean; no cross-month terms.
  market.calm.mean.resize(k);
  for (int i = 0; i < k; ++i) {
    market.calm.mean(i) = CalmMean(annual_mean(i) / kMonthsPerYear, market.stress.mean(i), pi_stress);
  }
  const Eigen::VectorXd gap = market.calm.mean - market.stress.mean;

  // Covariance of the year: C = 12 W + spread gap gap', with W = pi_c Sc +
  // pi_s Ss the months' within-regime covariance (the shocks are independent
  // from month to month; only the regime carries over).
  const Eigen::MatrixXd target = Covariance(annual_volatility, correlation);
  const Eigen::MatrixXd within = (target - spread * gap * gap.transpose()) / kMonthsPerYear;

  // Variances: W_ii = pi_c s_c^2 + pi_s (r s_c)^2.
  market.calm.volatility.resize(k);
  for (int i = 0; i < k; ++i) {
    if (!(within(i, i) > 0)) {
      return Status::Error(fmt::format(
          "stress_mean: class {}'s stress mean is so far from its long-run mean that switching regimes alone "
          "exceeds its 12-month volatility {}: bring them closer or raise the volatility",
          i + 1, p.volatility[i]));
    }
    market.calm.volatility(i) = std::sqrt(within(i, i) / (pi_calm + pi_stress * ratio(i) * ratio(i)));
  }
  market.stress.volatility = market.calm.volatility.cwiseProduct(ratio);

  // W = pi_c Sc + pi_s Ss: solve for the calm correlation, whose diagonal is
  // 1 by the variances above.
  market.stress.correlation = stress_correlation;
  const Eigen::MatrixXd calm_covariance =
      (within - pi_stress * Covariance(market.stress.volatility, stress_correlation)) / pi_calm;
  const Eigen::VectorXd inverse = market.calm.volatility.cwiseInverse();
  market.calm.correlation = inverse.asDiagonal() * calm_covariance * inverse.asDiagonal();
  market.calm.correlation.diagonal().setOnes();  // Exactly, not up to rounding.
  const double smallest =
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(market.calm.correlation).eigenvalues().minCoeff();
  if (!(smallest > 1e-9)) {
    return Status::Error(fmt::format(
        "correlation: with this stress regime no calm regime gives these long-run correlations (the calm "
        "correlation would have eigenvalue {:.3g}): make stress_correlation closer to correlation",
        smallest));
  }
  for (Regime* regime : {&market.calm, &market.stress}) {
    regime->cholesky = Covariance(regime->volatility, regime->correlation).llt().matrixL();
  }

  // The price index, the same way: its 12-month log change has mean
  // inflation_mean and variance 12 s^2 + spread gap^2, one monthly
  // volatility s in both regimes.
  market.stress.inflation_mean = p.stress_inflation_mean / kMonthsPerYear;
  market.calm.inflation_mean = CalmMean(p.inflation_mean / kMonthsPerYear, market.stress.inflation_mean, pi_stress);
  const double inflation_gap = market.calm.inflation_mean - market.stress.inflation_mean;
  const double inflation_within =
      (p.inflation_volatility * p.inflation_volatility - spread * inflation_gap * inflation_gap) / kMonthsPerYear;
  if (!(inflation_within >= 0)) {
    return Status::Error(fmt::format(
        "stress_inflation_mean: {} is so far from inflation_mean {} that switching regimes alone exceeds "
        "inflation's 12-month volatility {}: bring them closer or raise inflation_volatility",
        p.stress_inflation_mean, p.inflation_mean, p.inflation_volatility));
  }
  market.calm.inflation_volatility = market.stress.inflation_volatility = std::sqrt(inflation_within);
  return market;
}

MarketMoments LongRunMoments(const CalibratedMarket& market) { return SumMoments(market, 1); }

MarketMoments AnnualMoments(const CalibratedMarket& market) {
  return SumMoments(market, static_cast<int>(kMonthsPerYear));
}

Eigen::VectorXd VarianceRatio(const CalibratedMarket& market) {
  const MarketMoments month = LongRunMoments(market);
  const MarketMoments year = AnnualMoments(market);
  return year.covariance.diagonal().cwiseQuotient(kMonthsPerYear * month.covariance.diagonal());
}

Eigen::VectorXd ArithmeticAnnualMean(const CalibratedMarket& market) {
  const int k = market.num_assets();
  Eigen::VectorXd mean(k);
  for (int i = 0; i < k; ++i) {
    const double calm = MonthlyGrossMean(market.calm.mean(i), market.calm.volatility(i), market.tail_dof);
    const double stress = MonthlyGrossMean(market.stress.mean(i), market.stress.volatility(i), market.tail_dof);
    mean(i) = AnnualProduct(market, calm, stress) - 1.0;
  }
  return mean;
}

double ArithmeticAnnualInflation(const CalibratedMarket& market) {
  const auto gross = [](const Regime& r) {
    return std::exp(r.inflation_mean + 0.5 * r.inflation_volatility * r.inflation_volatility);
  };
  return AnnualProduct(market, gross(market.calm), gross(market.stress)) - 1.0;
}

RegimeMarket::RegimeMarket(const CalibratedMarket& market) : market_(&market), normals_(market.num_assets()) {}

void RegimeMarket::Start(Rng& rng) { regime_ = rng.Uniform() < market_->stress_share() ? kStress : kCalm; }

void RegimeMarket::Next(Rng& rng, std::span<double> log_returns, double* log_inflation) {
  const double stay = regime_ == kCalm ? market_->calm_persistence : market_->stress_persistence;
  if (rng.Uniform() >= stay) regime_ = regime_ == kCalm ? kStress : kCalm;
  const Regime& regime = regime_ == kCalm ? market_->calm : market_->stress;
  const int k = market_->num_assets();
  for (int i = 0; i < k; ++i) normals_(i) = rng.Normal();
  // A multivariate Student-t with unit covariance: one chi-square draw scales
  // every class, so that a month of extreme moves is extreme for all of them
  // (tail dependence), as in a crash.
  double scale = 1.0;
  if (market_->tail_dof > 0) {
    const int dof = market_->tail_dof;
    double chi_square = 0;
    for (int d = 0; d < dof; ++d) {
      const double z = rng.Normal();
      chi_square += z * z;
    }
    scale = std::sqrt((dof - 2.0) / std::max(chi_square, 1e-300));
  }
  for (int i = 0; i < k; ++i) {
    double value = regime.mean(i);
    for (int j = 0; j <= i; ++j) value += regime.cholesky(i, j) * normals_(j) * scale;
    // A month is held within the returns table's own bounds, -99% and +1000%:
    // beyond any market's month, and a Student-t's rare extreme draw (a
    // chi-square near 0) can then never overflow a portfolio.
    log_returns[i] = std::clamp(value, kMinMonthlyLogReturn, kMaxMonthlyLogReturn);
  }
  // The price index: within the regime, its own shock (independent of the
  // classes'), drawn whether or not the caller reads it.
  const double inflation = regime.inflation_mean + regime.inflation_volatility * rng.Normal();
  if (log_inflation != nullptr) *log_inflation = inflation;
}

bool RegimeMarket::set_regime(int regime) {
  if (regime != kCalm && regime != kStress) return false;
  regime_ = regime;
  return true;
}

int BlockSampler::Next(Rng& rng) {
  if (remaining <= 0) {
    row = begin + static_cast<int>(rng.UniformInt(static_cast<uint64_t>(end - begin - block_months + 1)));
    remaining = block_months;
  }
  --remaining;
  return row++;
}

namespace {

// The returns table's optional price-index column.
const std::string kInflationColumn = "inflation";

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> SplitFields(std::string_view line) {
  std::vector<std::string_view> fields;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    fields.push_back(Trim(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

}  // namespace

StatusOr<ReturnsTable> ParseReturnsCsv(std::string_view text, const std::string& source,
                                       const std::vector<std::string>& asset_names) {
  ReturnsTable table;
  table.source = source;
  table.num_assets = static_cast<int>(asset_names.size());
  std::vector<int> columns;  // Per asset, its column.
  int inflation_column = -1;
  // A field as a month's simple return or inflation: a finite decimal fraction in (-1, 10].
  const auto parse = [&source](std::string_view field, int line_number, const std::string& column,
                               double* value) -> Status {
    // A leading '+' is a number a spreadsheet writes; from_chars takes none.
    const std::string_view digits = !field.empty() && field.front() == '+' ? field.substr(1) : field;
    auto [end_ptr, error] = std::from_chars(digits.data(), digits.data() + digits.size(), *value);
    const bool whole = end_ptr == digits.data() + digits.size();
    if (error == std::errc::result_out_of_range && whole) {
      // Well formed, beyond a double: a negative exponent is a return of 0
      // for every purpose (1e-400); a positive one is named, not called "not a number".
      const size_t exponent = digits.find_first_of("eE");
      if (exponent != std::string_view::npos && exponent + 1 < digits.size() && digits[exponent + 1] == '-') {
        *value = digits.front() == '-' ? -0.0 : 0.0;
        error = std::errc();
      } else {
        return Status::Error(fmt::format("{} line {}, column \"{}\": \"{}\" is larger than a double can hold",
                                         source, line_number, column, field));
      }
    }
    if (digits.empty() || (field.size() > 1 && field[0] == '+' && (field[1] == '-' || field[1] == '+')) ||
        error != std::errc() || !whole || !std::isfinite(*value)) {
      return Status::Error(fmt::format("{} line {}, column \"{}\": \"{}\" is not a finite number", source,
                                       line_number, column, field));
    }
    if (!(*value > -1.0) || *value > 10.0) {
      return Status::Error(fmt::format(
          "{} line {}, column \"{}\": a monthly {} of {} is outside (-1, 10]: values are decimal fractions "
          "(0.012 for 1.2%), and no {} loses everything in a month",
          source, line_number, column, column == kInflationColumn ? "inflation" : "return", *value,
          column == kInflationColumn ? "price index" : "class"));
    }
    return OkStatus();
  };
  size_t width = 0;
  int line_number = 0;
  size_t position = 0;
  bool have_header = false;
  // A UTF-8 byte-order mark, as spreadsheets save: not part of the first column's name.
  if (text.substr(0, 3) == "\xEF\xBB\xBF") position = 3;
  while (position < text.size()) {
    size_t end = text.find('\n', position);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = Trim(text.substr(position, end - position));
    position = end + 1;
    ++line_number;
    if (line.empty() || line.front() == '#') continue;
    if (line.find('\0') != std::string_view::npos) {
      return Status::Error(fmt::format("{} line {}: holds a NUL byte: not a text table", source, line_number));
    }
    const std::vector<std::string_view> fields = SplitFields(line);
    if (!have_header) {
      have_header = true;
      width = fields.size();
      for (const std::string& name : asset_names) {
        if (name == kInflationColumn) {
          return Status::Error(fmt::format("{}: an asset class cannot be called \"{}\": that column is the "
                                           "month's inflation",
                                           source, kInflationColumn));
        }
        int found = -1;
        for (size_t c = 0; c < fields.size(); ++c) {
          if (fields[c] == name) {
            if (found >= 0) {
              return Status::Error(fmt::format("{} line {}: column \"{}\" appears twice", source, line_number, name));
            }
            found = static_cast<int>(c);
          }
        }
        if (found < 0) {
          std::string header;
          for (std::string_view f : fields) header += (header.empty() ? "" : ", ") + std::string(f);
          return Status::Error(fmt::format("{} line {}: no column for asset class \"{}\" (the header has: {})", source,
                                           line_number, name, header));
        }
        columns.push_back(found);
      }
      for (size_t c = 0; c < fields.size(); ++c) {
        if (fields[c] != kInflationColumn) continue;
        if (inflation_column >= 0) {
          return Status::Error(fmt::format("{} line {}: column \"{}\" appears twice", source, line_number,
                                           kInflationColumn));
        }
        inflation_column = static_cast<int>(c);
      }
      table.has_inflation = inflation_column >= 0;
      continue;
    }
    if (fields.size() != width) {
      return Status::Error(fmt::format("{} line {}: {} fields, the header has {}", source, line_number, fields.size(),
                                       width));
    }
    for (int a = 0; a < table.num_assets; ++a) {
      double value = 0;
      IMBUE_RETURN_IF_ERROR(parse(fields[columns[a]], line_number, asset_names[a], &value));
      table.gross.push_back(1.0 + value);
    }
    double inflation = 0;
    if (inflation_column >= 0) {
      IMBUE_RETURN_IF_ERROR(parse(fields[inflation_column], line_number, kInflationColumn, &inflation));
    }
    table.inflation_gross.push_back(1.0 + inflation);
    table.lines.push_back(line_number);
    ++table.rows;
  }
  if (!have_header) return Status::Error(fmt::format("{}: empty: expected a header naming the asset classes", source));
  if (table.rows == 0) return Status::Error(fmt::format("{}: a header but no rows of returns", source));
  return table;
}

StatusOr<std::string> ReadReturnsFile(const std::string& path) {
  std::error_code error;
  // Not a device, a pipe or a directory: those could block or never end.
  if (std::filesystem::exists(path, error) && !std::filesystem::is_regular_file(path, error)) {
    return Status::Error(fmt::format("{}: not a regular file", path));
  }
  const uintmax_t size = std::filesystem::file_size(path, error);
  if (!error && size > kMaxReturnsTableBytes) {
    return Status::Error(fmt::format("{}: {} bytes, more than a returns table may hold ({} MiB)", path, size,
                                     kMaxReturnsTableBytes >> 20));
  }
  return ReadFile(path);
}

StatusOr<ReturnsTable> ReadReturnsCsv(const std::string& path, const std::vector<std::string>& asset_names) {
  const StatusOr<std::string> text = ReadReturnsFile(path);
  if (!text.ok()) return text.status();
  return ParseReturnsCsv(*text, path, asset_names);
}

}  // namespace imbue
