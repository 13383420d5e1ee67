// The imbue binary end to end: bad inputs exit 2 and write nothing; a short
// train then eval produce the documented files and consistent JSON.

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "imbue/nn/matmul.h"
#include "test_util.h"

#ifndef IMBUE_CLI_PATH
#error "IMBUE_CLI_PATH must name the imbue binary"
#endif

namespace imbue {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using imbue::testing::CliResult;
using imbue::testing::Quote;
using imbue::testing::ReadAll;
using imbue::testing::RunCli;
using imbue::testing::TempDir;
using imbue::testing::WriteAll;

// Iterations of kGoodConfig that take about 2 s: long enough for a second
// process to find the first one running.
const char* const kLongIterations = "3000";

// A small, valid config: the spec's environment and one right-turning agent.
const char* const kGoodConfig = R"(name = "cli-test"
seed = 4

[env]
observation = "heading"

[[agents]]
prior = [0.0, 0.6, 0.4]

[algo]
hidden_width = 16

[train]
iterations = 5
test_interval = 5
test_episodes = 2
)";

// kGoodConfig with `line` put into `[table]`: inserted under its header, or a
// new table appended when kGoodConfig has none (TOML forbids defining a table twice).
std::string GoodConfigWith(const std::string& table, const std::string& line) {
  std::string text = kGoodConfig;
  const std::string header = "[" + table + "]\n";
  const size_t at = text.find(header);
  if (at == std::string::npos) return text + "\n" + header + line + "\n";
  return text.insert(at + header.size(), line + "\n");
}

std::string Replace(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

struct BadConfig {
  std::string label;
  std::string toml;
  std::string key;  // The message must name it.
};

std::vector<BadConfig> BadConfigs() {
  return {
      {"unknown key", GoodConfigWith("algo", "lamda = 2.0"), "algo.lambda"},
      {"wrong type", GoodConfigWith("train", "steps_per_iteration = \"ten\""), "train.steps_per_iteration"},
      {"wrong type of iterations", Replace(kGoodConfig, "iterations = 5", "iterations = \"ten\""),
       "train.iterations"},
      {"negative prior entry", std::string(kGoodConfig) + "\n[[agents]]\nprior = [-0.2, 0.6, 0.6]\n",
       "agents[1].prior"},
      {"prior sum", std::string(kGoodConfig) + "\n[[agents]]\nprior = [0.3, 0.6, 0.4]\n", "agents[1].prior"},
      {"prior length", std::string(kGoodConfig) + "\n[[agents]]\nprior = [0.4, 0.6]\n", "agents[1].prior"},
      {"negative lambda", GoodConfigWith("algo", "lambda = -2.0"), "algo.lambda"},
      {"gamma above 1", GoodConfigWith("algo", "gamma = 1.01"), "algo.gamma"},
      {"gamma below 0", GoodConfigWith("algo", "gamma = -0.5"), "algo.gamma"},
      {"tau zero", GoodConfigWith("algo", "tau = 0.0"), "algo.tau"},
      {"tau above 1", GoodConfigWith("algo", "tau = 1.2"), "algo.tau"},
      {"batch above capacity", GoodConfigWith("algo", "batch_size = 4096"), "algo.batch_size"},
      {"start outside", GoodConfigWith("env", "start = [6, 0]"), "env.start"},
      {"start negative", GoodConfigWith("env", "start = [0, -1]"), "env.start"},
  };
}

TEST(Cli, EveryBadConfigExitsTwoAndCreatesNothing) {
  TempDir dir;
  for (const BadConfig& bad : BadConfigs()) {
    SCOPED_TRACE(bad.label);
    const std::string config = dir / "bad.toml";
    WriteAll(config, bad.toml);
    const std::string out = dir / "run-out";
    const CliResult r = RunCli({"train", config, "--out", out, "-q"}, dir);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_FALSE(fs::exists(out)) << "the run directory was created";
    EXPECT_NE(r.err.find(bad.key), std::string::npos) << r.err;
  }
}

TEST(Cli, BadOverridesExitTwoAndCreateNothing) {
  TempDir dir;
  const std::string config = dir / "good.toml";
  WriteAll(config, kGoodConfig);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"train.iteratons=5", "train.iterations"},
      {"algo.gamma=7", "algo.gamma"},
      {"agents[0].prior=[0.5,0.6,0.4]", "agents[0].prior"},
      {"noequals", "noequals"},
  };
  for (const auto& [set, key] : cases) {
    SCOPED_TRACE(set);
    const std::string out = dir / "run-out";
    const CliResult r = RunCli({"train", config, "--set", set, "--out", out, "-q"}, dir);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_FALSE(fs::exists(out));
    EXPECT_NE(r.err.find(key), std::string::npos) << r.err;
  }
}

TEST(Cli, MissingConfigFileExitsTwo) {
  TempDir dir;
  const std::string out = dir / "run-out";
  const CliResult r = RunCli({"train", dir / "nope.toml", "--out", out, "-q"}, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("nope.toml"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(Cli, DryRunPrintsTheResolvedConfigAndWritesNothing) {
  TempDir dir;
  const std::string config = dir / "good.toml";
  WriteAll(config, kGoodConfig);
  const std::string out = dir / "run-out";
  const CliResult r = RunCli({"train", config, "--set", "seed=9", "--dry-run", "--out", out}, dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_NE(r.out.find("seed = 9"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("hidden_width = 16"), std::string::npos) << r.out;
}

TEST(Cli, EvalOfAMissingDirectoryExitsTwoNamingIt) {
  TempDir dir;
  const std::string missing = dir / "no-such-run";
  const CliResult r = RunCli({"eval", missing}, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(missing), std::string::npos) << r.err;
}

TEST(Cli, EvalOfADirectoryWithoutACheckpointExitsTwoNamingIt) {
  TempDir dir;
  const std::string empty = dir / "empty-run";
  fs::create_directories(empty);
  CliResult r = RunCli({"eval", empty}, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(empty), std::string::npos) << r.err;

  // A config but no checkpoint: the message names the missing checkpoint.
  WriteAll(dir / "empty-run/config.toml", kGoodConfig);
  r = RunCli({"eval", empty}, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("checkpoint.bin"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(empty), std::string::npos) << r.err;
}

// One short training run shared by the tests below.
class CliTrained : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    WriteAll(*dir_ / "good.toml", kGoodConfig);
    run_dir_ = *dir_ / "run";
    train_result_ = new CliResult(RunCli({"train", *dir_ / "good.toml", "--set", "train.iterations=5", "--set",
                                          "algo.hidden_width=16", "--out", run_dir_, "-q"},
                                         *dir_));
  }
  static void TearDownTestSuite() {
    delete train_result_;
    delete dir_;
  }
  void SetUp() override { ASSERT_EQ(train_result_->exit_code, 0) << train_result_->err; }

  static TempDir* dir_;
  static std::string run_dir_;
  static CliResult* train_result_;
};
TempDir* CliTrained::dir_ = nullptr;
std::string CliTrained::run_dir_;
CliResult* CliTrained::train_result_ = nullptr;

TEST_F(CliTrained, TrainWritesTheRunDirectory) {
  for (const char* name : {"config.toml", "metrics.csv", "checkpoint.bin", "summary.json"}) {
    EXPECT_TRUE(fs::exists(fs::path(run_dir_) / name)) << name;
  }
  // metrics.csv: a header and one row per iteration.
  std::istringstream metrics(ReadAll(run_dir_ + "/metrics.csv"));
  std::string line;
  int lines = 0;
  while (std::getline(metrics, line)) ++lines;
  EXPECT_EQ(lines, 1 + 5);
  const json summary = json::parse(ReadAll(run_dir_ + "/summary.json"));
  EXPECT_EQ(summary["name"], "cli-test");
  EXPECT_EQ(summary["seed"], 4);
  EXPECT_EQ(summary["iterations"], 5);
  EXPECT_EQ(summary["agents"], 1);
  EXPECT_EQ(summary["env_steps"], 5 * 256);
  // What its "auto" became here: the kernel its products ran on.
  EXPECT_EQ(summary["matmul_kernel"], nn::BlockedMatmulAvailable() ? "blocked" : "eigen");
  // The saved config is the resolved one, overrides included.
  const std::string config = ReadAll(run_dir_ + "/config.toml");
  EXPECT_NE(config.find("hidden_width = 16"), std::string::npos) << config;
  EXPECT_NE(config.find("iterations = 5"), std::string::npos) << config;
}

// A tuned preset asks for "fastest": bf16 where this build has it, never a
// refusal where it does not, and the summary says which ran.
TEST(Cli, APresetOnFastestRunsAndItsSummaryNamesTheKernel) {
  TempDir dir;
  const std::string run = dir / "run";
  const CliResult r = RunCli({"train", std::string(IMBUE_SOURCE_DIR) + "/configs/paper-dual.toml", "--set",
                              "train.iterations=2", "--set", "algo.hidden_width=16", "--out", run, "-q"},
                             dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json summary = json::parse(ReadAll(run + "/summary.json"));
  const char* expected = nn::Bf16MatmulAvailable() ? "bf16" : nn::BlockedMatmulAvailable() ? "blocked" : "eigen";
  EXPECT_EQ(summary["matmul_kernel"], expected);
  EXPECT_NE(ReadAll(run + "/config.toml").find("matmul = \"fastest\""), std::string::npos);
}

TEST_F(CliTrained, TrainRefusesToOverwriteWithoutForce) {
  const std::string checkpoint = run_dir_ + "/checkpoint.bin";
  const std::string before = ReadAll(checkpoint);
  const CliResult r = RunCli({"train", *dir_ / "good.toml", "--set", "seed=5", "--out", run_dir_, "-q"}, *dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(run_dir_), std::string::npos) << r.err;
  EXPECT_EQ(ReadAll(checkpoint), before);
}

// Every result file guards a run, not checkpoint.bin alone: a finished run
// whose checkpoint was moved away still has its log and its evaluation, which
// a new run must not silently replace or leave beside its own networks.
TEST(Cli, TrainRefusesADirectoryHoldingAnyResultFile) {
  TempDir dir;
  WriteAll(dir / "good.toml", kGoodConfig);
  const std::string run = dir / "run";
  const std::vector<std::string> train = {"train", dir / "good.toml", "--set", "train.iterations=3",
                                          "--out", run, "-q"};
  ASSERT_EQ(RunCli(train, dir).exit_code, 0);
  WriteAll(fs::path(run) / "evaluation.json", "{\"of\": \"the first run\"}\n");
  WriteAll(fs::path(run) / "trajectories.jsonl", "{}\n");
  fs::remove(fs::path(run) / "checkpoint.bin");
  for (const char* kept : {"metrics.csv", "summary.json", "evaluation.json", "trajectories.jsonl"}) {
    const std::string before = ReadAll(fs::path(run) / kept);
    const CliResult refused = RunCli(train, dir);
    EXPECT_EQ(refused.exit_code, 2) << kept << ": " << refused.err;
    EXPECT_NE(refused.err.find(std::string("(") + kept + ")"), std::string::npos) << refused.err;
    EXPECT_EQ(ReadAll(fs::path(run) / kept), before) << kept;
    fs::remove(fs::path(run) / kept);  // The next file alone still guards the run.
  }
  // Only the config is left: a train of another config is refused, of the same one goes ahead.
  std::vector<std::string> other = train;
  other.insert(other.end(), {"--set", "seed=8"});
  const CliResult another = RunCli(other, dir);
  EXPECT_EQ(another.exit_code, 2) << another.err;
  EXPECT_NE(another.err.find("(config.toml)"), std::string::npos) << another.err;
  EXPECT_EQ(RunCli(train, dir).exit_code, 0);

  // --force starts over and deletes the older run's evaluation with it.
  WriteAll(fs::path(run) / "evaluation.json", "{}\n");
  WriteAll(fs::path(run) / "trajectories.jsonl", "{}\n");
  std::vector<std::string> forced = other;
  forced.push_back("--force");
  ASSERT_EQ(RunCli(forced, dir).exit_code, 0);
  EXPECT_FALSE(fs::exists(fs::path(run) / "evaluation.json"));
  EXPECT_FALSE(fs::exists(fs::path(run) / "trajectories.jsonl"));
  EXPECT_NE(ReadAll(fs::path(run) / "config.toml").find("seed = 8"), std::string::npos);
}

TEST(Cli, TrainOfADirectorySaysItIsADirectory) {
  TempDir dir;
  fs::create_directories(dir / "a-run");
  const CliResult r = RunCli({"train", dir / "a-run", "-q"}, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("is a directory"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--resume"), std::string::npos) << r.err;
}

// The checkpoint carries its config: resume writes a deleted config.toml back
// from it, byte for byte as train wrote it, and the run ends as it would have.
TEST(Cli, ResumeRecoversADeletedConfigFromTheCheckpoint) {
  TempDir dir;
  WriteAll(dir / "good.toml", kGoodConfig);
  const std::string whole = dir / "whole", cut = dir / "cut";
  auto train = [&](const std::string& out, const char* iterations) {
    return RunCli({"train", dir / "good.toml", "--set", std::string("train.iterations=") + iterations, "--set",
                   "train.checkpoint_interval=2", "--out", out, "-q"},
                  dir);
  };
  ASSERT_EQ(train(whole, "6").exit_code, 0);
  ASSERT_EQ(train(cut, "6").exit_code, 0);
  const std::string config = ReadAll(fs::path(cut) / "config.toml");
  fs::remove(fs::path(cut) / "config.toml");
  fs::remove(fs::path(cut) / "summary.json");
  const CliResult resumed = RunCli({"train", "--resume", cut, "-q"}, dir);
  ASSERT_EQ(resumed.exit_code, 0) << resumed.err;
  EXPECT_EQ(ReadAll(fs::path(cut) / "config.toml"), config);
  EXPECT_TRUE(fs::exists(fs::path(cut) / "summary.json"));
  // The networks are those of the same run never interrupted.
  const CliResult eval_cut = RunCli({"eval", cut, "--episodes", "5", "--json"}, dir);
  const CliResult eval_whole = RunCli({"eval", whole, "--episodes", "5", "--json"}, dir);
  ASSERT_EQ(eval_cut.exit_code, 0) << eval_cut.err;
  EXPECT_TRUE(eval_cut.out == eval_whole.out);
  // Neither file: nothing to resume, said as such.
  fs::remove(fs::path(cut) / "config.toml");
  fs::remove(fs::path(cut) / "checkpoint.bin");
  const CliResult nothing = RunCli({"train", "--resume", cut, "-q"}, dir);
  EXPECT_EQ(nothing.exit_code, 2);
  EXPECT_NE(nothing.err.find("nothing to resume"), std::string::npos) << nothing.err;
}

std::vector<json> ReadJsonLines(const std::string& path) {
  std::vector<json> lines;
  std::istringstream in(ReadAll(path));
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    lines.push_back(json::parse(line));
  }
  return lines;
}

// The spec's step rule, written out independently of the library.
void StepBySpec(int& x, int& y, int& heading, int action) {
  static const int dx[4] = {0, 1, 0, -1}, dy[4] = {1, 0, -1, 0};
  heading = (heading + (action - 1) + 4) % 4;
  const int nx = x + dx[heading], ny = y + dy[heading];
  if (nx >= 0 && nx < 6 && ny >= 0 && ny < 6) {
    x = nx;
    y = ny;
  }
}

// Runs eval --json --trajectories on run_dir and checks the two outputs against
// each other and against the spec's step rule, for any number of agents.
void CheckEvalOutputs(const std::string& run_dir, const TempDir& scratch, const std::vector<json>& priors) {
  const size_t n = priors.size();
  const std::string trajectories = scratch / "trajectories.jsonl";
  const int episodes = 25;
  const CliResult r = RunCli({"eval", run_dir, "--episodes", std::to_string(episodes), "--seed", "7",
                              "--trajectories", trajectories, "--json"},
                             scratch);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json result;
  ASSERT_NO_THROW(result = json::parse(r.out)) << r.out;
  for (const char* key : {"episodes", "seed", "all_arrived_episodes", "mean_return", "agents"}) {
    ASSERT_TRUE(result.contains(key)) << key;
  }
  EXPECT_EQ(result["episodes"], episodes);
  EXPECT_EQ(result["seed"], 7);
  ASSERT_EQ(result["agents"].size(), n);
  for (size_t i = 0; i < n; ++i) {
    const json& agent = result["agents"][i];
    for (const char* key : {"prior", "action_counts", "action_frequencies", "forbidden_actions", "episodes",
                            "arrivals", "success_rate", "mean_steps", "optimal_episodes", "optimal_fraction",
                            "mean_optimality_ratio", "unreachable_episodes"}) {
      ASSERT_TRUE(agent.contains(key)) << key;
    }
    EXPECT_EQ(agent["prior"], priors[i]);
  }

  const std::vector<json> lines = ReadJsonLines(trajectories);
  ASSERT_EQ(lines.size(), static_cast<size_t>(episodes));  // One line per episode.
  std::vector<std::vector<int64_t>> counts(n, std::vector<int64_t>(3, 0));
  std::vector<int64_t> forbidden(n, 0);
  std::vector<int> arrivals(n, 0);
  std::vector<double> step_sums(n, 0.0);
  int all_arrived = 0;
  double return_sum = 0;
  for (int e = 0; e < episodes; ++e) {
    SCOPED_TRACE(::testing::Message() << "episode " << e);
    const json& t = lines[e];
    EXPECT_EQ(t["episode"], e);
    EXPECT_EQ(t["grid"], json::parse("[6, 6]"));
    const int steps = t["steps"];
    EXPECT_GE(steps, 1);
    EXPECT_LE(steps, 50);
    ASSERT_EQ(t["agents"].size(), n);
    bool every_agent_arrived = true;
    size_t longest = 0;
    for (size_t i = 0; i < n; ++i) {
      SCOPED_TRACE(::testing::Message() << "agent " << i);
      const json& a = t["agents"][i];
      EXPECT_EQ(a["prior"], priors[i]);
      EXPECT_EQ(a["start"], json::parse("[3, 0]"));
      EXPECT_EQ(a["start_heading"], 0);
      const int dest_x = a["destination"][0], dest_y = a["destination"][1];
      EXPECT_FALSE(dest_x == 3 && dest_y == 0);
      const json& positions = a["positions"];
      const json& headings = a["headings"];
      const json& actions = a["actions"];
      // One position per step of the episode; one action per step before the agent arrived.
      ASSERT_EQ(positions.size(), static_cast<size_t>(steps));
      ASSERT_EQ(headings.size(), static_cast<size_t>(steps));
      ASSERT_LE(actions.size(), static_cast<size_t>(steps));
      const bool arrived = a["arrived"];
      every_agent_arrived = every_agent_arrived && arrived;
      longest = std::max(longest, actions.size());
      if (arrived) {
        ++arrivals[i];
        step_sums[i] += static_cast<double>(actions.size());
      } else {
        EXPECT_EQ(actions.size(), static_cast<size_t>(steps));  // It acted on every step.
      }
      // Replay the actions with the spec's rule: positions, headings and the return follow.
      int x = 3, y = 0, heading = 0;
      double expected_return = 0;
      for (size_t k = 0; k < actions.size(); ++k) {
        const int action = actions[k];
        ASSERT_GE(action, 0);
        ASSERT_LT(action, 3);
        ++counts[i][action];
        forbidden[i] += priors[i][action].get<double>() == 0.0;
        StepBySpec(x, y, heading, action);
        EXPECT_EQ(positions[k], json::array({x, y})) << "step " << k;
        EXPECT_EQ(headings[k], heading) << "step " << k;
        const bool at_destination = x == dest_x && y == dest_y;
        EXPECT_EQ(at_destination, arrived && k + 1 == actions.size()) << "step " << k;
        expected_return -= std::hypot(dest_x - x, dest_y - y);
      }
      // After arrival the agent stays where it is.
      for (size_t k = actions.size(); k < static_cast<size_t>(steps); ++k) {
        EXPECT_EQ(positions[k], json::array({dest_x, dest_y})) << "step " << k;
        EXPECT_EQ(headings[k], heading) << "step " << k;
      }
      EXPECT_NEAR(a["return"].get<double>(), expected_return, 1e-4);
      return_sum += expected_return;
    }
    EXPECT_EQ(t["terminated"].get<bool>(), every_agent_arrived);
    if (every_agent_arrived) {
      ++all_arrived;
      EXPECT_EQ(static_cast<size_t>(steps), longest);  // It ends when the last agent arrives.
    } else {
      EXPECT_EQ(steps, 50);  // Truncated.
    }
  }
  EXPECT_EQ(result["all_arrived_episodes"], all_arrived);
  EXPECT_EQ(result["all_terminated_episodes"], all_arrived);  // The grid's agents terminate by arriving.
  EXPECT_EQ(result["env"], "grid");
  EXPECT_NEAR(result["mean_return"].get<double>(), return_sum / episodes, 1e-3);
  for (size_t i = 0; i < n; ++i) {
    SCOPED_TRACE(::testing::Message() << "agent " << i);
    const json& agent = result["agents"][i];
    EXPECT_EQ(agent["action_counts"], json(counts[i]));
    EXPECT_EQ(agent["forbidden_actions"], forbidden[i]);
    EXPECT_EQ(agent["arrivals"], arrivals[i]);
    EXPECT_EQ(agent["successes"], arrivals[i]);  // Success on the grid is arrival.
    EXPECT_EQ(agent["episodes"], episodes);
    EXPECT_NEAR(agent["success_rate"].get<double>(), static_cast<double>(arrivals[i]) / episodes, 1e-12);
    if (arrivals[i] > 0) {
      EXPECT_NEAR(agent["mean_steps"].get<double>(), step_sums[i] / arrivals[i], 1e-9);
    }
    EXPECT_LE(agent["optimal_episodes"].get<int>(), arrivals[i]);
    EXPECT_EQ(agent["unreachable_episodes"], 0);  // Straight and one turn direction reach every cell.
    const int64_t total = counts[i][0] + counts[i][1] + counts[i][2];
    ASSERT_GT(total, 0);
    for (int j = 0; j < 3; ++j) {
      EXPECT_NEAR(agent["action_frequencies"][j].get<double>(), static_cast<double>(counts[i][j]) / total, 1e-12);
    }
  }
}

TEST_F(CliTrained, EvalJsonAndTrajectoriesAreConsistent) {
  CheckEvalOutputs(run_dir_, *dir_, {json::parse("[0.0, 0.6, 0.4]")});
}

TEST(CliTwoAgents, EvalJsonAndTrajectoriesAreConsistent) {
  TempDir dir;
  WriteAll(dir / "two.toml", std::string(kGoodConfig) + "\n[[agents]]\nprior = [0.4, 0.6, 0.0]\n");
  const std::string run = dir / "run";
  const CliResult trained = RunCli({"train", dir / "two.toml", "--out", run, "-q"}, dir);
  ASSERT_EQ(trained.exit_code, 0) << trained.err;
  CheckEvalOutputs(run, dir, {json::parse("[0.0, 0.6, 0.4]"), json::parse("[0.4, 0.6, 0.0]")});
}

TEST_F(CliTrained, EvalIsRepeatableForASeed) {
  const CliResult a = RunCli({"eval", run_dir_, "--episodes", "10", "--seed", "3", "--json"}, *dir_);
  const CliResult b = RunCli({"eval", run_dir_, "--episodes", "10", "--seed", "3", "--json"}, *dir_);
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  EXPECT_EQ(a.out, b.out);
  const CliResult text = RunCli({"eval", run_dir_, "--episodes", "10", "--seed", "3"}, *dir_);
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_FALSE(text.out.empty());
  EXPECT_NE(text.out.find("Characterization: 10 episodes (seed 3, env grid, argmax policy)"), std::string::npos)
      << text.out;
  for (const char* part : {"mean mu", "mean return", "mean mu vs prior", "success rate"}) {
    EXPECT_NE(text.out.find(part), std::string::npos) << part << " in\n" << text.out;
  }
}

// Issue 33, class 5: an output never destroys the run it reads, never
// replaces a device, and a write that fails is an error.
TEST_F(CliTrained, EvalRefusesTheRunsOwnFilesAsOutputsAndStreamsToDevices) {
  const std::string checkpoint = ReadAll(fs::path(run_dir_) / "checkpoint.bin");
  const std::string config = ReadAll(fs::path(run_dir_) / "config.toml");
  for (const auto& [option, file] : {std::pair{"--trajectories", "checkpoint.bin"}, std::pair{"--json-out", "config.toml"},
                                     std::pair{"--json-out", "metrics.csv"}, std::pair{"--trajectories", "lock"}}) {
    SCOPED_TRACE(std::string(option) + " " + file);
    const CliResult r = RunCli({"eval", run_dir_, "--episodes", "3", option, (fs::path(run_dir_) / file).string()}, *dir_);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find(std::string("the run's own ") + file), std::string::npos) << r.err;
  }
  EXPECT_EQ(ReadAll(fs::path(run_dir_) / "checkpoint.bin"), checkpoint);
  EXPECT_EQ(ReadAll(fs::path(run_dir_) / "config.toml"), config);

  const CliResult full = RunCli({"eval", run_dir_, "--episodes", "3", "--no-save", "--json-out", "/dev/full"}, *dir_);
  EXPECT_NE(full.exit_code, 0) << "a write onto a full device succeeded";
  EXPECT_NE(full.err.find("/dev/full"), std::string::npos) << full.err;

  // A FIFO is written as a stream and stays a FIFO (before, a regular file was renamed over it).
  const std::string fifo = *dir_ / "out.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::string received;
  std::thread reader([&] { received = ReadAll(fifo); });
  const CliResult streamed = RunCli({"eval", run_dir_, "--episodes", "3", "--no-save", "--json-out", fifo}, *dir_);
  reader.join();
  EXPECT_EQ(streamed.exit_code, 0) << streamed.err;
  EXPECT_NE(received.find("\"agents\""), std::string::npos) << received;
  struct stat info {};
  ASSERT_EQ(::stat(fifo.c_str(), &info), 0);
  EXPECT_TRUE(S_ISFIFO(info.st_mode));
}

TEST_F(CliTrained, CorruptedCheckpointIsRejected) {
  const std::string copy = *dir_ / "corrupt-run";
  fs::remove_all(copy);
  fs::copy(run_dir_, copy, fs::copy_options::recursive);
  std::string bytes = ReadAll(copy + "/checkpoint.bin");
  ASSERT_GT(bytes.size(), 100u);
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x5A);
  WriteAll(copy + "/checkpoint.bin", bytes);
  const CliResult r = RunCli({"eval", copy, "--episodes", "3"}, *dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("checkpoint.bin"), std::string::npos) << r.err;

  // A truncated checkpoint too.
  WriteAll(copy + "/checkpoint.bin", bytes.substr(0, bytes.size() - 7));
  EXPECT_EQ(RunCli({"eval", copy, "--episodes", "3"}, *dir_).exit_code, 2);
}

TEST_F(CliTrained, CheckpointOfAnotherArchitectureIsRejected) {
  const std::string copy = *dir_ / "other-arch-run";
  fs::remove_all(copy);
  fs::copy(run_dir_, copy, fs::copy_options::recursive);
  std::string config = ReadAll(copy + "/config.toml");
  const size_t at = config.find("hidden_width = 16");
  ASSERT_NE(at, std::string::npos);
  config.replace(at, std::string("hidden_width = 16").size(), "hidden_width = 17");
  WriteAll(copy + "/config.toml", config);
  const CliResult r = RunCli({"eval", copy, "--episodes", "3"}, *dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(copy + "/config.toml: not the config"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("hidden_width = 17"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace imbue

namespace imbue {
namespace {

// --render prints every episode as frames: one after the reset and one per step.
TEST_F(CliTrained, RenderPrintsOneFramePerStepOfEachEpisode) {
  const CliResult r = RunCli({"eval", run_dir_, "--episodes", "3", "--seed", "5", "--render", "--json",
                              "--trajectories", *dir_ / "render.jsonl"},
                             *dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<int> frames(3, 0);
  size_t at = 0;
  while ((at = r.err.find("episode ", at)) != std::string::npos) {
    const int episode = std::stoi(r.err.substr(at + 8));
    ASSERT_GE(episode, 0);
    ASSERT_LT(episode, 3);
    ++frames[episode];
    at += 8;
  }
  std::ifstream lines(*dir_ / "render.jsonl");
  std::string line;
  for (int episode = 0; std::getline(lines, line); ++episode) {
    EXPECT_EQ(frames[episode], json::parse(line)["steps"].get<int>() + 1) << "episode " << episode;
  }
  // The start pose: heading north, drawn as '^' with the agent's index.
  EXPECT_NE(r.err.find("^0"), std::string::npos);
  EXPECT_NE(r.err.find("[0]"), std::string::npos);
}

TEST(Cli, OracleCountsReturnOptimalDetoursOfTheReward) {
  TempDir dir;
  WriteAll(dir / "distance.toml", kGoodConfig);
  const CliResult distance = RunCli({"oracle", dir / "distance.toml"}, dir);
  ASSERT_EQ(distance.exit_code, 0) << distance.err;
  EXPECT_NE(distance.out.find("not the shortest for 11 of 35"), std::string::npos) << distance.out;
  const CliResult step = RunCli({"oracle", dir / "distance.toml", "--set", "env.reward=step"}, dir);
  ASSERT_EQ(step.exit_code, 0) << step.err;
  EXPECT_NE(step.out.find("not the shortest for 0 of 35"), std::string::npos) << step.out;
  EXPECT_EQ(RunCli({"oracle", dir / "distance.toml", "--set", "env.reward=stepp"}, dir).exit_code, 2);
}

// The oracle's work grows as the square of the cells: a grid past its bound
// is refused at once, naming the keys, instead of running for hours.
TEST(Cli, OracleRefusesAGridPastItsBoundAtOnce) {
  TempDir dir;
  WriteAll(dir / "good.toml", kGoodConfig);
  const CliResult large = RunCli({"oracle", dir / "good.toml", "--set", "env.width=1024", "--set", "env.height=1024"}, dir);
  EXPECT_EQ(large.exit_code, 2) << large.err;
  EXPECT_NE(large.err.find("'env.width'"), std::string::npos) << large.err;
  EXPECT_NE(large.err.find("bounded at 2304 cells"), std::string::npos) << large.err;
  const CliResult largest = RunCli({"oracle", dir / "good.toml", "--set", "env.width=48", "--set", "env.height=2"}, dir);
  EXPECT_EQ(largest.exit_code, 0) << largest.err;
}

TEST(Cli, BenchReportsEveryPhase) {
  TempDir dir;
  WriteAll(dir / "good.toml", kGoodConfig);
  const CliResult r = RunCli({"bench", dir / "good.toml", "--iterations", "3", "--warmup", "1"}, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* column : {"s/iter", "rollout", "update", "env steps/s", "GFLOP/s", "ceiling", "cli-test"}) {
    EXPECT_NE(r.out.find(column), std::string::npos) << column << " in\n" << r.out;
  }
}

// --time-to-characterized: a row per seed and a verdict per config. A budget
// too short to learn anything characterizes no seed; a rule that every check
// passes stops every seed at its first chance (patience 1, the first check).
TEST(Cli, BenchTimeToCharacterizedReportsEverySeedAndHowManyWereCharacterized) {
  TempDir dir;
  WriteAll(dir / "good.toml", kGoodConfig);
  const CliResult none = RunCli({"bench", dir / "good.toml", "--time-to-characterized", "--seeds", "3", "--set",
                                 "train.iterations=3"},
                                dir);
  ASSERT_EQ(none.exit_code, 0) << none.err;
  // The rows: preset, seed, characterized, iterations, seconds, checks' share.
  auto rows = [](const std::string& out) {
    std::vector<std::vector<std::string>> found;
    std::istringstream lines(out);
    std::string line;
    while (std::getline(lines, line)) {
      std::istringstream words(line);
      std::vector<std::string> row;
      for (std::string word; words >> word;) row.push_back(word);
      if (row.size() == 6 && row[0] == "cli-test") found.push_back(row);
    }
    return found;
  };
  EXPECT_NE(none.out.find("cli-test: 0/3 characterized within 3 iterations"), std::string::npos) << none.out;
  const auto none_rows = rows(none.out);
  ASSERT_EQ(none_rows.size(), 3u) << none.out;
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(none_rows[k][1], std::to_string(4 + k));  // kGoodConfig's seed 4, then 5 and 6.
    EXPECT_EQ(none_rows[k][2], "no");
    EXPECT_EQ(none_rows[k][3], "3");  // The whole budget.
  }
  EXPECT_NE(none.out.find("3 not characterized ran the whole budget"), std::string::npos) << none.out;
  EXPECT_EQ(none.out.find("time to characterized"), std::string::npos) << none.out;  // Nothing to take it of.

  const CliResult all = RunCli({"bench", dir / "good.toml", "--time-to-characterized", "--seeds", "2", "--set",
                                "train.iterations=6", "--set", "train.stop_interval=2", "--set",
                                "train.stop_patience=1", "--set", "train.stop_min_success=0", "--set",
                                "train.stop_min_optimal=0", "--set", "train.stop_max_forbidden=100000"},
                               dir);
  ASSERT_EQ(all.exit_code, 0) << all.err;
  EXPECT_NE(all.out.find("cli-test: 2/2 characterized within 6 iterations"), std::string::npos) << all.out;
  EXPECT_NE(all.out.find("median 2 iterations (range 2-2)"), std::string::npos) << all.out;
  const auto all_rows = rows(all.out);
  ASSERT_EQ(all_rows.size(), 2u) << all.out;
  for (const auto& row : all_rows) {
    EXPECT_EQ(row[2], "yes");
    EXPECT_EQ(row[3], "2");
  }
  // The existing report is not what this prints.
  EXPECT_EQ(all.out.find("GFLOP/s"), std::string::npos) << all.out;
  // --seeds means nothing without it.
  EXPECT_EQ(RunCli({"bench", dir / "good.toml", "--seeds", "2"}, dir).exit_code, 2);
}

// Every integer option is parsed strictly: no wrap-around of -1 to 2^64-1, no
// clamping of 2^64, no "1e3" read as 1000, no "12abc" read as 12. Each exits 2
// naming the option, before anything runs.
TEST_F(CliTrained, IntegerOptionsAreParsedStrictly) {
  const std::vector<std::string> bad_values = {"-1", "18446744073709551616", "1e3", "12abc", "0x10", " 5"};
  struct Option {
    std::vector<std::string> command;  // Without the option.
    std::string name;
  };
  const std::vector<Option> options = {
      {{"eval", run_dir_, "--episodes", "2"}, "--seed"},
      {{"eval", run_dir_}, "--episodes"},
      {{"bench", *dir_ / "good.toml", "--warmup", "0"}, "--iterations"},
      {{"bench", *dir_ / "good.toml", "--iterations", "1"}, "--warmup"},
  };
  for (const Option& option : options) {
    for (const std::string& value : bad_values) {
      std::vector<std::string> args = option.command;
      args.push_back(option.name + "=" + value);
      const CliResult r = RunCli(args, *dir_);
      EXPECT_EQ(r.exit_code, 2) << option.name << "=" << value << ": " << r.err;
      EXPECT_NE(r.err.find(option.name), std::string::npos) << option.name << "=" << value << ": " << r.err;
      EXPECT_NE(r.err.find("integer"), std::string::npos) << option.name << "=" << value << ": " << r.err;
    }
  }
  // The ends of each range are accepted as given.
  const CliResult max_seed = RunCli({"eval", run_dir_, "--episodes", "1", "--seed=18446744073709551615", "--json"},
                                    *dir_);
  ASSERT_EQ(max_seed.exit_code, 0) << max_seed.err;
  EXPECT_EQ(json::parse(max_seed.out)["seed"].get<uint64_t>(), UINT64_MAX);
  EXPECT_EQ(RunCli({"eval", run_dir_, "--episodes", "0"}, *dir_).exit_code, 2);
}

// A run directory is written by one process at a time: a second `train` into
// the same --out, or a second `train --resume`, started while the first runs,
// exits 2 naming the holder's pid and changes nothing; the first, SIGKILLed,
// leaves no stuck lock: its run resumes.
TEST(Cli, ASecondProcessIsRefusedARunDirectoryInUse) {
  TempDir dir;
  WriteAll(dir / "good.toml", kGoodConfig);
  const std::string run = dir / "run";
  const std::string pid_file = dir / "pid";
  const std::string background = Quote(IMBUE_CLI_PATH) + " train " + Quote(dir / "good.toml") +
                                 " --set train.iterations=" + kLongIterations + " --out " + Quote(run) +
                                 " -q >/dev/null 2>&1 </dev/null & echo $! >" + Quote(pid_file);
  ASSERT_EQ(std::system(background.c_str()), 0);
  std::string pid;
  for (int wait = 0; wait < 400 && (pid.empty() || pid.back() != '\n'); ++wait) {
    usleep(10000);
    pid = fs::exists(pid_file) ? ReadAll(pid_file) : "";
  }
  ASSERT_FALSE(pid.empty());
  pid.pop_back();
  // The holder has its lock once its pid is in the lock file.
  // Up to 30 s: on a loaded machine a process can take seconds to start
  // (the loop ends as soon as the lock is taken).
  for (int wait = 0; wait < 3000 && (!fs::exists(fs::path(run) / "lock") || ReadAll(fs::path(run) / "lock") != pid);
       ++wait) {
    usleep(10000);
  }
  ASSERT_EQ(ReadAll(fs::path(run) / "lock"), pid);
  const CliResult second = RunCli({"train", dir / "good.toml", "--set", "seed=9", "--out", run, "-q"}, dir);
  EXPECT_EQ(second.exit_code, 2) << second.err;
  EXPECT_NE(second.err.find("in use"), std::string::npos) << second.err;
  EXPECT_NE(second.err.find("pid " + pid), std::string::npos) << second.err;
  const CliResult resume = RunCli({"train", "--resume", run, "-q"}, dir);
  EXPECT_EQ(resume.exit_code, 2) << resume.err;
  EXPECT_NE(resume.err.find("pid " + pid), std::string::npos) << resume.err;
  const CliResult force = RunCli({"train", dir / "good.toml", "--out", run, "--force", "-q"}, dir);
  EXPECT_EQ(force.exit_code, 2) << force.err;
  // The first is still the only writer: its config is the one in the directory.
  EXPECT_EQ(ReadAll(fs::path(run) / "config.toml").find("seed = 9"), std::string::npos);

  ASSERT_EQ(std::system(("kill -KILL " + pid + "; while kill -0 " + pid + " 2>/dev/null; do sleep 0.01; done").c_str()),
            0);
  const CliResult after = RunCli({"train", "--resume", run, "-q"}, dir);
  EXPECT_EQ(after.exit_code, 0) << after.err;
  EXPECT_TRUE(fs::exists(fs::path(run) / "summary.json"));
  EXPECT_EQ(ReadAll(fs::path(run) / "lock"), "");  // Emptied by the holder that ended.
}

TEST(Cli, PlotOfADirectoryWithoutItsFilesFailsNamingTheFile) {
  TempDir dir;
  fs::create_directories(dir / "empty");
  const CliResult r = RunCli({"plot", dir / "empty"}, dir);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("metrics.csv"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace imbue
