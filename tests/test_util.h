#pragma once
// Small helpers shared by the test files: finite differences and temporary
// directories. Nothing here comes from the library under test.

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include <Eigen/Core>
#include <gtest/gtest.h>

namespace imbue::testing {

// Central difference of f with respect to every entry of *x (perturbed in place).
inline Eigen::VectorXd NumericGradient(const std::function<double()>& f, double* x, Eigen::Index n,
                                       double eps = 1e-6) {
  Eigen::VectorXd g(n);
  for (Eigen::Index k = 0; k < n; ++k) {
    const double saved = x[k];
    x[k] = saved + eps;
    const double plus = f();
    x[k] = saved - eps;
    const double minus = f();
    x[k] = saved;
    g(k) = (plus - minus) / (2 * eps);
  }
  return g;
}

// |a - b| <= tol * max(1, |a|, |b|) for every entry.
inline ::testing::AssertionResult GradientsMatch(const Eigen::VectorXd& analytic, const Eigen::VectorXd& numeric,
                                                 double tol = 1e-6) {
  if (analytic.size() != numeric.size()) {
    return ::testing::AssertionFailure() << "sizes differ: " << analytic.size() << " vs " << numeric.size();
  }
  for (Eigen::Index k = 0; k < analytic.size(); ++k) {
    const double scale = std::max({1.0, std::abs(analytic(k)), std::abs(numeric(k))});
    if (!(std::abs(analytic(k) - numeric(k)) <= tol * scale)) {
      return ::testing::AssertionFailure() << "entry " << k << ": analytic " << analytic(k) << " vs numeric "
                                           << numeric(k);
    }
  }
  return ::testing::AssertionSuccess();
}

// A fresh, empty directory that is removed again at scope exit.
class TempDir {
 public:
  TempDir() {
    static int counter = 0;
    // current_test_info() is null in SetUpTestSuite.
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    const std::string name = "imbue-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + "-" +
                             (info != nullptr ? info->name() : "suite");
    path_ = std::filesystem::temp_directory_path() / name;
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::string operator/(const std::string& child) const { return (path_ / child).string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace imbue::testing
