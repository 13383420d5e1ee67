// ParseRunConfig on TOML strings: round trips, every validation error naming
// its key, and --set overrides.

#include "imbue/config/config.h"

#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "imbue/io/table_reader.h"
#include "imbue/env/grid/grid_config.h"

namespace imbue {
namespace {

// A valid config in which every key differs from its default.
const char* const kFullConfig = R"(
name = "roundtrip"
seed = 17

[env]
width = 7
height = 5
start = [2, 1]
start_heading = 3
max_steps = 40
observation = "full"

[[agents]]
prior = [0.0, 0.6, 0.4]

[[agents]]
prior = [0.4, 0.6, 0.0]
lambda = 5.5

[algo]
gamma = 0.9
tau = 0.1
lambda = 3.0
regularizer = "per_state_kl"
kl_floor = 0.01
other_actions = "replay"
hidden_width = 33
hidden_layers = 3
actor_lr = 0.001
critic_lr = 0.002
batch_size = 64
reward_scale = 0.5

[explore]
kind = "gumbel"
sigma_start = 0.8
sigma_end = 0.1
decay_fraction = 0.5
temperature = 0.7
stored = "executed"

[replay]
capacity = 512

[train]
iterations = 123
steps_per_iteration = 32
updates_per_iteration = 3
test_interval = 7
test_episodes = 4
threads = 2
)";

// The smallest valid config: one agent with a prior.
const char* const kMinimal = R"(
[[agents]]
prior = [0.0, 0.6, 0.4]
)";

StatusOr<RunConfig> Parse(const std::string& text, const std::vector<ConfigOverride>& overrides = {}) {
  return ParseRunConfig(text, "test.toml", overrides);
}

RunConfig ParseOk(const std::string& text, const std::vector<ConfigOverride>& overrides = {}) {
  StatusOr<RunConfig> result = Parse(text, overrides);
  EXPECT_TRUE(result.ok()) << result.message();
  EXPECT_TRUE(result.message().empty());
  if (result.ok()) return *result;
  RunConfig fallback;  // Keeps the caller's agents[0] and env valid after a failure.
  fallback.agents = {AgentSpec{{0.0, 0.6, 0.4}, -1.0}};
  fallback.agent_sets_lambda = {false};
  fallback.env = std::make_shared<GridDefinition>(GridConfig{});
  return fallback;
}

// The error for a config, which must be rejected.
std::string ParseError(const std::string& text, const std::vector<ConfigOverride>& overrides = {}) {
  StatusOr<RunConfig> result = Parse(text, overrides);
  EXPECT_FALSE(result.ok()) << "accepted:\n" << text;
  EXPECT_FALSE(result.message().empty());
  return result.message();
}

// The grid settings of a config (kind "grid"); a failure, and the defaults,
// for any other config.
const GridConfig& Grid(const RunConfig& config) {
  static const GridConfig kNone;
  if (config.env == nullptr) {
    ADD_FAILURE() << "config has no environment";
    return kNone;
  }
  const GridConfig* grid = GridConfigOf(*config.env);
  if (grid == nullptr) {
    ADD_FAILURE() << "environment kind \"" << config.env->kind() << "\" is not the grid";
    return kNone;
  }
  return *grid;
}

// A minimal config with `line` placed under `[table]`.
std::string With(const std::string& table, const std::string& line) {
  return std::string(kMinimal) + "\n[" + table + "]\n" + line + "\n";
}

void ExpectEqualConfigs(const RunConfig& a, const RunConfig& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.seed, b.seed);
  EXPECT_EQ(Grid(a).width, Grid(b).width);
  EXPECT_EQ(Grid(a).height, Grid(b).height);
  EXPECT_EQ(Grid(a).num_agents, Grid(b).num_agents);
  EXPECT_EQ(Grid(a).start, Grid(b).start);
  EXPECT_EQ(Grid(a).start_heading, Grid(b).start_heading);
  EXPECT_EQ(Grid(a).max_steps, Grid(b).max_steps);
  EXPECT_EQ(Grid(a).observation, Grid(b).observation);
  EXPECT_EQ(Grid(a).reward, Grid(b).reward);
  ASSERT_NE(a.env, nullptr);
  ASSERT_NE(b.env, nullptr);
  EXPECT_EQ(a.env->kind(), b.env->kind());
  EXPECT_EQ(a.num_agents(), b.num_agents());
  ASSERT_EQ(a.agents.size(), b.agents.size());
  for (size_t i = 0; i < a.agents.size(); ++i) {
    EXPECT_EQ(a.agents[i].prior, b.agents[i].prior) << "agent " << i;
    EXPECT_EQ(a.agents[i].lambda, b.agents[i].lambda) << "agent " << i;
  }
  EXPECT_EQ(a.agent_sets_lambda, b.agent_sets_lambda);
  EXPECT_EQ(a.default_lambda, b.default_lambda);
  EXPECT_EQ(a.algo.gamma, b.algo.gamma);
  EXPECT_EQ(a.algo.tau, b.algo.tau);
  EXPECT_EQ(a.algo.regularizer, b.algo.regularizer);
  EXPECT_EQ(a.algo.kl_floor, b.algo.kl_floor);
  EXPECT_EQ(a.algo.other_actions, b.algo.other_actions);
  EXPECT_EQ(a.algo.hidden_width, b.algo.hidden_width);
  EXPECT_EQ(a.algo.hidden_layers, b.algo.hidden_layers);
  EXPECT_EQ(a.algo.actor_optimizer.learning_rate, b.algo.actor_optimizer.learning_rate);
  EXPECT_EQ(a.algo.critic_optimizer.learning_rate, b.algo.critic_optimizer.learning_rate);
  EXPECT_EQ(a.algo.batch_size, b.algo.batch_size);
  EXPECT_EQ(a.algo.reward_scale, b.algo.reward_scale);
  EXPECT_EQ(a.explore.kind, b.explore.kind);
  EXPECT_EQ(a.explore.sigma_start, b.explore.sigma_start);
  EXPECT_EQ(a.explore.sigma_end, b.explore.sigma_end);
  EXPECT_EQ(a.explore.decay_fraction, b.explore.decay_fraction);
  EXPECT_EQ(a.explore.temperature, b.explore.temperature);
  EXPECT_EQ(a.explore.stored, b.explore.stored);
  EXPECT_EQ(a.replay_capacity, b.replay_capacity);
  EXPECT_EQ(a.train.iterations, b.train.iterations);
  EXPECT_EQ(a.train.steps_per_iteration, b.train.steps_per_iteration);
  EXPECT_EQ(a.train.updates_per_iteration, b.train.updates_per_iteration);
  EXPECT_EQ(a.train.test_interval, b.train.test_interval);
  EXPECT_EQ(a.train.test_episodes, b.train.test_episodes);
  EXPECT_EQ(a.train.threads, b.train.threads);
  EXPECT_EQ(a.algo.agent_threads, b.algo.agent_threads);
  EXPECT_EQ(a.algo.batch_threads, b.algo.batch_threads);
  EXPECT_EQ(a.train.matmul, b.train.matmul);
}

// A checkpoint holds at most 4096 networks, four per agent: a config with
// more agents than that would train and then write a checkpoint this binary
// refuses, so the config reader refuses it first.
TEST(Config, AgentCountIsBoundedByWhatACheckpointHolds) {
  auto config_with = [](int agents) {
    std::string text = "[env]\nkind = \"grid\"\n";
    for (int i = 0; i < agents; ++i) text += "[[agents]]\nprior = [0.2, 0.4, 0.4]\n";
    return text;
  };
  const StatusOr<RunConfig> largest = ParseRunConfig(config_with(kMaxConfigAgents), "largest.toml");
  ASSERT_TRUE(largest.ok()) << largest.message();
  EXPECT_EQ(largest->num_agents(), kMaxConfigAgents);
  const StatusOr<RunConfig> beyond = ParseRunConfig(config_with(kMaxConfigAgents + 1), "beyond.toml");
  ASSERT_FALSE(beyond.ok());
  EXPECT_NE(beyond.message().find("'agents'"), std::string::npos) << beyond.message();
  EXPECT_NE(beyond.message().find("at most 1024"), std::string::npos) << beyond.message();
}

// An [env] table on its own, as imbue.make_env reads it.
TEST(Config, ParsesAnEnvTableOnItsOwn) {
  const auto spread = ParseEnvTable("kind = \"spread\"\nlocal_ratio = 0.25\n", "settings", 4);
  ASSERT_TRUE(spread.ok()) << spread.message();
  EXPECT_EQ((*spread)->spec().num_agents, 4);
  EXPECT_EQ((*spread)->spec().observation_sizes[0], 24);
  const auto misspelt = ParseEnvTable("kind = \"spread\"\nlocal_ration = 0.25\n", "settings", 3);
  ASSERT_FALSE(misspelt.ok());
  EXPECT_NE(misspelt.message().find("env.local_ration"), std::string::npos) << misspelt.message();
  EXPECT_FALSE(ParseEnvTable("kind = \"grid\"\n", "settings", 0).ok());
}

TEST(Config, ParsesEveryKey) {
  const RunConfig c = ParseOk(kFullConfig);
  EXPECT_EQ(c.name, "roundtrip");
  EXPECT_EQ(c.seed, 17u);
  EXPECT_EQ(Grid(c).width, 7);
  EXPECT_EQ(Grid(c).height, 5);
  EXPECT_EQ(Grid(c).start, (Cell{2, 1}));
  EXPECT_EQ(Grid(c).start_heading, 3);
  EXPECT_EQ(Grid(c).max_steps, 40);
  EXPECT_EQ(Grid(c).observation, ObservationMode::kFull);
  EXPECT_EQ(Grid(c).num_agents, 2);
  EXPECT_EQ(c.num_agents(), 2);
  EXPECT_EQ(c.env->kind(), "grid");
  ASSERT_EQ(c.agents.size(), 2u);
  EXPECT_EQ(c.agents[0].prior, (std::vector<double>{0.0, 0.6, 0.4}));
  EXPECT_EQ(c.agents[1].prior, (std::vector<double>{0.4, 0.6, 0.0}));
  EXPECT_EQ(c.agents[0].lambda, 3.0);  // algo.lambda for an agent that names none.
  EXPECT_EQ(c.agents[1].lambda, 5.5);
  EXPECT_EQ(c.algo.gamma, 0.9);
  EXPECT_EQ(c.algo.tau, 0.1);
  EXPECT_EQ(c.algo.regularizer, RegularizerKind::kPerStateKl);
  EXPECT_EQ(c.algo.kl_floor, 0.01);
  EXPECT_EQ(c.algo.other_actions, OtherActions::kReplay);
  EXPECT_EQ(c.algo.hidden_width, 33);
  EXPECT_EQ(c.algo.hidden_layers, 3);
  EXPECT_EQ(c.algo.actor_optimizer.learning_rate, 0.001);
  EXPECT_EQ(c.algo.critic_optimizer.learning_rate, 0.002);
  EXPECT_EQ(c.algo.batch_size, 64);
  EXPECT_EQ(c.algo.reward_scale, 0.5);
  EXPECT_EQ(c.explore.kind, ExplorationKind::kGumbel);
  EXPECT_EQ(c.explore.sigma_start, 0.8);
  EXPECT_EQ(c.explore.sigma_end, 0.1);
  EXPECT_EQ(c.explore.decay_fraction, 0.5);
  EXPECT_EQ(c.explore.temperature, 0.7);
  EXPECT_EQ(c.explore.stored, StoredAction::kExecuted);
  EXPECT_EQ(c.replay_capacity, 512);
  EXPECT_EQ(c.train.iterations, 123);
  EXPECT_EQ(c.train.steps_per_iteration, 32);
  EXPECT_EQ(c.train.updates_per_iteration, 3);
  EXPECT_EQ(c.train.test_interval, 7);
  EXPECT_EQ(c.train.test_episodes, 4);
  EXPECT_EQ(c.train.threads, 2);
}

TEST(Config, DefaultsFollowTheSpec) {
  const RunConfig c = ParseOk(kMinimal);
  EXPECT_EQ(Grid(c).width, 6);
  EXPECT_EQ(Grid(c).height, 6);
  EXPECT_EQ(Grid(c).start, (Cell{3, 0}));
  EXPECT_EQ(Grid(c).start_heading, 0);
  EXPECT_EQ(Grid(c).max_steps, 50);
  EXPECT_EQ(Grid(c).num_agents, 1);
  EXPECT_EQ(c.num_agents(), 1);
  EXPECT_EQ(c.env->kind(), "grid");  // The default kind.
  EXPECT_EQ(c.algo.gamma, 0.95);
  EXPECT_EQ(c.algo.tau, 0.06);
  EXPECT_EQ(c.agents[0].lambda, 2.0);
  EXPECT_EQ(c.algo.actor_optimizer.learning_rate, 0.04);
  EXPECT_EQ(c.algo.critic_optimizer.learning_rate, 0.06);
  EXPECT_EQ(c.algo.batch_size, 256);
  EXPECT_EQ(c.replay_capacity, 2048);
  EXPECT_EQ(c.train.steps_per_iteration, 256);
  EXPECT_EQ(c.train.updates_per_iteration, 2);
  EXPECT_EQ(c.explore.sigma_start, 0.5);
  EXPECT_EQ(c.explore.sigma_end, 0.05);
}

TEST(Config, RoundTripsThroughToml) {
  for (const char* text : {kFullConfig, kMinimal}) {
    const RunConfig original = ParseOk(text);
    const std::string toml = RunConfigToToml(original);
    const RunConfig again = ParseOk(toml);
    ExpectEqualConfigs(original, again);
    // And the printed form is a fixed point.
    EXPECT_EQ(RunConfigToToml(again), toml);
  }
}

TEST(Config, RoundTripKeepsAwkwardDoubles) {
  const RunConfig original = ParseOk(With("algo", "gamma = 0.1234567890123456789\nactor_lr = 3e-7"));
  const RunConfig again = ParseOk(RunConfigToToml(original));
  EXPECT_EQ(again.algo.gamma, original.algo.gamma);
  EXPECT_EQ(again.algo.actor_optimizer.learning_rate, 3e-7);
}

// Each kind of action has its own exploration: weights the simplex's
// Dirichlet (their kind's default), choices noise on their distribution.
TEST(Config, ExplorationMustFitTheEnvironmentsActions) {
  const std::string portfolio = "name = \"p\"\n[env]\nkind = \"portfolio\"\n[[agents]]\nprior = [0.2, 0.2, 0.2, 0.2, 0.2]\n";
  const StatusOr<RunConfig> weights = ParseRunConfig(portfolio, "p.toml");
  ASSERT_TRUE(weights.ok()) << weights.message();
  EXPECT_EQ(weights->explore.kind, ExplorationKind::kDirichlet);
  const StatusOr<RunConfig> gaussian = ParseRunConfig(portfolio + "[explore]\nkind = \"gaussian\"\n", "p.toml");
  ASSERT_FALSE(gaussian.ok());
  EXPECT_NE(gaussian.message().find("'explore.kind' = \"gaussian\": environment kind \"portfolio\" takes weights"),
            std::string::npos)
      << gaussian.message();
  const StatusOr<RunConfig> wide = ParseRunConfig(portfolio + "[explore]\nsigma_start = 1.5\n", "p.toml");
  ASSERT_FALSE(wide.ok());
  EXPECT_NE(wide.message().find("'explore.sigma_start' = 1.5"), std::string::npos) << wide.message();
  const StatusOr<RunConfig> grid =
      ParseRunConfig("name = \"g\"\n[[agents]]\nprior = [0, 0.6, 0.4]\n[explore]\nkind = \"dirichlet\"\n", "g.toml");
  ASSERT_FALSE(grid.ok());
  EXPECT_NE(grid.message().find("'explore.kind' = \"dirichlet\": environment kind \"grid\" takes discrete actions"),
            std::string::npos)
      << grid.message();
}

TEST(Config, UnknownKeySuggestsTheClosest) {
  std::string error = ParseError(With("algo", "lamda = 2.0"));
  EXPECT_NE(error.find("algo.lamda"), std::string::npos) << error;
  EXPECT_NE(error.find("algo.lambda"), std::string::npos) << error;
  error = ParseError(With("train", "iteratons = 5"));
  EXPECT_NE(error.find("train.iteratons"), std::string::npos) << error;
  EXPECT_NE(error.find("train.iterations"), std::string::npos) << error;
  error = ParseError(std::string(kMinimal) + "sede = 3\n[env]\nwidth = 6\n");
  // "sede" lands in [[agents]] here, since TOML keys after a table header belong to it.
  EXPECT_NE(error.find("sede"), std::string::npos) << error;
}

TEST(Config, UnknownEnvironmentKindNamesTheKeyAndTheClosestKind) {
  const std::string error = ParseError(With("env", "kind = \"grd\""));
  EXPECT_NE(error.find("env.kind"), std::string::npos) << error;
  EXPECT_NE(error.find("\"grd\""), std::string::npos) << error;
  EXPECT_NE(error.find("did you mean \"grid\""), std::string::npos) << error;
  const std::string type = ParseError(With("env", "kind = 3"));
  EXPECT_NE(type.find("env.kind"), std::string::npos) << type;
  EXPECT_EQ(ParseOk(With("env", "kind = \"grid\"\nwidth = 7")).env->kind(), "grid");
}

TEST(Config, UnknownTopLevelKeyAndTable) {
  std::string error = ParseError(std::string("sed = 3\n") + kMinimal);
  EXPECT_NE(error.find("sed"), std::string::npos) << error;
  EXPECT_NE(error.find("seed"), std::string::npos) << error;
  error = ParseError(With("trian", "iterations = 5"));
  EXPECT_NE(error.find("trian"), std::string::npos) << error;
  EXPECT_NE(error.find("train"), std::string::npos) << error;
}

TEST(Config, WrongTypeNamesTheKey) {
  std::string error = ParseError(With("train", "iterations = \"ten\""));
  EXPECT_NE(error.find("train.iterations"), std::string::npos) << error;
  error = ParseError(With("algo", "gamma = \"high\""));
  EXPECT_NE(error.find("algo.gamma"), std::string::npos) << error;
  error = ParseError(With("train", "iterations = 2.5"));
  EXPECT_NE(error.find("train.iterations"), std::string::npos) << error;
  error = ParseError(With("env", "observation = 3"));
  EXPECT_NE(error.find("env.observation"), std::string::npos) << error;
  error = ParseError(With("env", "observation = \"partial\""));
  EXPECT_NE(error.find("env.observation"), std::string::npos) << error;
  error = ParseError(std::string("seed = -1\n") + kMinimal);
  EXPECT_NE(error.find("seed"), std::string::npos) << error;
}

TEST(Config, PriorMustBeAProbabilityVector) {
  std::string error = ParseError("[[agents]]\nprior = [-0.1, 0.6, 0.5]\n");
  EXPECT_NE(error.find("agents[0].prior"), std::string::npos) << error;
  error = ParseError("[[agents]]\nprior = [0.2, 0.6, 0.4]\n");  // Sums to 1.2.
  EXPECT_NE(error.find("agents[0].prior"), std::string::npos) << error;
  error = ParseError("[[agents]]\nprior = [0.1, 0.3, 0.4]\n");  // Sums to 0.8.
  EXPECT_NE(error.find("agents[0].prior"), std::string::npos) << error;
  // The sum as written, not its binary expansion (0.1 + 0.2 is 0.30000000000000004 in double).
  error = ParseError("[[agents]]\nprior = [0.1, 0.2, 0.0]\n");
  EXPECT_NE(error.find("they sum to 0.3"), std::string::npos) << error;
  EXPECT_EQ(error.find("0.3000"), std::string::npos) << error;
  error = ParseError("[[agents]]\nprior = [0.3, 0.3, 0.399998]\n");  // Off by 2e-6: still told apart from 1.
  EXPECT_NE(error.find("they sum to 0.999998"), std::string::npos) << error;
  EXPECT_EQ(error.find("0.9999979"), std::string::npos) << error;
  error = ParseError("[[agents]]\nprior = [0.0, 0.6, 0.4]\n[[agents]]\nprior = [1.5, -0.5, 0.0]\n");
  EXPECT_NE(error.find("agents[1].prior"), std::string::npos) << error;
  error = ParseError("[[agents]]\nprior = [0.0, \"a\", 0.4]\n");
  EXPECT_NE(error.find("agents[0].prior"), std::string::npos) << error;
}

TEST(Config, PriorOfWrongLength) {
  std::string error = ParseError("[[agents]]\nprior = [0.5, 0.5]\n");
  EXPECT_NE(error.find("agents[0].prior"), std::string::npos) << error;
  error = ParseError("[[agents]]\nprior = [0.25, 0.25, 0.25, 0.25]\n");
  EXPECT_NE(error.find("agents[0].prior"), std::string::npos) << error;
}

TEST(Config, AgentsAreRequired) {
  std::string error = ParseError("seed = 1\n");
  EXPECT_NE(error.find("agents"), std::string::npos) << error;
  error = ParseError("[[agents]]\nlambda = 1.0\n");
  EXPECT_NE(error.find("agents[0].prior"), std::string::npos) << error;
}

TEST(Config, LambdaMustBeNonNegative) {
  std::string error = ParseError(With("algo", "lambda = -1.0"));
  EXPECT_NE(error.find("algo.lambda"), std::string::npos) << error;
  error = ParseError("[[agents]]\nprior = [0.0, 0.6, 0.4]\nlambda = -0.5\n");
  EXPECT_NE(error.find("agents[0].lambda"), std::string::npos) << error;
  EXPECT_EQ(ParseOk(With("algo", "lambda = 0.0")).agents[0].lambda, 0.0);
}

TEST(Config, GammaMustBeInTheUnitInterval) {
  for (const char* bad : {"gamma = 1.5", "gamma = -0.1"}) {
    const std::string error = ParseError(With("algo", bad));
    EXPECT_NE(error.find("algo.gamma"), std::string::npos) << error;
  }
  EXPECT_EQ(ParseOk(With("algo", "gamma = 0.0")).algo.gamma, 0.0);
  EXPECT_EQ(ParseOk(With("algo", "gamma = 1.0")).algo.gamma, 1.0);
}

TEST(Config, TauMustBeInTheHalfOpenUnitInterval) {
  for (const char* bad : {"tau = 0", "tau = 0.0", "tau = 1.5", "tau = -0.1"}) {
    const std::string error = ParseError(With("algo", bad));
    EXPECT_NE(error.find("algo.tau"), std::string::npos) << bad << ": " << error;
  }
  EXPECT_EQ(ParseOk(With("algo", "tau = 1.0")).algo.tau, 1.0);
  EXPECT_EQ(ParseOk(With("algo", "tau = 1")).algo.tau, 1.0);  // An integer is a number.
}

TEST(Config, BatchMustFitInTheReplayBuffer) {
  const std::string error = ParseError(std::string(kMinimal) + "[algo]\nbatch_size = 300\n[replay]\ncapacity = 256\n");
  EXPECT_NE(error.find("algo.batch_size"), std::string::npos) << error;
  EXPECT_NE(error.find("replay.capacity"), std::string::npos) << error;
  ParseOk(std::string(kMinimal) + "[algo]\nbatch_size = 256\n[replay]\ncapacity = 256\n");
  // The default batch (256) against a small buffer.
  const std::string implicit = ParseError(With("replay", "capacity = 100"));
  EXPECT_NE(implicit.find("batch_size"), std::string::npos) << implicit;
}

TEST(Config, StartMustBeInsideTheGrid) {
  for (const char* bad : {"start = [6, 0]", "start = [-1, 0]", "start = [3, 6]", "start = [0, -2]"}) {
    const std::string error = ParseError(With("env", bad));
    EXPECT_NE(error.find("env.start"), std::string::npos) << bad << ": " << error;
  }
  // Against the configured size, whatever the key order.
  const std::string error = ParseError(With("env", "start = [4, 0]\nwidth = 4"));
  EXPECT_NE(error.find("env.start"), std::string::npos) << error;
  EXPECT_EQ(Grid(ParseOk(With("env", "width = 8\nstart = [7, 5]"))).start, (Cell{7, 5}));
  const std::string fraction = ParseError(With("env", "start = [1.5, 0]"));
  EXPECT_NE(fraction.find("env.start"), std::string::npos) << fraction;
  const std::string length = ParseError(With("env", "start = [1]"));
  EXPECT_NE(length.find("env.start"), std::string::npos) << length;
}

TEST(Config, OtherRangeChecksNameTheirKeys) {
  const std::pair<const char*, const char*> cases[] = {
      {"train", "iterations = 0"},       {"algo", "hidden_width = 0"},  {"algo", "kl_floor = 0"},
      {"algo", "actor_lr = 0"},          {"algo", "batch_size = 0"},    {"explore", "temperature = 0"},
      {"explore", "decay_fraction = 2"}, {"env", "start_heading = 4"},  {"env", "max_steps = 0"},
  };
  for (const auto& [table, line] : cases) {
    const std::string error = ParseError(With(table, line));
    const std::string key = std::string(table) + "." + std::string(line).substr(0, std::string(line).find(' '));
    EXPECT_NE(error.find(key), std::string::npos) << line << ": " << error;
  }
}

TEST(Config, OneWayOfUsingTheCoresAtATime) {
  const std::string both = ParseError(With("train", "batch_threads = 2\nagent_threads = 2") +
                                      "[algo]\nregularizer = \"per_state_kl\"\n");
  EXPECT_NE(both.find("train.batch_threads"), std::string::npos) << both;
  EXPECT_NE(both.find("train.agent_threads"), std::string::npos) << both;
  const RunConfig ok = ParseOk(With("train", "batch_threads = 2") + "[algo]\nregularizer = \"batch_mean_l2\"\n");
  EXPECT_EQ(ok.algo.batch_threads, 2);
  for (const char* other : {"agent_threads = 2", "batch_threads = 2"}) {
    const std::string nested = ParseError(With("train", std::string("threads = 2\n") + other));
    EXPECT_NE(nested.find("train.threads"), std::string::npos) << nested;
  }
  const std::string zero = ParseError(With("train", "batch_threads = 0"));
  EXPECT_NE(zero.find("train.batch_threads"), std::string::npos) << zero;
}

TEST(Config, MatmulKernelChoice) {
  EXPECT_EQ(ParseOk(With("train", "threads = 1")).train.matmul, MatmulChoice::kAuto);
  const RunConfig eigen = ParseOk(With("train", "matmul = \"eigen\""));
  EXPECT_EQ(eigen.train.matmul, MatmulChoice::kEigen);
  EXPECT_EQ(ResolveMatmulKernel(eigen.train), nn::MatmulKernel::kEigen);
  const std::string wrong = ParseError(With("train", "matmul = \"fast\""));
  EXPECT_NE(wrong.find("train.matmul"), std::string::npos) << wrong;
  EXPECT_NE(wrong.find("\"blocked\""), std::string::npos) << wrong;
  // auto takes Eigen's products where Eigen's threads are asked for.
  const RunConfig threaded = ParseOk(With("train", "threads = 2"));
  EXPECT_EQ(ResolveMatmulKernel(threaded.train), nn::MatmulKernel::kEigen);
  if (nn::BlockedMatmulAvailable()) {
    const RunConfig blocked = ParseOk(With("train", "matmul = \"blocked\""));
    EXPECT_EQ(ResolveMatmulKernel(blocked.train), nn::MatmulKernel::kBlocked);
    EXPECT_EQ(ResolveMatmulKernel(ParseOk(With("train", "threads = 1")).train), nn::MatmulKernel::kBlocked);
    const std::string both = ParseError(With("train", "matmul = \"blocked\"\nthreads = 2"));
    EXPECT_NE(both.find("train.matmul"), std::string::npos) << both;
    EXPECT_NE(both.find("train.threads"), std::string::npos) << both;
  } else {
    const std::string missing = ParseError(With("train", "matmul = \"blocked\""));
    EXPECT_NE(missing.find("train.matmul"), std::string::npos) << missing;
    EXPECT_NE(missing.find("AVX-512"), std::string::npos) << missing;
  }
}

TEST(Config, Bf16KernelAndItsProducts) {
  // bf16_products belongs to the bf16 kernel only, names real roles, and at least one.
  const std::string stray = ParseError(With("train", "bf16_products = [\"forward\"]"));
  EXPECT_NE(stray.find("train.bf16_products"), std::string::npos) << stray;
  EXPECT_NE(stray.find("bf16"), std::string::npos) << stray;
  if (nn::Bf16MatmulAvailable()) {
    const RunConfig all = ParseOk(With("train", "matmul = \"bf16\""));
    EXPECT_EQ(ResolveMatmulKernel(all.train), nn::MatmulKernel::kBf16);
    EXPECT_EQ(ResolveComputeSettings(all.train).bf16_roles, nn::kDefaultBf16Roles);
    const RunConfig some =
        ParseOk(With("train", "matmul = \"bf16\"\nbf16_products = [\"forward\", \"input_gradient\"]"));
    EXPECT_EQ(ResolveComputeSettings(some.train).bf16_roles,
              static_cast<nn::ProductRoles>(nn::ProductRole::kForward) |
                  static_cast<nn::ProductRoles>(nn::ProductRole::kInputGradient));
    // Written back and read again to the same settings.
    const RunConfig again = ParseOk(RunConfigToToml(some));
    EXPECT_EQ(again.train.matmul, MatmulChoice::kBf16);
    EXPECT_EQ(again.train.bf16_products, some.train.bf16_products);
    // The act role alone: the update in fp32, the actors acting from bf16 copies.
    const RunConfig act = ParseOk(With("train", "matmul = \"bf16\"\nbf16_products = [\"act\"]"));
    EXPECT_EQ(ResolveComputeSettings(act.train).bf16_roles, static_cast<nn::ProductRoles>(nn::ProductRole::kAct));
    EXPECT_EQ(ParseOk(RunConfigToToml(act)).train.bf16_products, act.train.bf16_products);
    EXPECT_TRUE(nn::Includes(nn::kDefaultBf16Roles, nn::ProductRole::kAct));
    const std::string role = ParseError(With("train", "matmul = \"bf16\"\nbf16_products = [\"backward\"]"));
    EXPECT_NE(role.find("train.bf16_products"), std::string::npos) << role;
    EXPECT_NE(role.find("\"backward\""), std::string::npos) << role;
    EXPECT_NE(role.find("\"act\""), std::string::npos) << role << ": the error lists every role";
    const std::string none = ParseError(With("train", "matmul = \"bf16\"\nbf16_products = []"));
    EXPECT_NE(none.find("at least one"), std::string::npos) << none;
    const std::string threads = ParseError(With("train", "matmul = \"bf16\"\nthreads = 2"));
    EXPECT_NE(threads.find("train.threads"), std::string::npos) << threads;
  } else {
    const std::string missing = ParseError(With("train", "matmul = \"bf16\""));
    EXPECT_NE(missing.find("train.matmul"), std::string::npos) << missing;
    EXPECT_NE(missing.find("AVX512-BF16"), std::string::npos) << missing;
  }
}

TEST(Config, FastestIsBf16WhereBuiltAndAutoElsewhereNeverRefused) {
  const RunConfig fastest = ParseOk(With("train", "matmul = \"fastest\""));
  EXPECT_EQ(fastest.train.matmul, MatmulChoice::kFastest);
  const RunConfig automatic = ParseOk(With("train", "matmul = \"auto\""));
  EXPECT_EQ(ResolveMatmulKernel(fastest.train),
            nn::Bf16MatmulAvailable() ? nn::MatmulKernel::kBf16 : ResolveMatmulKernel(automatic.train));
  // Eigen's threads are Eigen's products, as with auto: no refusal either way.
  const RunConfig threaded = ParseOk(With("train", "matmul = \"fastest\"\nthreads = 2"));
  EXPECT_EQ(ResolveMatmulKernel(threaded.train), nn::MatmulKernel::kEigen);
  // It may run on bf16, so it takes bf16_products, writes them back, and keeps them.
  const RunConfig some = ParseOk(With("train", "matmul = \"fastest\"\nbf16_products = [\"act\"]"));
  const RunConfig again = ParseOk(RunConfigToToml(some));
  EXPECT_EQ(again.train.matmul, MatmulChoice::kFastest);
  EXPECT_EQ(again.train.bf16_products, static_cast<nn::ProductRoles>(nn::ProductRole::kAct));
  if (nn::Bf16MatmulAvailable()) {
    EXPECT_EQ(ResolveComputeSettings(some.train).bf16_roles, static_cast<nn::ProductRoles>(nn::ProductRole::kAct));
  }
  // The tuned paper presets ask for it; the others keep auto.
  for (const char* preset : {"paper-single.toml", "paper-single-stop.toml", "paper-dual.toml"}) {
    const StatusOr<RunConfig> config = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/" + preset);
    ASSERT_TRUE(config.ok()) << config.message();
    EXPECT_EQ(config->train.matmul, MatmulChoice::kFastest) << preset;
  }
  const StatusOr<RunConfig> exact = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/paper-exact-dual.toml");
  ASSERT_TRUE(exact.ok()) << exact.message();
  EXPECT_EQ(exact->train.matmul, MatmulChoice::kAuto);
}

TEST(Config, SigmaMustNotGrow) {
  const std::string error = ParseError(With("explore", "sigma_start = 0.1\nsigma_end = 0.5"));
  EXPECT_NE(error.find("sigma_end"), std::string::npos) << error;
}

TEST(Config, MalformedTomlIsAnError) {
  const std::string error = ParseError("[[agents]\nprior = [0, 1, 0]\n");
  EXPECT_NE(error.find("test.toml"), std::string::npos) << error;
}

std::vector<ConfigOverride> Overrides(const std::vector<std::string>& texts) {
  std::vector<ConfigOverride> overrides;
  for (const std::string& text : texts) {
    StatusOr<ConfigOverride> parsed = ParseOverride(text);
    EXPECT_TRUE(parsed.ok()) << text << ": " << parsed.message();
    if (parsed.ok()) overrides.push_back(*parsed);
  }
  return overrides;
}

TEST(ConfigOverride, ParsesKeyEqualsValue) {
  StatusOr<ConfigOverride> parsed = ParseOverride("train.iterations=100");
  ASSERT_TRUE(parsed.ok()) << parsed.message();
  EXPECT_EQ(parsed->key, "train.iterations");
  EXPECT_EQ(parsed->value, "100");
  parsed = ParseOverride("agents[0].prior=[0,0.6,0.4]");
  ASSERT_TRUE(parsed.ok()) << parsed.message();
  EXPECT_EQ(parsed->key, "agents[0].prior");
  EXPECT_EQ(parsed->value, "[0,0.6,0.4]");
  const StatusOr<ConfigOverride> no_value = ParseOverride("train.iterations");
  EXPECT_FALSE(no_value.ok());
  const std::string error = no_value.message();
  EXPECT_NE(error.find("train.iterations"), std::string::npos) << error;
  EXPECT_FALSE(ParseOverride("=5").ok());
}

TEST(ConfigOverride, ScalarOverrides) {
  const RunConfig c = ParseOk(kFullConfig, Overrides({"train.iterations=100", "seed=3", "algo.gamma=0.5"}));
  EXPECT_EQ(c.train.iterations, 100);
  EXPECT_EQ(c.seed, 3u);
  EXPECT_EQ(c.algo.gamma, 0.5);
  EXPECT_EQ(c.algo.tau, 0.1);  // Untouched keys keep the file's values.
}

TEST(ConfigOverride, OverrideCreatesAMissingTable) {
  const RunConfig c = ParseOk(kMinimal, Overrides({"train.iterations=100", "algo.hidden_width=16"}));
  EXPECT_EQ(c.train.iterations, 100);
  EXPECT_EQ(c.algo.hidden_width, 16);
}

TEST(ConfigOverride, BareWordIsAString) {
  EXPECT_EQ(Grid(ParseOk(kMinimal, Overrides({"env.observation=full"}))).observation, ObservationMode::kFull);
  EXPECT_EQ(Grid(ParseOk(kMinimal, Overrides({"env.observation=\"heading\""}))).observation, ObservationMode::kHeading);
  EXPECT_EQ(ParseOk(kMinimal, Overrides({"explore.kind=gumbel"})).explore.kind, ExplorationKind::kGumbel);
}

TEST(ConfigOverride, AgentPriorByBracketOrDottedIndex) {
  RunConfig c = ParseOk(kFullConfig, Overrides({"agents[0].prior=[0.2,0.6,0.2]"}));
  EXPECT_EQ(c.agents[0].prior, (std::vector<double>{0.2, 0.6, 0.2}));
  EXPECT_EQ(c.agents[1].prior, (std::vector<double>{0.4, 0.6, 0.0}));
  c = ParseOk(kFullConfig, Overrides({"agents.1.prior=[0, 0.6, 0.4]"}));
  EXPECT_EQ(c.agents[0].prior, (std::vector<double>{0.0, 0.6, 0.4}));
  EXPECT_EQ(c.agents[1].prior, (std::vector<double>{0.0, 0.6, 0.4}));
  c = ParseOk(kFullConfig, Overrides({"agents[0].lambda=9"}));
  EXPECT_EQ(c.agents[0].lambda, 9.0);
  EXPECT_TRUE(c.agent_sets_lambda[0]);
}

TEST(ConfigOverride, LaterOverridesWin) {
  EXPECT_EQ(ParseOk(kMinimal, Overrides({"seed=3", "seed=4"})).seed, 4u);
}

TEST(ConfigOverride, OverridesAreValidated) {
  std::string error = ParseError(kMinimal, Overrides({"train.iteratons=5"}));
  EXPECT_NE(error.find("train.iteratons"), std::string::npos) << error;
  EXPECT_NE(error.find("train.iterations"), std::string::npos) << error;
  error = ParseError(kMinimal, Overrides({"bogus=1"}));
  EXPECT_NE(error.find("bogus"), std::string::npos) << error;
  error = ParseError(kMinimal, Overrides({"algo.gamma=2"}));
  EXPECT_NE(error.find("algo.gamma"), std::string::npos) << error;
  error = ParseError(kMinimal, Overrides({"agents[0].prior=[0.5,0.6,0.4]"}));
  EXPECT_NE(error.find("agents[0].prior"), std::string::npos) << error;
  error = ParseError(kMinimal, Overrides({"agents[3].prior=[0,0.6,0.4]"}));
  EXPECT_NE(error.find("agents"), std::string::npos) << error;
  error = ParseError(kMinimal, Overrides({"seed.value=3"}));
  EXPECT_NE(error.find("seed"), std::string::npos) << error;
}

TEST(EditDistance, ByHand) {
  EXPECT_EQ(EditDistance("", ""), 0);
  EXPECT_EQ(EditDistance("abc", ""), 3);
  EXPECT_EQ(EditDistance("lamda", "lambda"), 1);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3);
  EXPECT_EQ(EditDistance("flaw", "lawn"), 2);
}

}  // namespace
}  // namespace imbue

namespace imbue {
namespace {

TEST(ConfigName, RejectsSlashesAndControlCharacters) {
  for (const std::string name : {"a/b", "tab\\there", ""}) {
    const StatusOr<RunConfig> r =
        ParseRunConfig("name = \"" + name + "\"\n[[agents]]\nprior = [0.0, 1.0, 0.0]\n", "n.toml");
    EXPECT_FALSE(r.ok()) << name;
    EXPECT_NE(r.message().find("'name'"), std::string::npos) << r.message();
  }
}

TEST(ConfigToml, WritesShortestRoundTripNumbers) {
  const StatusOr<RunConfig> r =
      ParseRunConfig("[[agents]]\nprior = [0.0, 0.6, 0.4]\n[algo]\nkl_floor = 1e-10\nlambda = 2\n", "t.toml");
  ASSERT_TRUE(r.ok()) << r.message();
  const std::string text = RunConfigToToml(*r);
  EXPECT_NE(text.find("prior = [0.0, 0.6, 0.4]"), std::string::npos) << text;
  EXPECT_NE(text.find("lambda = 2.0"), std::string::npos) << text;
  const StatusOr<RunConfig> back = ParseRunConfig(text, "back.toml");
  ASSERT_TRUE(back.ok()) << back.message();
  EXPECT_EQ(back->algo.kl_floor, 1e-10);
  EXPECT_EQ(back->agents[0].prior, r->agents[0].prior);
}

// Every key the resolved config has, taken from RunConfigToToml itself so that
// a key added later is covered too: a wrong type, -1 and 1e12 are each
// rejected with a message naming the key. (algo.gradient_clip takes any
// non-negative norm, so 1e12 is a valid, if useless, clip.)
// Training computes in float32: a value valid in double that is another value
// there (kl_floor = 1e-46 is a floor of 0, and every run diverged at iteration
// 1) is refused naming its key, as is a Gumbel temperature whose logits overflow.
TEST(Config, ValuesFloat32CannotHoldAreRefusedNamingTheKey) {
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"algo.kl_floor", "1e-46"},     {"algo.gamma", "1e-50"},      {"algo.tau", "1e-300"},
      {"algo.lambda", "1e-46"},       {"algo.actor_lr", "1e-46"},   {"algo.critic_lr", "1e-46"},
      {"algo.reward_scale", "1e-46"}, {"agents[0].lambda", "1e-46"}, {"agents[0].prior", "[1e-50, 0.6, 0.4]"},
      {"explore.temperature", "1e-300"}, {"explore.temperature", "1e-37"},
  };
  for (const auto& [key, value] : bad) {
    SCOPED_TRACE(key + " = " + value);
    const std::string error = ParseError(kMinimal, {{key, value}, {"explore.kind", "gumbel"}});
    EXPECT_NE(error.find(key), std::string::npos) << error;
    EXPECT_TRUE(error.find("float32") != std::string::npos) << error;
  }
  // The smallest values that do work are accepted: a subnormal floor, a temperature at the bound.
  EXPECT_FLOAT_EQ(static_cast<float>(ParseOk(kMinimal, {{"algo.kl_floor", "1e-40"}}).algo.kl_floor), 1e-40f);
  EXPECT_GT(MinGumbelTemperature(), 2e-37);
  EXPECT_LT(MinGumbelTemperature(), 3e-37);
  ParseOk(kMinimal, {{"explore.kind", "gumbel"}, {"explore.temperature", "3e-37"}});
}

TEST(Config, EveryKeyRejectsAWrongTypeAndOutOfRangeValuesNamingIt) {
  const StatusOr<RunConfig> preset = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/paper-dual.toml");
  ASSERT_TRUE(preset.ok()) << preset.message();
  const std::string text = RunConfigToToml(*preset);
  std::istringstream lines(text);
  std::string line, table;
  int agent = -1, keys = 0, rejections = 0;
  while (std::getline(lines, line)) {
    if (line.empty()) continue;
    if (line == "[[agents]]") {
      table = "agents[" + std::to_string(++agent) + "]";
      continue;
    }
    if (line.front() == '[') {
      table = line.substr(1, line.size() - 2);
      continue;
    }
    const std::string name = line.substr(0, line.find(" = "));
    const std::string value = line.substr(line.find(" = ") + 3);
    const std::string key = table.empty() ? name : table + "." + name;
    ++keys;
    std::vector<std::string> bad_values;
    if (value.front() == '"') {
      bad_values = {"5"};
    } else {
      bad_values = {"\"word\"", "-1"};
      if (key != "algo.gradient_clip") bad_values.push_back("1e12");
    }
    for (const std::string& bad : bad_values) {
      SCOPED_TRACE(key + " = " + bad);
      const std::string error = ParseError(text, {{key, bad}});
      EXPECT_NE(error.find(key), std::string::npos) << error;
      ++rejections;
    }
  }
  // Every key of a two-agent config (env.kind the 42nd, train.stop_when the 43rd; its settings are printed
  // only with the rule on, and tests/stop_test.cc checks them; train.bf16_products the 44th, printed since
  // the preset's matmul = "fastest" may use bf16; the [contract] table's three the 45th to 47th);
  // update when one is added.
  EXPECT_EQ(keys, 47);
  std::cout << keys << " keys, " << rejections << " bad values rejected\n";
}

}  // namespace
}  // namespace imbue
