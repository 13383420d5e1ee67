#pragma once
// What every command of the imbue binary shares: the exit code and message
// of bad input, strict integer options, a config read with its --set
// overrides, the stop signal a run checkpoints at, and where the figure
// script lies. Each command lives in its own file (commands.h).
#include <charconv>
#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "imbue/config/config.h"
#include "imbue/train/run.h"

namespace imbue::cli {

// The exit code of bad input: a config, a file, an option (0 success, 1 a
// command's own "no", 128 + N stopped by signal N).
inline constexpr int kBadInput = 2;

// Prints "imbue: error: MESSAGE" and returns kBadInput.
int Fail(const std::string& message);

// An integer option parsed strictly: decimal digits only (a leading '-' where
// the type is signed), the whole text, within [min, max]. CLI11's own
// conversion wraps "-1" to 2^64-1 for an unsigned target, clamps values past
// its range and takes "1e3"; any of those would run something other than what
// was asked. A bad value throws CLI11's ValidationError naming the option,
// which main turns into exit code 2.
template <typename T>
CLI::Option* AddIntegerOption(CLI::App* app, const std::string& name, T* target, T min, T max,
                              const std::string& description) {
  auto parse = [name, target, min, max](const std::string& text) {
    T value{};
    const char* end = text.data() + text.size();
    const std::from_chars_result parsed = std::from_chars(text.data(), end, value);
    if (parsed.ec == std::errc() && parsed.ptr == end && value >= min && value <= max) {
      *target = value;
      return;
    }
    const std::string range = fmt::format("an integer from {} to {}", min, max);
    if (parsed.ec == std::errc::result_out_of_range || (parsed.ec == std::errc() && parsed.ptr == end)) {
      throw CLI::ValidationError(name, fmt::format("{} is out of range: expected {}", text, range));
    }
    throw CLI::ValidationError(name, fmt::format("\"{}\" is not an integer: expected {}", text, range));
  };
  return app->add_option_function<std::string>(name, parse, description)
      ->default_str(std::to_string(*target))
      ->type_name(std::is_signed_v<T> ? "INT" : "UINT");
}

// Loads CONFIG with its --set overrides.
StatusOr<RunConfig> LoadWithOverrides(const std::string& path, const std::vector<std::string>& sets);

// SIGINT and SIGTERM stop a run cleanly: the training loop checkpoints and
// returns once one arrived. StopSignal() is the signal's number, 0 before.
void InstallStopHandlers();
int StopSignal();
// The CLI's side of a run: the progress line (unless quiet), and a stop once a signal arrived.
TrainOptions CliTrainOptions(bool quiet, bool overwrite);
// After a run the signal stopped: says where its checkpoint is.
void ReportStop(const TrainOutcome& outcome, int64_t iterations);
// A clean stop by signal exits as the shell reports a signal death: 128 + its number.
int ExitCodeFor(const TrainOutcome& outcome);

// Where python/imbue_plot.py is, in this order: $IMBUE_PLOT_SCRIPT; installed
// beside the binary (PREFIX/bin/imbue, PREFIX/share/imbue/python/); a build
// directory inside the source tree (SRC/BUILD/imbue, SRC/python/); the source
// tree this binary was built from (IMBUE_SOURCE_DIR, for any build directory).
// Empty when none exists, with *error naming every place looked at.
std::string FindPlotScript(const char* argv0, std::string* error);

}  // namespace imbue::cli
