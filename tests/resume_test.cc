// Continuing a run: a trainer restored from a checkpoint continues bit for bit
// like the one never stopped; RestoreState refuses inconsistent states without
// changing anything; a run directory stopped by a signal and resumed ends equal
// to the uninterrupted run, and ResumeRunDirectory refuses what it cannot
// continue without touching the directory.

#include <csignal>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <sstream>
#include <ostream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "imbue/config/config.h"
#include "imbue/train/checkpoint.h"
#include "imbue/train/run.h"
#include "imbue/train/trainer.h"
#include "test_util.h"
#include "train_state_util.h"

namespace imbue {
namespace {

namespace fs = std::filesystem;
using imbue::testing::Capture;
using imbue::testing::DataRows;
using imbue::testing::DecodeGridStates;
using imbue::testing::EncodeGridStates;
using imbue::testing::OnGrids;
using imbue::testing::DirectorySnapshot;
using imbue::testing::ReadAll;
using imbue::testing::SameBits;
using imbue::testing::SameMetrics;
using imbue::testing::SameState;
using imbue::testing::SmallPreset;
using imbue::testing::Snapshot;
using imbue::testing::TempDir;
using imbue::testing::WithoutTimings;
using imbue::testing::WriteAll;

// ---- In process: CaptureState, the bytes, RestoreState into a fresh trainer ----

struct ResumeCase {
  std::string name;
  std::string preset;
  std::vector<ConfigOverride> overrides;
};

// gtest prints a parameter in test listings: its name, not its bytes.
void PrintTo(const ResumeCase& c, std::ostream* out) { *out << c.name; }

std::vector<ResumeCase> ResumeCases() {
  return {
      {"Single", "paper-single.toml", {{"train.batch_threads", "1"}}},
      {"SingleGumbel", "paper-single.toml", {{"explore.kind", "gumbel"}}},
      // 40 transitions: the ring wraps during iteration 3, mid-iteration.
      {"SingleReplayWraps", "paper-single.toml", {{"replay.capacity", "40"}}},
      {"SingleBatchThreads", "paper-single.toml", {{"train.batch_threads", "2"}}},
      {"DualTwoAgentThreads", "paper-dual.toml", {{"train.agent_threads", "2"}}},
      // The dual steps every other iteration: a resume continues from the lambda they reached.
      {"SingleAutoLambda", "paper-single.toml", {{"algo.lambda", "\"auto\""}, {"algo.lambda_interval", "2"}}},
      {"DualAutoLambdaOneAgent",
       "paper-dual.toml",
       {{"agents[1].lambda", "\"auto\""}, {"algo.lambda_interval", "3"}, {"train.agent_threads", "2"}}},
      {"DualGumbelExecutedReplayWraps",
       "paper-dual.toml",
       {{"train.agent_threads", "2"}, {"explore.kind", "gumbel"}, {"explore.stored", "executed"},
        {"replay.capacity", "40"}}},
  };
}

class ResumeInProcess : public ::testing::TestWithParam<ResumeCase> {};

// Runs k iterations, captures, serializes, parses, restores into a fresh
// trainer and runs the rest: every later iteration's metrics (but its timings)
// and the final state equal the uninterrupted trainer's, bit for bit.
TEST_P(ResumeInProcess, ContinuesBitForBitFromEverySplit) {
  const RunConfig config = SmallPreset(GetParam().preset, GetParam().overrides);
  const int total = config.train.iterations;
  ASSERT_GE(total, 4);
  Trainer reference(config);
  std::vector<IterationMetrics> expected;
  for (int it = 0; it < total; ++it) {
    expected.push_back(reference.RunIteration());
    ASSERT_TRUE(expected.back().divergence.empty()) << expected.back().divergence;
  }
  const TrainerState final_state = Capture(reference);
  // What the run exercised: episodes across iterations, updates, tests, and a wrapped ring where configured.
  EXPECT_GT(final_state.episodes, 0);
  EXPECT_GT(final_state.optimizers[0].step, 0);
  EXPECT_TRUE(expected[3].test_return.has_value());
  for (size_t i = 0; i < config.agents.size(); ++i) {
    // An automatic lambda moved; a fixed one is the config's.
    ASSERT_EQ(final_state.lambdas.size(), config.agents.size());
    if (config.agents[i].auto_lambda) {
      EXPECT_NE(final_state.lambdas[i], config.algo.dual.initial) << "agent " << i;
    } else {
      EXPECT_EQ(final_state.lambdas[i], config.agents[i].lambda) << "agent " << i;
    }
  }
  const int64_t steps = static_cast<int64_t>(total) * config.train.steps_per_iteration;
  if (config.replay_capacity < steps) {
    EXPECT_EQ(final_state.replay.size, config.replay_capacity);
    EXPECT_EQ(final_state.replay.next, steps % config.replay_capacity);
  }

  for (int k : {0, 1, total / 2, total - 1}) {
    SCOPED_TRACE(::testing::Message() << "stopped after " << k << " iterations");
    Trainer first(config);
    for (int it = 0; it < k; ++it) first.RunIteration();
    Checkpoint checkpoint;
    checkpoint.config_toml = RunConfigToToml(config);
    first.CaptureState(&checkpoint.trainer);
    const std::string bytes = SerializeCheckpoint(checkpoint);
    Checkpoint parsed;
    const Status parse = ParseCheckpoint(bytes, &parsed);
    ASSERT_TRUE(parse.ok()) << parse.message();

    Trainer second(config);
    const Status restore = second.RestoreState(parsed.trainer);
    ASSERT_TRUE(restore.ok()) << restore.message();
    EXPECT_TRUE(SameState(Capture(second), checkpoint.trainer));
    EXPECT_EQ(second.iteration(), k);
    for (int it = k; it < total; ++it) {
      const IterationMetrics& m = second.RunIteration();
      ASSERT_TRUE(SameMetrics(m, expected[it]));
    }
    EXPECT_TRUE(SameState(Capture(second), final_state));
  }
}

// Nothing of the restored trainer's own initialization survives a restore: a
// trainer built from another seed continues the same way.
TEST_P(ResumeInProcess, RestoreOverridesEverythingTheTrainerStartedWith) {
  const RunConfig config = SmallPreset(GetParam().preset, GetParam().overrides);
  RunConfig other_seed = config;
  other_seed.seed = config.seed + 1000;
  Trainer reference(config);
  const int k = config.train.iterations / 2;
  for (int it = 0; it < k; ++it) reference.RunIteration();
  Trainer other(other_seed);
  other.RunIteration();  // Moves its generators, fills its replay, steps its optimizers.
  const Status restore = other.RestoreState(Capture(reference));
  ASSERT_TRUE(restore.ok()) << restore.message();
  EXPECT_TRUE(SameState(Capture(other), Capture(reference)));
  for (int it = k; it < config.train.iterations; ++it) {
    ASSERT_TRUE(SameMetrics(other.RunIteration(), reference.RunIteration()));
  }
  EXPECT_TRUE(SameState(Capture(other), Capture(reference)));
}

INSTANTIATE_TEST_SUITE_P(Configs, ResumeInProcess, ::testing::ValuesIn(ResumeCases()),
                         [](const ::testing::TestParamInfo<ResumeCase>& info) { return info.param.name; });

// ---- RestoreState's checks ----

struct Mutation {
  std::string label;
  std::function<void(TrainerState&)> apply;
  std::vector<std::string> expected;  // Each must be in the message.
};

TEST(RestoreState, RefusesEachInconsistentPartNamingItAndChangesNothing) {
  const RunConfig config = SmallPreset("paper-dual.toml", {{"train.agent_threads", "1"}});
  ASSERT_EQ(config.num_agents(), 2);
  Trainer source(config);
  for (int it = 0; it < 5; ++it) source.RunIteration();
  const TrainerState good = Capture(source);
  ASSERT_LT(good.replay.size, good.replay.capacity);  // Not full: next must equal size.
  ASSERT_GT(good.replay.size, 1);
  const float nan = std::numeric_limits<float>::quiet_NaN();

  const std::vector<Mutation> mutations = {
      {"one network missing", [](TrainerState& s) { s.networks.pop_back(); }, {"7 networks", "describes 8"}},
      {"one network too many", [](TrainerState& s) { s.networks.push_back(s.networks[0]); }, {"9 networks"}},
      {"a NaN parameter", [&](TrainerState& s) { s.networks[5].parameters(3) = nan; },
       {"agent 1 critic", "non-finite parameter"}},
      {"an infinite target parameter",
       [](TrainerState& s) { s.networks[3].parameters(0) = std::numeric_limits<float>::infinity(); },
       {"agent 0 target critic", "non-finite"}},
      {"networks of two agents swapped", [](TrainerState& s) { std::swap(s.networks[1], s.networks[2]); },
       {"architecture", "agent 0 critic"}},
      {"an optimizer missing", [](TrainerState& s) { s.optimizers.pop_back(); }, {"3 optimizers"}},
      {"optimizer moments of the wrong size",
       [](TrainerState& s) { s.optimizers[3].first_moment.conservativeResize(s.optimizers[3].first_moment.size() - 1); },
       {"agent 1 critic optimizer", "moments"}},
      {"a negative optimizer step", [](TrainerState& s) { s.optimizers[0].step = -1; },
       {"agent 0 actor optimizer", "negative step"}},
      {"a NaN optimizer moment", [&](TrainerState& s) { s.optimizers[2].second_moment(0) = nan; },
       {"agent 1 actor optimizer", "non-finite"}},
      {"a negative second moment", [](TrainerState& s) { s.optimizers[1].second_moment(0) = -1.0f; },
       {"agent 0 critic optimizer", "negative second moment"}},
      {"an optimizer step no run of this config reaches",
       [](TrainerState& s) { s.optimizers[0].step = std::numeric_limits<int64_t>::max(); },
       {"agent 0 actor optimizer", "step"}},
      {"replay capacity mismatch", [](TrainerState& s) { s.replay.capacity += 1; }, {"replay", "capacity"}},
      {"replay next slot not its size while not full", [](TrainerState& s) { s.replay.next = s.replay.size - 1; },
       {"replay", "next slot"}},
      {"replay size above capacity", [](TrainerState& s) { s.replay.size = s.replay.capacity + 1; }, {"replay"}},
      {"replay matrix with too few columns",
       [](TrainerState& s) { s.replay.rewards.conservativeResize(Eigen::NoChange, s.replay.rewards.cols() - 1); },
       {"replay", "matrices"}},
      {"replay matrix with another agent count's rows",
       [](TrainerState& s) {
         s.replay.observations.conservativeResize(s.replay.observations.rows() / 2, Eigen::NoChange);
       },
       {"replay", "rows"}},
      {"env_steps not iteration x steps_per_iteration", [](TrainerState& s) { s.env_steps += 1; }, {"counters"}},
      {"iteration beyond the run",
       [&](TrainerState& s) {
         s.iteration = config.train.iterations + 1;
         s.env_steps = s.iteration * config.train.steps_per_iteration;
       },
       {"counters", "iteration 13 (of 12)"}},
      {"more episodes than steps", [](TrainerState& s) { s.episodes = s.env_steps + 1; }, {"counters"}},
      {"negative episodes", [](TrainerState& s) { s.episodes = -1; }, {"counters"}},
      {"running returns of one agent", [](TrainerState& s) { s.episode_returns.pop_back(); },
       {"running episode returns"}},
      {"a NaN running return",
       [](TrainerState& s) { s.episode_returns[1] = std::numeric_limits<double>::quiet_NaN(); },
       {"running episode returns"}},
      {"a pose outside the grid", OnGrids([](GridState& env, GridState&) { env.poses[0].cell.x = 6; }),
       {"training environment", "agent 0", "outside"}},
      {"a negative y", OnGrids([](GridState& env, GridState&) { env.poses[1].cell.y = -1; }), {"agent 1", "outside"}},
      {"a destination outside the grid",
       OnGrids([](GridState&, GridState& test_env) { test_env.destinations[1] = {0, 6}; }),
       {"testing environment", "agent 1", "destination"}},
      {"heading 4", OnGrids([](GridState& env, GridState&) { env.poses[0].heading = 4; }), {"agent 0", "heading"}},
      {"heading -1", OnGrids([](GridState& env, GridState&) { env.poses[1].heading = -1; }), {"agent 1", "heading"}},
      {"arrived away from the destination",
       OnGrids([](GridState& env, GridState&) {
         env.poses[0].cell = env.destinations[0];
         env.poses[0].cell.x = (env.poses[0].cell.x + 1) % 6;
         env.arrived[0] = 1;
       }),
       {"agent 0", "arrived"}},
      {"an arrived flag of 2", OnGrids([](GridState& env, GridState&) { env.arrived[1] = 2; }), {"agent 1", "arrived"}},
      {"an environment of one agent", OnGrids([](GridState& env, GridState&) { env.poses.pop_back(); }),
       {"1 agents", "has 2"}},
      {"a step count beyond max_steps", OnGrids([](GridState& env, GridState&) { env.step_count = 51; }),
       {"step count 51"}},
      {"a NaN last reward", OnGrids([&](GridState& env, GridState&) { env.rewards[0] = nan; }), {"agent 0", "reward"}},
      {"another environment kind", [](TrainerState& s) { s.env_kind = "maze"; }, {"\"maze\"", "\"grid\""}},
      {"environment bytes cut short", [](TrainerState& s) { s.environments.pop_back(); },
       {"testing environment", "section ENVS"}},
      {"environment bytes left over", [](TrainerState& s) { s.environments += "x"; },
       {"environments", "1 bytes left unread"}},
      {"an all-zero exploration generator", [](TrainerState& s) { s.noise_rng = RngState{}; },
       {"exploration or sampling generator", "all zeros"}},
      {"an all-zero sampling generator", [](TrainerState& s) { s.sample_rng = RngState{}; }, {"all zeros"}},
      {"an all-zero destination generator", OnGrids([](GridState& env, GridState&) { env.rng = RngState{}; }),
       {"training environment", "destination generator", "all zeros"}},
      {"an all-zero testing generator", OnGrids([](GridState&, GridState& test_env) { test_env.rng = RngState{}; }),
       {"testing environment", "destination generator", "all zeros"}},
      {"a pending normal that is infinite",
       [](TrainerState& s) {
         s.noise_rng.has_spare_normal = true;
         s.noise_rng.spare_normal = std::numeric_limits<double>::infinity();
       },
       {"exploration or sampling generator", "non-finite"}},
      {"a NaN in the replay buffer", [&](TrainerState& s) { s.replay.next_observations(0, 0) = nan; },
       {"replay buffer", "non-finite"}},
  };

  for (const Mutation& mutation : mutations) {
    SCOPED_TRACE(mutation.label);
    Trainer target(config), twin(config);
    for (int it = 0; it < 3; ++it) {
      target.RunIteration();
      twin.RunIteration();
    }
    TrainerState bad = good;
    mutation.apply(bad);
    const Status restore = target.RestoreState(bad);
    EXPECT_FALSE(restore.ok());
    const std::string& error = restore.message();
    EXPECT_FALSE(error.empty());
    for (const std::string& part : mutation.expected) {
      EXPECT_NE(error.find(part), std::string::npos) << "'" << part << "' not in: " << error;
    }
    // Unchanged: the same state and the same next iteration as its untouched twin.
    EXPECT_TRUE(SameState(Capture(target), Capture(twin)));
    EXPECT_TRUE(SameMetrics(target.RunIteration(), twin.RunIteration()));
    EXPECT_TRUE(SameState(Capture(target), Capture(twin)));
  }

  // The unmutated state is accepted.
  Trainer target(config);
  const Status restore = target.RestoreState(good);
  EXPECT_TRUE(restore.ok()) << restore.message();
  EXPECT_TRUE(SameState(Capture(target), good));
}

// ---- Run directories ----

// The library prints nothing; options without an on_iteration run to the end.
TrainOptions Quiet() { return TrainOptions{}; }

// Options that stop the run after any iteration in which *flag holds a signal
// number, as the CLI's signal handler makes them.
TrainOptions StopOnFlag(const volatile std::sig_atomic_t* flag) {
  TrainOptions options = Quiet();
  options.on_iteration = [flag](const IterationMetrics& m, const RunProgress& progress) {
    EXPECT_EQ(progress.iteration, m.iteration);
    return *flag == 0;
  };
  return options;
}

Checkpoint LoadOrFail(const std::string& path) {
  Checkpoint checkpoint;
  const Status load = LoadCheckpoint(path, &checkpoint);
  EXPECT_TRUE(load.ok()) << load.message();
  return checkpoint;
}

// Two run directories hold the same run: config, metrics but their timings,
// every checkpoint section but RLOG (by digest), the log's deterministic part,
// the model and the summary's deterministic fields.
void ExpectSameRun(const fs::path& a, const fs::path& b) {
  EXPECT_EQ(ReadAll((a / "config.toml").string()), ReadAll((b / "config.toml").string()));
  const std::string metrics_a = ReadAll((a / "metrics.csv").string());
  EXPECT_EQ(WithoutTimings(metrics_a), WithoutTimings(ReadAll((b / "metrics.csv").string())));
  const Checkpoint ca = LoadOrFail((a / "checkpoint.bin").string());
  const Checkpoint cb = LoadOrFail((b / "checkpoint.bin").string());
  ASSERT_EQ(ca.sections.size(), 8u);
  ASSERT_EQ(cb.sections.size(), 8u);
  for (size_t s = 0; s < ca.sections.size(); ++s) {
    EXPECT_EQ(ca.sections[s].tag, cb.sections[s].tag);
    if (ca.sections[s].tag == "RLOG") continue;
    EXPECT_EQ(ca.sections[s].length, cb.sections[s].length) << ca.sections[s].tag;
    EXPECT_EQ(ca.sections[s].digest, cb.sections[s].digest) << ca.sections[s].tag;
  }
  EXPECT_TRUE(SameState(ca.trainer, cb.trainer));
  EXPECT_TRUE(SameBits(ca.log.train_returns, cb.log.train_returns));
  EXPECT_TRUE(SameBits(ca.log.last_test_return, cb.log.last_test_return));
  EXPECT_EQ(WithoutTimings(ca.log.metrics_csv), WithoutTimings(cb.log.metrics_csv));
  EXPECT_EQ(ca.log.metrics_csv, metrics_a);  // The checkpoint's log is metrics.csv as written.

  StatusOr<LoadedRun> run_a = LoadRunDirectory(a.string());
  ASSERT_TRUE(run_a.ok()) << run_a.message();
  StatusOr<LoadedRun> run_b = LoadRunDirectory(b.string());
  ASSERT_TRUE(run_b.ok()) << run_b.message();
  const auto nets_a = run_a->maddpg->Networks(), nets_b = run_b->maddpg->Networks();
  ASSERT_EQ(nets_a.size(), nets_b.size());
  for (size_t k = 0; k < nets_a.size(); ++k) {
    EXPECT_TRUE(SameBits(nets_a[k]->parameters(), nets_b[k]->parameters())) << NetworkName(k);
  }

  const nlohmann::json sa = nlohmann::json::parse(ReadAll((a / "summary.json").string()));
  const nlohmann::json sb = nlohmann::json::parse(ReadAll((b / "summary.json").string()));
  for (const char* key : {"name", "seed", "agents", "iterations", "env_steps", "episodes", "final_train_return",
                          "final_test_return"}) {
    EXPECT_EQ(sa[key], sb[key]) << key;
  }
}

// One uninterrupted run shared by the tests below, and a helper that starts
// the same run and stops it by a signal after its first iteration.
class RunDirectory : public ::testing::Test {
 protected:
  static RunConfig Config() {
    return SmallPreset("paper-single.toml", {{"train.checkpoint_interval", "5"}, {"replay.capacity", "40"}});
  }

  static void SetUpTestSuite() {
    scratch_ = new TempDir();
    const StatusOr<TrainOutcome> outcome = TrainToDirectory(Config(), scratch_->path() / "reference", Quiet());
    reference_ok_ = outcome.ok();
    reference_error_ = outcome.message();
    if (!outcome.ok()) return;
    EXPECT_FALSE(outcome->stopped);
    EXPECT_EQ(outcome->iteration, Config().train.iterations);
  }
  static void TearDownTestSuite() {
    delete scratch_;
    scratch_ = nullptr;
  }
  void SetUp() override { ASSERT_TRUE(reference_ok_) << reference_error_; }

  static fs::path Reference() { return scratch_->path() / "reference"; }

  // The flag is set before the run starts, as if the signal came during iteration 1.
  static fs::path StoppedRun(const TempDir& dir, int signal = SIGTERM) {
    const fs::path run = dir.path() / "run";
    volatile std::sig_atomic_t stop = signal;
    const StatusOr<TrainOutcome> outcome = TrainToDirectory(Config(), run.string(), StopOnFlag(&stop));
    EXPECT_TRUE(outcome.ok()) << outcome.message();
    if (!outcome.ok()) return run;
    EXPECT_TRUE(outcome->stopped);
    EXPECT_EQ(outcome->iteration, 1);
    return run;
  }

  static TempDir* scratch_;
  static bool reference_ok_;
  static std::string reference_error_;
};
TempDir* RunDirectory::scratch_ = nullptr;
bool RunDirectory::reference_ok_ = false;
std::string RunDirectory::reference_error_;

TEST_F(RunDirectory, StoppedBySignalsAndResumedEndsEqualToTheUninterruptedRun) {
  TempDir dir;
  const fs::path run = StoppedRun(dir, SIGTERM);
  // A checkpoint at iteration 1, its metrics, no summary.
  EXPECT_FALSE(fs::exists(run / "summary.json"));
  EXPECT_EQ(LoadOrFail((run / "checkpoint.bin").string()).trainer.iteration, 1);
  EXPECT_EQ(DataRows(ReadAll((run / "metrics.csv").string())), 1);

  // Resumed with the flag still up: one more iteration each time.
  for (int signal : {SIGTERM, SIGINT}) {
    volatile std::sig_atomic_t stop = signal;
    const int64_t before = LoadOrFail((run / "checkpoint.bin").string()).trainer.iteration;
    const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(run.string(), StopOnFlag(&stop));
    ASSERT_TRUE(outcome.ok()) << outcome.message();
    EXPECT_TRUE(outcome->stopped);
    EXPECT_EQ(outcome->resumed_from, before);
    EXPECT_EQ(outcome->iteration, before + 1);
    EXPECT_FALSE(outcome->already_complete);
    EXPECT_EQ(LoadOrFail((run / "checkpoint.bin").string()).trainer.iteration, before + 1);
    EXPECT_EQ(DataRows(ReadAll((run / "metrics.csv").string())), before + 1);
  }

  volatile std::sig_atomic_t no_signal = 0;
  const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(run.string(), StopOnFlag(&no_signal));
  ASSERT_TRUE(outcome.ok()) << outcome.message();
  EXPECT_FALSE(outcome->stopped);
  EXPECT_EQ(outcome->resumed_from, 3);
  EXPECT_EQ(outcome->iteration, Config().train.iterations);
  EXPECT_FALSE(outcome->already_complete);
  ExpectSameRun(Reference(), run);
  const Checkpoint final_checkpoint = LoadOrFail((run / "checkpoint.bin").string());
  EXPECT_EQ(final_checkpoint.log.sessions, 4);
  EXPECT_EQ(nlohmann::json::parse(ReadAll((run / "summary.json").string()))["sessions"], 4);
  EXPECT_EQ(LoadOrFail((Reference() / "checkpoint.bin").string()).log.sessions, 1);
}

TEST_F(RunDirectory, WithoutItsCheckpointAResumeTrainsFromTheStart) {
  TempDir dir;
  const fs::path run = StoppedRun(dir);
  fs::remove(run / "checkpoint.bin");
  const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(run.string(), Quiet());
  ASSERT_TRUE(outcome.ok()) << outcome.message();
  EXPECT_EQ(outcome->resumed_from, 0);
  EXPECT_EQ(outcome->iteration, Config().train.iterations);
  ExpectSameRun(Reference(), run);
}

TEST_F(RunDirectory, AnEditedConfigIsRefusedNamingTheFirstDifferenceAndNothingChanges) {
  TempDir dir;
  const fs::path run = StoppedRun(dir);
  const std::string config_path = (run / "config.toml").string();
  std::string config = ReadAll(config_path);
  const size_t at = config.find("seed = 1\n");
  ASSERT_NE(at, std::string::npos) << config;
  config.replace(at, 8, "seed = 2");
  WriteAll(config_path, config);
  int line = 1;
  for (size_t k = 0; k < at; ++k) line += config[k] == '\n';

  const DirectorySnapshot before = Snapshot(run);
  const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(run.string(), Quiet());
  EXPECT_FALSE(outcome.ok());
  const std::string& error = outcome.message();
  EXPECT_NE(error.find(config_path), std::string::npos) << error;
  EXPECT_NE(error.find("line " + std::to_string(line) + ":"), std::string::npos) << error;
  // Which line is whose.
  EXPECT_NE(error.find("\"seed = 2\" in config.toml"), std::string::npos) << error;
  EXPECT_NE(error.find("\"seed = 1\" in the checkpoint"), std::string::npos) << error;
  EXPECT_EQ(Snapshot(run), before);
}

TEST_F(RunDirectory, ACompleteRunIsAlreadyCompleteAndUntouched) {
  TempDir dir;
  const fs::path run = dir.path() / "complete";
  fs::copy(Reference(), run, fs::copy_options::recursive);
  const DirectorySnapshot before = Snapshot(run);
  const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(run.string(), Quiet());
  ASSERT_TRUE(outcome.ok()) << outcome.message();
  EXPECT_TRUE(outcome->already_complete);
  EXPECT_EQ(outcome->iteration, Config().train.iterations);
  EXPECT_EQ(outcome->resumed_from, Config().train.iterations);
  EXPECT_EQ(Snapshot(run), before);
}

// Killed after its final checkpoint, before summary.json: the resume writes the summary.
TEST_F(RunDirectory, ARunWithoutItsSummaryGetsOne) {
  TempDir dir;
  const fs::path run = dir.path() / "no-summary";
  fs::copy(Reference(), run, fs::copy_options::recursive);
  fs::remove(run / "summary.json");
  const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(run.string(), Quiet());
  ASSERT_TRUE(outcome.ok()) << outcome.message();
  EXPECT_FALSE(outcome->already_complete);
  EXPECT_EQ(outcome->iteration, Config().train.iterations);
  ASSERT_TRUE(fs::exists(run / "summary.json"));
  ExpectSameRun(Reference(), run);
}

TEST_F(RunDirectory, AMissingDirectoryIsRefused) {
  TempDir dir;
  const std::string missing = dir / "no-such-run";
  const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(missing, Quiet());
  EXPECT_FALSE(outcome.ok());
  const std::string& error = outcome.message();
  EXPECT_NE(error.find(missing), std::string::npos) << error;
  EXPECT_NE(error.find("nothing to resume"), std::string::npos) << error;
  EXPECT_FALSE(fs::exists(missing));
}

TEST_F(RunDirectory, AStaleTemporaryCheckpointIsRemovedAndIgnored) {
  TempDir dir;
  const fs::path run = StoppedRun(dir);
  // A torn write of a killed run: not a checkpoint.
  WriteAll((run / "checkpoint.bin.tmp").string(), "IMBUECKP torn");
  WriteAll((run / "metrics.csv.tmp").string(), "iteration\n");
  const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(run.string(), Quiet());
  ASSERT_TRUE(outcome.ok()) << outcome.message();
  EXPECT_EQ(outcome->resumed_from, 1);
  EXPECT_FALSE(fs::exists(run / "checkpoint.bin.tmp"));
  EXPECT_FALSE(fs::exists(run / "metrics.csv.tmp"));
  ExpectSameRun(Reference(), run);
}

TEST_F(RunDirectory, ACorruptCheckpointIsRefusedNamingItAndNothingChanges) {
  TempDir dir;
  const fs::path run = StoppedRun(dir);
  const std::string path = (run / "checkpoint.bin").string();
  std::string bytes = ReadAll(path);
  bytes[bytes.size() / 2] ^= 0x10;
  WriteAll(path, bytes);
  const DirectorySnapshot before = Snapshot(run);
  const StatusOr<TrainOutcome> outcome = ResumeRunDirectory(run.string(), Quiet());
  EXPECT_FALSE(outcome.ok());
  const std::string& error = outcome.message();
  EXPECT_NE(error.find(path), std::string::npos) << error;
  EXPECT_NE(error.find("checksum"), std::string::npos) << error;
  EXPECT_EQ(Snapshot(run), before);
}

}  // namespace
}  // namespace imbue
