#include "cli.h"

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include <fmt/ranges.h>

#include "progress.h"

namespace imbue::cli {

int Fail(const std::string& message) {
  std::fprintf(stderr, "imbue: error: %s\n", message.c_str());
  return kBadInput;
}

// Loads CONFIG with its --set overrides.
StatusOr<RunConfig> LoadWithOverrides(const std::string& path, const std::vector<std::string>& sets) {
  std::vector<imbue::ConfigOverride> overrides;
  for (const std::string& text : sets) {
    imbue::StatusOr<imbue::ConfigOverride> parsed = imbue::ParseOverride(text);
    if (!parsed.ok()) return parsed.status();
    overrides.push_back(*parsed);
  }
  return imbue::LoadRunConfig(path, overrides);
}


namespace {

// Set by SIGINT/SIGTERM; the training loop checkpoints and stops when it sees it.
volatile std::sig_atomic_t g_stop_signal = 0;

const char* SignalName(int signal) {
  switch (signal) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    default: return "a signal";
  }
}

extern "C" void OnStopSignal(int signal) { g_stop_signal = signal; }

}  // namespace

int StopSignal() { return g_stop_signal; }

// SA_RESETHAND: a second Ctrl-C kills at once; the checkpoint on disk is still
// the last complete one, because every write is atomic. SA_RESTART: a signal
// landing inside a checkpoint's write or fsync must not fail that write.
void InstallStopHandlers() {
  struct sigaction action = {};
  action.sa_handler = OnStopSignal;
  action.sa_flags = SA_RESETHAND | SA_RESTART;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

TrainOptions CliTrainOptions(bool quiet, bool overwrite) {
  TrainOptions options;
  options.overwrite = overwrite;
  auto progress = std::make_shared<ProgressLine>(!quiet);
  options.on_iteration = [progress](const IterationMetrics& m, const RunProgress& p) {
    progress->Update(m, p);
    return g_stop_signal == 0;
  };
  return options;
}

void ReportStop(const TrainOutcome& outcome, int64_t iterations) {
  std::fprintf(stderr, "\nimbue: %s after iteration %lld of %lld: checkpoint written to %s\n",
               SignalName(g_stop_signal), static_cast<long long>(outcome.iteration),
               static_cast<long long>(iterations), outcome.checkpoint_path.c_str());
}

int ExitCodeFor(const TrainOutcome& outcome) { return outcome.stopped ? 128 + g_stop_signal : 0; }

#ifndef IMBUE_INSTALLED_PLOT_SCRIPT  // Relative to the installed binary's directory (cmake/install.cmake).
#define IMBUE_INSTALLED_PLOT_SCRIPT "../share/imbue/python/imbue_plot.py"
#endif

std::string FindPlotScript(const char* argv0, std::string* error) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (const char* from_env = std::getenv("IMBUE_PLOT_SCRIPT"); from_env && *from_env) {
    if (fs::is_regular_file(from_env, ec)) return from_env;
    *error = fmt::format("IMBUE_PLOT_SCRIPT is set to {}, which is not a file", from_env);
    return {};
  }
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (ec) exe = fs::absolute(argv0, ec);
  const fs::path bin = exe.parent_path();
  std::vector<std::string> candidates;
  for (const fs::path& candidate : {bin / IMBUE_INSTALLED_PLOT_SCRIPT, bin / ".." / "python" / "imbue_plot.py",
#ifdef IMBUE_SOURCE_DIR
                                    fs::path(IMBUE_SOURCE_DIR) / "python" / "imbue_plot.py"
#endif
       }) {
    const std::string normal = candidate.lexically_normal().string();
    if (std::find(candidates.begin(), candidates.end(), normal) != candidates.end()) continue;
    if (fs::is_regular_file(normal, ec)) return normal;
    candidates.push_back(normal);
  }
  *error = fmt::format("cannot find imbue_plot.py; looked at $IMBUE_PLOT_SCRIPT (not set), {}; "
                       "set IMBUE_PLOT_SCRIPT to its path",
                       fmt::join(candidates, ", "));
  return {};
}


}  // namespace imbue::cli
