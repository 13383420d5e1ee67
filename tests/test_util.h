#pragma once
// Small helpers shared by the test files: finite differences, temporary
// directories, whole-file reads and writes, and running the imbue binary.
// Nothing here comes from the library under test.

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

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

inline std::string ReadAll(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  std::stringstream out;
  out << file.rdbuf();
  return out.str();
}

inline void WriteAll(const std::string& path, const std::string& text) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  file << text;
}

// s in single quotes for the shell.
inline std::string Quote(const std::string& s) {
  std::string out(1, '\'');
  for (char c : s) {
    if (c == '\'') {
      out.append("'\\''");
    } else {
      out.push_back(c);
    }
  }
  out.push_back('\'');
  return out;
}

struct CliResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

#ifdef IMBUE_CLI_PATH
// Runs the imbue binary with arguments (each quoted for the shell); stdout and
// stderr are captured through files in scratch.
inline CliResult RunCli(const std::vector<std::string>& args, const TempDir& scratch) {
  static int counter = 0;
  const std::string out_path = scratch / ("stdout-" + std::to_string(counter));
  const std::string err_path = scratch / ("stderr-" + std::to_string(counter++));
  std::string command = Quote(IMBUE_CLI_PATH);
  for (const std::string& arg : args) {
    command.push_back(' ');
    command.append(Quote(arg));
  }
  command.append(" >").append(Quote(out_path)).append(" 2>").append(Quote(err_path)).append(" </dev/null");
  const int status = std::system(command.c_str());
  CliResult result;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  result.out = ReadAll(out_path);
  result.err = ReadAll(err_path);
  return result;
}
#endif

}  // namespace imbue::testing
