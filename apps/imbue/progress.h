#pragma once
// The command line's live progress line on stderr: redrawn in place on a
// terminal at most five times a second, a line per tenth of the run otherwise.

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

#include <fmt/format.h>

#include "imbue/train/run.h"

namespace imbue::cli {

class ProgressLine {
 public:
  explicit ProgressLine(bool enabled) : enabled_(enabled), interactive_(::isatty(2)) {
    start_ = last_ = std::chrono::steady_clock::now();
  }

  void Update(const IterationMetrics& m, const RunProgress& p) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    const double since_last = std::chrono::duration<double>(now - last_).count();
    const int64_t total = p.iterations;
    // The run's last iteration: the budget's, or where the stopping rule ends it.
    const bool last = m.iteration == total || p.stops_characterized;
    // A passing check is news (the run may soon stop); a failing one shows on the next line drawn.
    const bool passed = p.checked && p.check_passed;
    const bool milestone = last || passed || m.iteration % std::max<int64_t>(1, total / 10) == 0;
    if (interactive_ ? (since_last < 0.2 && !last && !passed) : !milestone) return;
    last_ = now;
    // Rates and the ETA count from where this session started (a resume starts midway).
    const double elapsed = std::max(std::chrono::duration<double>(now - start_).count(), 1e-9);
    const double done = static_cast<double>(m.iteration - p.session_start_iteration);
    const double eta = last ? 0.0 : elapsed / std::max(done, 1.0) * static_cast<double>(total - m.iteration);
    std::string line =
        fmt::format("iter {:>6}/{} | {:>8.0f} steps/s | train return {:>8.2f} | test return {:>8.2f} | ETA {:>5.0f}s",
                    m.iteration, total, static_cast<double>(m.env_steps - p.session_start_steps) / elapsed,
                    m.train_return, p.last_test_return, eta);
    if (!p.last_check.empty()) line += " | " + p.last_check;
    // Redrawn in place, a shorter line must clear what the longer one left.
    const size_t width = line.size();
    if (interactive_ && line.size() < drawn_width_) line.append(drawn_width_ - line.size(), ' ');
    drawn_width_ = width;
    std::fprintf(stderr, interactive_ ? "\r%s" : "%s\n", line.c_str());
    if (interactive_ && last) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  bool enabled_;
  bool interactive_;
  size_t drawn_width_ = 0;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace imbue::cli
