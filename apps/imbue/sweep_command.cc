// `imbue sweep` and `imbue report`: the command line's side of sweeps
// (imbue/sweep/sweep.h), on one machine or on many under mpirun.
#include "cli.h"
#include "commands.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/config/config.h"
#include "imbue/io/files.h"
#include "imbue/sweep/report.h"
#include "imbue/sweep/sweep.h"

#ifdef IMBUE_WITH_MPI
#include <mpi.h>
#endif

namespace imbue::cli {
namespace {

namespace fs = std::filesystem;

const char* OutcomeName(PointResult::Outcome outcome) {
  switch (outcome) {
    case PointResult::kRan: return "done";
    case PointResult::kResumed: return "resumed and done";
    case PointResult::kSkipped: return "already done";
    case PointResult::kFailed: return "FAILED";
    case PointResult::kStopped: return "stopped (checkpointed)";
    case PointResult::kBusy: return "running elsewhere";
    case PointResult::kChanged: return "REFUSED";
  }
  return "?";
}

// What the sweep did, counted as points end.
struct Tally {
  std::mutex mutex;
  int ran = 0, resumed = 0, skipped = 0, failed = 0, stopped = 0, busy = 0, total = 0;
  std::vector<std::string> failures;

  void Add(const SweepPoint& point, const PointResult& result, int rank, bool quiet) {
    const std::lock_guard<std::mutex> lock(mutex);
    const bool was_stopped = result.outcome == PointResult::kStopped;
    if (was_stopped) {
      ++stopped;
    } else if (result.outcome == PointResult::kRan) {
      ++ran;
    } else if (result.outcome == PointResult::kResumed) {
      ++resumed;
    } else if (result.outcome == PointResult::kSkipped) {
      ++skipped;
    } else if (result.outcome == PointResult::kBusy) {
      ++busy;
    } else {
      ++failed;
      failures.push_back(fmt::format("{}: {}", point.name, result.error));
    }
    const int finished = ran + resumed + skipped + failed + stopped + busy;
    const bool bad = result.outcome == PointResult::kFailed || result.outcome == PointResult::kChanged;
    if (!quiet || bad) {
      std::fprintf(stderr, "[%d/%d] %s: %s%s%s\n", finished, total, point.name.c_str(),
                   OutcomeName(result.outcome),
                   result.outcome == PointResult::kSkipped || result.outcome == PointResult::kBusy || was_stopped
                       ? ""
                       : fmt::format(" in {:.1f} s", result.seconds).c_str(),
                   rank >= 0 ? fmt::format(" (rank {})", rank).c_str() : "");
    }
  }

  int Finish(const std::string& out, double seconds) {
    std::fprintf(stderr, "sweep %s: %d points: %d ran, %d resumed, %d already done, %d failed%s%s in %.1f s\n",
                 out.c_str(), total, ran, resumed, skipped, failed,
                 busy ? fmt::format(", {} running elsewhere", busy).c_str() : "",
                 stopped ? fmt::format(", {} stopped", stopped).c_str() : "", seconds);
    for (const std::string& f : failures) std::fprintf(stderr, "  failed: %s\n", f.c_str());
    if (busy > 0) {
      std::fprintf(stderr, "another process is running %d point%s: start the sweep again once it ends to finish "
                   "them, or report what is done now\n", busy, busy == 1 ? "" : "s");
    }
    if (failed == 0 && stopped == 0) std::fprintf(stderr, "report: imbue report %s\n", out.c_str());
    return failed > 0 ? 1 : 0;
  }
};

const char* EventFor(PointState state) {
  return state == PointState::kInterrupted ? "resume" : state == PointState::kFailed ? "retry" : "start";
}

// An event the log cannot take is said once; the sweep goes on (the points'
// own records are what a restart reads).
void Log(const std::string& out, const SweepPoint& point, const std::string& event, int rank,
         const std::string& detail = "") {
  static std::mutex mutex;
  static bool warned = false;
  const std::lock_guard<std::mutex> lock(mutex);
  const Status logged = AppendSweepEvent(out, point, event, rank, detail);
  if (!logged.ok() && !warned) {
    warned = true;
    std::fprintf(stderr, "imbue: warning: the sweep's log: %s\n", logged.message().c_str());
  }
}

void LogResult(const std::string& out, const SweepPoint& point, const PointResult& result, int rank) {
  if (result.outcome == PointResult::kSkipped) return;
  if (result.outcome == PointResult::kFailed || result.outcome == PointResult::kChanged) {
    Log(out, point, "failed", rank, result.error);
  } else if (result.outcome == PointResult::kBusy) {
    Log(out, point, "busy", rank, result.error);
  } else if (result.outcome == PointResult::kStopped) {
    Log(out, point, "stopped", rank);
  } else {
    Log(out, point, "done", rank, fmt::format("{:.3f} s", result.seconds));
  }
}

// One point, whatever it throws: a point's failure never ends the sweep.
PointResult RunPoint(const SweepSpec& spec, const SweepPoint& point, const std::string& out,
                     const PointRunOptions& options) {
  try {
    return RunSweepPoint(spec, point, out, options);
  } catch (const std::exception& error) {
    return PointResult{PointResult::kFailed, error.what(), 0};
  }
}

// Points side by side on this machine: `jobs` threads take the next point
// as they finish one.
int RunLocally(const SweepSpec& spec, const SweepArgs& args, const std::string& out,
               const PointRunOptions& options) {
  Tally tally;
  tally.total = static_cast<int>(spec.points);
  std::atomic<int64_t> next{0};
  const auto start = std::chrono::steady_clock::now();
  auto worker = [&] {
    for (int64_t i = next++; i < spec.points; i = next++) {
      if (options.should_stop()) return;
      const SweepPoint point = SweepPointAt(spec, i);
      const PointState state = ReadPointState(out, point);
      if (state != PointState::kFinished) Log(out, point, EventFor(state), 0);
      const PointResult result = RunPoint(spec, point, out, options);
      LogResult(out, point, result, 0);
      tally.Add(point, result, -1, args.quiet);
    }
  };
  std::vector<std::thread> threads;
  for (int j = 1; j < args.jobs; ++j) threads.emplace_back(worker);
  worker();
  for (std::thread& t : threads) t.join();
  return tally.Finish(out, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
}

#ifdef IMBUE_WITH_MPI

constexpr int kTagReady = 1;   // worker -> 0: {finished point or -1, outcome, seconds x 1000}
constexpr int kTagWork = 2;    // 0 -> worker: {point index}
constexpr int kTagStop = 3;    // 0 -> worker: no more points

bool LaunchedByMpi() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"}) {
    if (std::getenv(name) != nullptr) return true;
  }
  return false;
}

// Rank 0 hands out the points one at a time as ranks ask (runs differ in
// length, so a static split would leave ranks idle) and gathers every
// point's outcome. Each worker logs its own points' events as they happen
// (one O_APPEND write a line): a point that finished is in the log even if
// rank 0 dies before it hears of it (issue 33, class 10). It polls rather than blocking in MPI_Recv,
// whose busy wait would take a core from the workers.
int Coordinate(const SweepSpec& spec, const SweepArgs& args, const std::string& out, int size,
               const std::function<bool()>& should_stop) {
  Tally tally;
  tally.total = static_cast<int>(spec.points);
  const auto start = std::chrono::steady_clock::now();
  size_t next = 0;
  int working = size - 1;
  // Finished points are counted at once and never handed out.
  std::vector<int> queue;
  for (int64_t i = 0; i < spec.points; ++i) {
    const SweepPoint point = SweepPointAt(spec, i);
    if (ReadPointState(out, point) == PointState::kFinished) {
      tally.Add(point, PointResult{PointResult::kSkipped, "", 0}, -1, args.quiet);
    } else {
      queue.push_back(static_cast<int>(i));
    }
  }
  while (working > 0) {
    int flag = 0;
    MPI_Status status;
    MPI_Iprobe(MPI_ANY_SOURCE, kTagReady, MPI_COMM_WORLD, &flag, &status);
    if (!flag) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      continue;
    }
    long long message[3];
    MPI_Recv(message, 3, MPI_LONG_LONG, status.MPI_SOURCE, kTagReady, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    const int rank = status.MPI_SOURCE;
    if (message[0] >= 0 && message[0] < spec.points) {
      const SweepPoint point = SweepPointAt(spec, message[0]);
      PointResult result;
      result.outcome = static_cast<PointResult::Outcome>(message[1]);
      result.seconds = static_cast<double>(message[2]) / 1000.0;
      if (result.outcome == PointResult::kBusy || result.outcome == PointResult::kChanged) {
        result.error = result.outcome == PointResult::kBusy ? "another process is running it"
                                                            : "it holds a run of other settings (see its rank's output)";
      } else if (result.outcome == PointResult::kFailed) {
        // The worker wrote the error into the point's record.
        const StatusOr<std::string> record = ReadFile((fs::path(out) / point.name / "point.json").string());
        const nlohmann::json parsed =
            record.ok() ? nlohmann::json::parse(*record, nullptr, false) : nlohmann::json();
        result.error = parsed.is_object() ? parsed.value("error", "see point.json") : "see point.json";
      }
      tally.Add(point, result, rank, args.quiet);
    }
    if (next < queue.size() && !should_stop()) {
      int index = queue[next++];
      MPI_Send(&index, 1, MPI_INT, rank, kTagWork, MPI_COMM_WORLD);
    } else {
      int none = -1;
      MPI_Send(&none, 1, MPI_INT, rank, kTagStop, MPI_COMM_WORLD);
      --working;
    }
  }
  return tally.Finish(out, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
}

void Work(const SweepSpec& spec, const std::string& out, const PointRunOptions& options, int rank) {
  long long message[3] = {-1, 0, 0};
  while (true) {
    MPI_Send(message, 3, MPI_LONG_LONG, 0, kTagReady, MPI_COMM_WORLD);
    int index = -1;
    MPI_Status status;
    MPI_Recv(&index, 1, MPI_INT, 0, MPI_ANY_TAG, MPI_COMM_WORLD, &status);
    if (status.MPI_TAG == kTagStop) return;
    const SweepPoint point = SweepPointAt(spec, index);
    Log(out, point, EventFor(ReadPointState(out, point)), rank);
    const PointResult result = RunPoint(spec, point, out, options);
    LogResult(out, point, result, rank);
    if (result.outcome == PointResult::kChanged) std::fprintf(stderr, "imbue: %s\n", result.error.c_str());
    message[0] = index;
    message[1] = static_cast<long long>(result.outcome);
    message[2] = static_cast<long long>(std::llround(result.seconds * 1000.0));
  }
}

#endif  // IMBUE_WITH_MPI

int RunSweep(const SweepArgs& args, const std::function<bool()>& should_stop) {
  std::vector<ConfigOverride> sets;
  for (const std::string& text : args.sets) {
    const StatusOr<ConfigOverride> parsed = ParseOverride(text);
    if (!parsed.ok()) return Fail(parsed.message());
    sets.push_back(*parsed);
  }
  if (args.jobs < 1) return Fail(fmt::format("--jobs: expected at least 1, got {}", args.jobs));
  // --list needs no point's config: it reads the sweep file and the points' files only.
  StatusOr<SweepSpec> loaded = LoadSweep(args.sweep_path, sets, /*check_points=*/!args.list);
  if (!loaded.ok()) return Fail(loaded.message());
  const SweepSpec& spec = *loaded;
  const std::string out =
      args.out.empty() ? (fs::path("runs") / "sweeps" / fs::path(args.sweep_path).stem()).string() : args.out;

  if (args.list) {
    std::string text;
    for (int64_t i = 0; i < spec.points; ++i) {
      const SweepPoint point = SweepPointAt(spec, i);
      const PointState state = ReadPointState(out, point);
      const char* what = state != PointState::kFinished && PointIsRunning(out, point) ? "running"
                         : state == PointState::kFinished                             ? "done"
                         : state == PointState::kInterrupted                          ? "interrupted"
                         : state == PointState::kFailed                               ? "failed"
                                                                                      : "new";
      text += fmt::format("{}\t{}\t{}\n", point.index, what, point.name);
      if (text.size() > (1 << 16)) {
        std::fputs(text.c_str(), stdout);
        text.clear();
      }
    }
    std::fputs(text.c_str(), stdout);
    return 0;
  }

  // The thread budget: jobs x the threads one run keeps busy.
  const int threads_per_run = spec.threads_per_run;
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));

  bool under_mpi = false;
  int rank = 0, size = 1;
#ifdef IMBUE_WITH_MPI
  under_mpi = LaunchedByMpi();
  if (under_mpi) {
    MPI_Init(nullptr, nullptr);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &size);
  }
#endif
  auto finish = [&](int code) {
#ifdef IMBUE_WITH_MPI
    if (under_mpi) MPI_Finalize();
#endif
    return code;
  };
  if (args.index >= 0 && under_mpi && size > 1) {
    return finish(Fail("--index runs one point (a Slurm array task's); under mpirun the ranks share all points"));
  }
  if (under_mpi && size > 1 && args.jobs != 1) {
    return finish(Fail("--jobs: under mpirun each rank runs one point at a time; start more ranks instead"));
  }
  if (args.jobs * threads_per_run > cores && !args.oversubscribe) {
    return finish(Fail(fmt::format(
        "--jobs {} x {} threads per run (train.threads, train.agent_threads, train.batch_threads) = {} busy "
        "threads on {} cores: lower --jobs, set the runs' threads with --set, or pass --oversubscribe",
        args.jobs, threads_per_run, args.jobs * threads_per_run, cores)));
  }
  PointRunOptions options;
  options.should_stop = should_stop;
  options.rerun_changed = args.rerun_changed;
  // Rank 0 checks the points already there and writes sweep.json; every
  // rank learns the outcome, so that a refusal ends the whole job.
  int setup = 0;
  if (rank == 0) {
    // Before sweep.json claims this sweep's settings: every point already in
    // the directory must hold a run of them (or be run again, rerun_changed).
    int changed = 0;
    std::string first_change;
    for (int64_t i = 0; i < spec.points && !args.rerun_changed; ++i) {
      if (args.index >= 0 && i != args.index) continue;
      const SweepPoint point = SweepPointAt(spec, i);
      if (ReadPointState(out, point) == PointState::kNew) continue;
      const StatusOr<PointIdentity> identity = ResolvePointIdentity(spec, point);
      const Status same = identity.ok() ? CheckPointIdentity(out, point, *identity) : identity.status();
      if (!same.ok() && changed++ == 0) first_change = same.message();
    }
    if (changed > 0) {
      setup = Fail(fmt::format("{}: {}{}; nothing was run", out, first_change,
                               changed > 1 ? fmt::format(" ({} more such points)", changed - 1) : ""));
    } else if (const Status manifest = WriteSweepManifest(spec, out); !manifest.ok()) {
      setup = Fail(manifest.message());
    }
  }
#ifdef IMBUE_WITH_MPI
  // Also the barrier: no rank goes on before rank 0 has made the sweep directory.
  if (under_mpi) MPI_Bcast(&setup, 1, MPI_INT, 0, MPI_COMM_WORLD);
#endif
  if (setup != 0) return finish(setup);

  if (args.index >= 0) {
    // One point: a Slurm array task's ($SLURM_ARRAY_TASK_ID).
    if (args.index >= spec.points) {
      return finish(Fail(fmt::format("--index {}: the sweep has points 0 to {}", args.index, spec.points - 1)));
    }
    const SweepPoint point = SweepPointAt(spec, args.index);
    const PointState state = ReadPointState(out, point);
    if (state != PointState::kFinished) Log(out, point, EventFor(state), args.index);
    const PointResult result = RunPoint(spec, point, out, options);
    LogResult(out, point, result, args.index);
    std::fprintf(stderr, "%s: %s%s\n", point.name.c_str(), OutcomeName(result.outcome),
                 result.error.empty() ? "" : (": " + result.error).c_str());
    if (result.outcome == PointResult::kChanged) return finish(Fail(result.error));
    return finish(result.outcome == PointResult::kFailed ? 1 : 0);
  }
#ifdef IMBUE_WITH_MPI
  if (under_mpi && size > 1) {
    int code = 0;
    if (rank == 0) {
      code = Coordinate(spec, args, out, size, should_stop);
    } else {
      Work(spec, out, options, rank);
    }
    MPI_Bcast(&code, 1, MPI_INT, 0, MPI_COMM_WORLD);
    return finish(code);
  }
#endif
  return finish(RunLocally(spec, args, out, options));
}

}  // namespace

CLI::App* AddSweepCommand(CLI::App& app, SweepArgs* args) {
  CLI::App* sweep = app.add_subcommand(
      "sweep", "Train and evaluate a base config at every point of a grid of config values (a sweep file:\n"
               "base, [set], [axes], [[zip]], [eval]). Finished points are never run again, interrupted ones\n"
               "resume, failed ones are recorded and retried on the next start. Under mpirun the ranks share\n"
               "the points (rank 0 hands them out).");
  sweep->add_option("sweep", args->sweep_path, "The sweep file, e.g. configs/sweeps/price-of-character.toml")
      ->required();
  sweep->add_option("--out", args->out, "The sweep directory (default runs/sweeps/NAME)");
  AddIntegerOption(sweep, "--jobs", &args->jobs, 1, 1024, "Points run side by side on this machine");
  sweep->add_option("--set", args->sets, "Override a key in every point, e.g. --set train.iterations=50")
      ->take_all();
  sweep->add_flag("--oversubscribe", args->oversubscribe,
                  "Allow more busy threads (jobs x threads per run) than cores");
  AddIntegerOption(sweep, "--index", &args->index, 0, 100000000,
                   "Run only point I (0-based), e.g. --index $SLURM_ARRAY_TASK_ID in a Slurm job array");
  sweep->add_flag("--rerun-changed", args->rerun_changed,
                  "Train again, from their start, the points whose directories hold a run of other settings\n"
                  "(without it such a point refuses the sweep, naming the first setting that differs)");
  sweep->add_flag("--list", args->list, "List the points with their state; run nothing");
  sweep->add_flag("--quiet,-q", args->quiet, "Report only failures and the summary");
  return sweep;
}

CLI::App* AddReportCommand(CLI::App& app, ReportArgs* args) {
  CLI::App* report = app.add_subcommand(
      "report", "Tables (CSV and Markdown) of a sweep's runs and of its settings over seeds (mean, 95% CI),\n"
                "and its figures: the price of character (return against the distance to the prior, the\n"
                "Pareto front marked) and each measure against lambda per regularizer.");
  report->add_option("sweep_dir", args->sweep_dir, "A directory written by 'imbue sweep'")->required();
  report->add_option("--out", args->out, "Where the tables and figures go (default SWEEP_DIR/report)");
  report->add_flag("--no-figures", args->no_figures, "Tables only");
  return report;
}

int RunSweepCommand(const SweepArgs& args) {
  InstallStopHandlers();
  const int code = RunSweep(args, [] { return StopSignal() != 0; });
  return StopSignal() != 0 ? 128 + StopSignal() : code;
}

int RunReportCommand(const ReportArgs& args) {
  std::string plot_script;
  if (!args.no_figures) {
    std::string error;
    plot_script = FindPlotScript(args.argv0, &error);
    if (plot_script.empty()) return Fail(error);
  }
  const std::string out = args.out.empty() ? (fs::path(args.sweep_dir) / "report").string() : args.out;
  const StatusOr<SweepReport> report = BuildSweepReport(args.sweep_dir);
  if (!report.ok()) return Fail(report.message());
  const Status written = WriteSweepReport(*report, out);
  if (!written.ok()) return Fail(written.message());
  std::fprintf(stderr, "report of %s: %zu runs, %zu settings: %s/{runs,settings}.{csv,md}\n", args.sweep_dir.c_str(),
               report->runs.size(), report->settings.size(), out.c_str());
  if (args.no_figures) return 0;
  const fs::path script = fs::path(plot_script).parent_path() / "imbue_report_plot.py";
  if (!fs::exists(script)) return Fail(fmt::format("{}: the report's figure script is missing", script.string()));
  std::vector<std::string> command = {"/usr/bin/python3", script.string(), out};
  const pid_t child = fork();
  if (child == 0) {
    std::vector<char*> argv;
    for (std::string& part : command) argv.push_back(part.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    std::fprintf(stderr, "imbue: error: cannot run /usr/bin/python3 (install python3-matplotlib)\n");
    _exit(127);
  }
  int status = 0;
  if (child < 0 || waitpid(child, &status, 0) < 0 || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    return Fail(fmt::format("the report's figures ({}) failed; the tables are written", script.string()));
  }
  return 0;
}

}  // namespace imbue::cli
