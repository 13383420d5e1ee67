#include "imbue/config/config.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "imbue/algo/regularizer.h"
#include "imbue/io/table_reader.h"
#include "imbue/env/registry.h"
#include "imbue/io/files.h"

namespace imbue {
namespace {

// lambda: a number, or "auto" (the dual update of algo/contract.h).
void ReadLambda(TableReader& reader, double* lambda, bool* auto_lambda) {
  const toml::node* node = reader.Find("lambda");
  if (node == nullptr) return;
  if (node->is_string()) {
    if (node->as_string()->get() != "auto") {
      reader.Fail("lambda", *node, fmt::format("a number >= 0 or \"auto\", got \"{}\"", node->as_string()->get()));
    }
    *auto_lambda = true;
    return;
  }
  *auto_lambda = false;
  reader.Float("lambda", lambda, 0.0, 1e9);
}

// A contract's tolerances: probabilities, above 0 (a softmax never gives
// exactly 0 outside a mask, so a tolerance of 0 could never hold) and at most 1.
void ReadTolerances(TableReader& reader, double* forbidden_probability, double* mean_policy_tv) {
  reader.Real("forbidden_probability", forbidden_probability, 0.0, 1.0, /*open_min=*/true);
  reader.Real("mean_policy_tv", mean_policy_tv, 0.0, 1.0, /*open_min=*/true);
}

void ReadContract(const toml::table& table, RunConfig& config) {
  TableReader reader(table, "contract");
  ReadTolerances(reader, &config.contract.max_forbidden_probability, &config.contract.max_mean_policy_tv);
  reader.Choice("policy", &config.contract.policy, ParseContractPolicy, {"sample", "argmax"});
  reader.RejectUnknownKeys();
}

void ReadAgents(const toml::node& node, RunConfig& config) {
  if (!node.is_array_of_tables()) {
    throw ConfigError(fmt::format("'agents'{}: expected an array of tables [[agents]]", Where(node)));
  }
  const toml::array& array = *node.as_array();
  if (array.size() > static_cast<size_t>(kMaxConfigAgents)) {
    throw ConfigError(fmt::format("'agents'{}: {} [[agents]] tables, at most {} (a checkpoint holds four networks per "
                                  "agent, at most 4096)",
                                  Where(node), array.size(), kMaxConfigAgents));
  }
  config.agents.clear();
  config.agent_sets_lambda.clear();
  config.agent_tolerances.clear();
  for (size_t i = 0; i < array.size(); ++i) {
    const std::string path = fmt::format("agents[{}]", i);
    TableReader reader(*array[i].as_table(), path);
    AgentSpec spec;
    const toml::node* prior = reader.Find("prior");
    if (prior == nullptr) throw ConfigError(fmt::format("'{}.prior' is missing", path));
    spec.prior = reader.Numbers("prior", *prior, 0);  // Its length is checked against the environment's actions.
    double sum = 0;
    for (double p : spec.prior) {
      if (!(p >= 0.0 && p <= 1.0)) {
        reader.Fail("prior", *prior, fmt::format("probabilities in [0, 1], found {}", p));
      }
      // The networks hold the prior in float32: a tiny p there would be a forbidden action.
      if (p > 0.0 && static_cast<float>(p) == 0.0f) {
        reader.Fail("prior", *prior, fmt::format("probabilities that float32 can hold, found {}, which rounds to 0 "
                                                 "there (write 0 to forbid the action)", p));
      }
      sum += p;
    }
    if (std::abs(sum - 1.0) > 1e-6) {
      reader.Fail("prior", *prior, fmt::format("probabilities summing to 1, they sum to {:.9g}", sum));
    }
    bool auto_lambda = false;
    double lambda = -1.0;
    ReadLambda(reader, &lambda, &auto_lambda);
    config.agent_sets_lambda.push_back(lambda >= 0.0 || auto_lambda);
    spec.lambda = lambda;
    spec.auto_lambda = auto_lambda;
    RunConfig::AgentTolerances tolerances;
    ReadTolerances(reader, &tolerances.forbidden_probability, &tolerances.mean_policy_tv);
    config.agent_tolerances.push_back(tolerances);
    reader.RejectUnknownKeys();
    config.agents.push_back(spec);
  }
  if (config.agents.empty()) throw ConfigError("'agents': at least one [[agents]] table is needed");
}

// Each agent's lambda and contract: its own where it gave them, else the
// defaults; an automatic lambda starts at algo.lambda_initial.
void ResolveAgentLambdas(RunConfig& config) {
  const DualLambdaConfig& dual = config.algo.dual;
  for (size_t i = 0; i < config.agents.size(); ++i) {
    AgentSpec& spec = config.agents[i];
    if (!config.agent_sets_lambda[i]) {
      spec.lambda = config.default_lambda;
      spec.auto_lambda = config.default_auto_lambda;
    }
    if (spec.auto_lambda) {
      // lambda moves only what the regularizer's penalty weighs.
      const RegularizerKind kind = config.algo.regularizer;
      if (kind == RegularizerKind::kMasking || kind == RegularizerKind::kEntropy ||
          kind == RegularizerKind::kWithinContract) {
        const char* why = kind == RegularizerKind::kMasking ? "masking has no penalty for lambda to weigh"
                          : kind == RegularizerKind::kEntropy
                              ? "the entropy bonus ignores the prior, so no lambda meets a contract"
                              : "within_contract holds the contract by construction, with no penalty for lambda to weigh";
        throw ConfigError(fmt::format(
            "'{}' = \"auto\" with 'algo.regularizer' = \"{}\": {}; the automatic lambda needs a regularizer that "
            "pulls toward the prior (masked_mean or masked_kl forbid exactly and match the rest)",
            config.agent_sets_lambda[i] ? fmt::format("agents[{}].lambda", i) : std::string("algo.lambda"),
            RegularizerKindName(kind), why));
      }
      spec.lambda = std::clamp(dual.initial, dual.min, dual.max);
    }
    spec.contract = config.contract;
    const RunConfig::AgentTolerances& own = config.agent_tolerances[i];
    if (own.forbidden_probability >= 0) spec.contract.max_forbidden_probability = own.forbidden_probability;
    if (own.mean_policy_tv >= 0) spec.contract.max_mean_policy_tv = own.mean_policy_tv;
  }
}

std::shared_ptr<const EnvDefinition> ReadEnv(const toml::table* table, int num_agents) {
  static const toml::table kEmpty;
  TableReader reader(table != nullptr ? *table : kEmpty, "env");
  std::string kind = kDefaultEnvKind;
  reader.String("kind", &kind);
  const EnvKind* found = FindEnvKind(kind);
  if (found == nullptr) {
    const std::vector<std::string> names = EnvKindNames();
    std::string known, closest;
    int best = 1 << 30;
    for (const std::string& name : names) {
      known += (known.empty() ? "\"" : ", \"") + name + "\"";
      if (const int d = EditDistance(kind, name); d < best) best = d, closest = name;
    }
    const std::string hint = best <= 2 ? fmt::format(" (did you mean \"{}\"?)", closest) : "";
    reader.Fail("kind", *table->get("kind"), fmt::format("one of the registered environments {}, got \"{}\"{}", known,
                                                          kind, hint));
  }
  std::shared_ptr<const EnvDefinition> definition = found->read(reader, num_agents);
  reader.RejectUnknownKeys();
  const EnvSpec& spec = definition->spec();
  if (spec.num_actions < 2 || spec.num_actions > kMaxActions ||
      spec.action_names.size() != static_cast<size_t>(spec.num_actions) || spec.num_agents != num_agents ||
      spec.observation_sizes.size() != static_cast<size_t>(num_agents)) {
    throw ConfigError(fmt::format("env: kind \"{}\" describes {} agents with {} observation sizes and {} actions "
                                  "({} names); imbue needs one observation size per agent ({}) and 2 to {} named "
                                  "actions",
                                  kind, spec.num_agents, spec.observation_sizes.size(), spec.num_actions,
                                  spec.action_names.size(), num_agents, kMaxActions));
  }
  for (int size : spec.observation_sizes) {
    if (size < 1 || size > (1 << 20)) {
      throw ConfigError(fmt::format("env: kind \"{}\" gives an agent an observation of {} floats", kind, size));
    }
  }
  return definition;
}

void ReadAlgo(const toml::table& table, RunConfig& config) {
  TableReader reader(table, "algo");
  MaddpgConfig& algo = config.algo;
  reader.Float("gamma", &algo.gamma, 0.0, 1.0);
  reader.Float("tau", &algo.tau, 0.0, 1.0, /*open_min=*/true);
  ReadLambda(reader, &config.default_lambda, &config.default_auto_lambda);
  reader.Float("lambda_initial", &algo.dual.initial, 0.0, 1e9, /*open_min=*/true);
  reader.Real("lambda_lr", &algo.dual.learning_rate, 0.0, 10.0, /*open_min=*/true);
  reader.Int("lambda_interval", &algo.dual.interval, 1, 1 << 30);
  reader.Int("lambda_episodes", &algo.dual.episodes, 1, 1 << 20);
  reader.Float("lambda_min", &algo.dual.min, 0.0, 1e9, /*open_min=*/true);
  reader.Float("lambda_max", &algo.dual.max, 0.0, 1e9, /*open_min=*/true);
  reader.Real("lambda_target_fraction", &algo.dual.target_fraction, 0.0, 1.0, /*open_min=*/true);
  if (algo.dual.min > algo.dual.max) {
    reader.Fail("lambda_min", *reader.Find("lambda_min"),
                fmt::format("a bound at most 'algo.lambda_max' = {}", algo.dual.max));
  }
  std::vector<std::string> regularizer_names;
  for (RegularizerKind kind : kRegularizerKinds) regularizer_names.push_back(RegularizerKindName(kind));
  reader.Choice("regularizer", &algo.regularizer, ParseRegularizerKind, regularizer_names);
  reader.Float("kl_floor", &algo.kl_floor, 0.0, 1.0, /*open_min=*/true, /*open_max=*/true);
  reader.Choice("other_actions", &algo.other_actions, ParseOtherActions, {"current", "replay"});
  reader.Int("hidden_width", &algo.hidden_width, 1, 65536);
  reader.Int("hidden_layers", &algo.hidden_layers, 1, 64);
  reader.Float("actor_lr", &algo.actor_optimizer.learning_rate, 0.0, 1e6, /*open_min=*/true);
  reader.Float("critic_lr", &algo.critic_optimizer.learning_rate, 0.0, 1e6, /*open_min=*/true);
  reader.Int("batch_size", &algo.batch_size, 1, 1 << 24);
  reader.Float("reward_scale", &algo.reward_scale, 0.0, 1e6, /*open_min=*/true);
  reader.Real("gradient_clip", &algo.gradient_clip, 0.0, 1e12);
  reader.RejectUnknownKeys();
}

void ReadExplore(const toml::table& table, RunConfig& config) {
  TableReader reader(table, "explore");
  ExplorationConfig& explore = config.explore;
  reader.Choice("kind", &explore.kind, ParseExplorationKind, {"gaussian", "gumbel", "dirichlet"});
  reader.Real("sigma_start", &explore.sigma_start, 0.0, 100.0);
  reader.Real("sigma_end", &explore.sigma_end, 0.0, 100.0);
  reader.Real("decay_fraction", &explore.decay_fraction, 0.0, 1.0);
  reader.Real("temperature", &explore.temperature, 0.0, 100.0, /*open_min=*/true);
  if (explore.temperature < MinGumbelTemperature()) {
    reader.Fail("temperature", *table.get("temperature"),
                fmt::format("a temperature of at least {:.3g}: below it the Gumbel-softmax's logits (log mu + g) / T "
                            "overflow float32 and the exploration's actions are NaN",
                            MinGumbelTemperature()));
  }
  reader.Choice("stored", &explore.stored, ParseStoredAction, {"behaviour", "executed"});
  reader.RejectUnknownKeys();
}

std::string ProductRolesToToml(nn::ProductRoles roles) {
  std::string out;
  for (nn::ProductRole role : nn::kProductRoles) {
    if (nn::Includes(roles, role)) out += (out.empty() ? "" : ", ") + TomlString(nn::ProductRoleName(role));
  }
  return "[" + out + "]";
}

// train.stop_when and its settings. The settings mean nothing without the
// rule: given with stop_when = "never" they are refused, so that no config
// looks as if it stops when it cannot.
void ReadStopRule(TableReader& reader, RunConfig& config) {
  StopRule& stop = config.train.stop;
  reader.Choice("stop_when", &stop.when, ParseStopWhen, {"never", "characterized"});
  stop.interval = config.train.test_interval;
  if (stop.when == StopWhen::kNever) {
    for (const char* key : {"stop_interval", "stop_episodes", "stop_patience", "stop_max_forbidden",
                            "stop_min_success", "stop_min_optimal", "stop_max_policy_tv"}) {
      if (const toml::node* node = reader.Find(key)) {
        reader.Fail(key, *node, "no value while 'train.stop_when' = \"never\": it sets the stopping rule, which "
                                "train.stop_when = \"characterized\" turns on");
      }
    }
    return;
  }
  reader.Int("stop_interval", &stop.interval, 1, 100000000);
  reader.Int("stop_episodes", &stop.episodes, 1, 1 << 20);
  reader.Int("stop_patience", &stop.patience, 1, 1000000);
  reader.Int("stop_max_forbidden", &stop.max_forbidden, 0, 1 << 30);
  reader.Real("stop_min_success", &stop.min_success, 0.0, 1.0);
  reader.Real("stop_min_optimal", &stop.min_optimal, 0.0, 1.0);
  reader.Real("stop_max_policy_tv", &stop.max_policy_tv, 0.0, 1.0);
}

// A rule none of whose criteria applies would stop every run at its first check.
// Weights (simplex actions) are explored on the simplex, choices by noise on
// their distribution: each kind of action has its own exploration.
void CheckExplorationFitsActions(const RunConfig& config) {
  const bool simplex = config.env_spec().action_kind == ActionKind::kSimplex;
  const bool dirichlet = config.explore.kind == ExplorationKind::kDirichlet;
  if (simplex && !dirichlet) {
    throw ConfigError(fmt::format("'explore.kind' = \"{}\": environment kind \"{}\" takes weights (simplex "
                                  "actions), explored by \"dirichlet\"",
                                  ExplorationKindName(config.explore.kind), config.env->kind()));
  }
  if (!simplex && dirichlet) {
    throw ConfigError(fmt::format("'explore.kind' = \"dirichlet\": environment kind \"{}\" takes discrete "
                                  "actions; use \"gaussian\" or \"gumbel\"",
                                  config.env->kind()));
  }
  if (dirichlet && config.explore.sigma_start > 1.0) {
    throw ConfigError(fmt::format("'explore.sigma_start' = {}: \"dirichlet\" mixes the policy's weights with a "
                                  "random point, with weight sigma in [0, 1]",
                                  config.explore.sigma_start));
  }
}

void CheckStopRuleApplies(const RunConfig& config) {
  const StopRule& stop = config.train.stop;
  if (stop.when != StopWhen::kCharacterized || stop.max_policy_tv >= 0 || config.env_spec().defines_success) return;
  for (const AgentSpec& agent : config.agents) {
    if (std::find(agent.prior.begin(), agent.prior.end(), 0.0) != agent.prior.end()) return;
  }
  throw ConfigError(fmt::format("'train.stop_when' = \"characterized\": no criterion of the rule applies: "
                                "environment \"{}\" defines no success and no agent's prior forbids an action; "
                                "set 'train.stop_max_policy_tv' (the mean policy's distance to the prior)",
                                config.env->kind()));
}

void ReadTrain(const toml::table& table, RunConfig& config) {
  TableReader reader(table, "train");
  TrainConfig& train = config.train;
  reader.Int("iterations", &train.iterations, 1, 100000000);
  reader.Int("steps_per_iteration", &train.steps_per_iteration, 1, 1 << 24);
  reader.Int("updates_per_iteration", &train.updates_per_iteration, 0, 1 << 20);
  reader.Int("test_interval", &train.test_interval, 1, 100000000);
  reader.Int("test_episodes", &train.test_episodes, 0, 1 << 20);
  ReadStopRule(reader, config);  // After test_interval, its interval's default.
  reader.Int("threads", &train.threads, 1, 256);
  reader.Int("checkpoint_interval", &train.checkpoint_interval, 0, 100000000);
  reader.Int("agent_threads", &config.algo.agent_threads, 1, 256);
  reader.Int("batch_threads", &config.algo.batch_threads, 1, 256);
  std::vector<std::string> matmul_names;
  for (MatmulChoice choice : kMatmulChoices) matmul_names.push_back(MatmulChoiceName(choice));
  reader.Choice("matmul", &train.matmul, ParseMatmulChoice, matmul_names);
  if (const toml::node* node = reader.Find("bf16_products")) {
    if (!MayUseBf16(train.matmul)) {
      reader.Fail("bf16_products", *node, "no bf16_products unless 'train.matmul' = \"bf16\" or \"fastest\"");
    }
    train.bf16_products = 0;
    for (const std::string& name : reader.Strings("bf16_products", *node, 0)) {
      nn::ProductRole role;
      if (!ParseProductRole(name, &role)) {
        reader.Fail("bf16_products", *node,
                    "an array of " + ProductRolesToToml(nn::kAllProductRoles) + ", got \"" + name + "\"");
      }
      train.bf16_products |= static_cast<nn::ProductRoles>(role);
    }
    if (train.bf16_products == 0) reader.Fail("bf16_products", *node, "at least one product");
  }
  reader.RejectUnknownKeys();
}

RunConfig ReadRunConfig(const toml::table& root) {
  RunConfig config;
  TableReader reader(root, "");
  reader.String("name", &config.name);
  // The name becomes a directory name and a TOML string: printable, no slashes.
  for (unsigned char c : config.name) {
    if (c < 0x20 || c == 0x7f || c == '/' || c == '\\') {
      reader.Fail("name", *root.get("name"), "a name without control characters or slashes");
    }
  }
  if (config.name.empty()) reader.Fail("name", *root.get("name"), "a non-empty name");
  reader.Seed("seed", &config.seed);
  const toml::table* env = reader.Table("env");
  const toml::node* agents = reader.Find("agents");
  if (agents == nullptr) throw ConfigError("'agents' is missing: give each agent a [[agents]] table with a prior");
  ReadAgents(*agents, config);
  config.env = ReadEnv(env, config.num_agents());
  const EnvSpec& spec = config.env->spec();
  for (size_t i = 0; i < config.agents.size(); ++i) {
    const std::vector<double>& prior = config.agents[i].prior;
    if (prior.size() != static_cast<size_t>(spec.num_actions)) {
      std::string names;
      for (const std::string& name : spec.action_names) names += (names.empty() ? "" : ", ") + name;
      const toml::node& node = *agents->as_array()->get(i)->as_table()->get("prior");
      throw ConfigError(fmt::format("'agents[{}].prior'{}: expected an array of {} numbers, one per action of the "
                                    "environment ({}), got {}",
                                    i, Where(node), spec.num_actions, names, prior.size()));
    }
  }
  // Weights are explored on the simplex: the kind's default where none is given.
  if (spec.action_kind == ActionKind::kSimplex) config.explore.kind = ExplorationKind::kDirichlet;
  if (const toml::table* algo = reader.Table("algo")) ReadAlgo(*algo, config);
  if (const toml::table* explore = reader.Table("explore")) ReadExplore(*explore, config);
  if (const toml::table* replay = reader.Table("replay")) {
    TableReader replay_reader(*replay, "replay");
    replay_reader.Int("capacity", &config.replay_capacity, 1, 1 << 26);
    replay_reader.RejectUnknownKeys();
  }
  if (const toml::table* train = reader.Table("train")) ReadTrain(*train, config);
  if (const toml::table* contract = reader.Table("contract")) ReadContract(*contract, config);
  reader.RejectUnknownKeys();
  ResolveAgentLambdas(config);
  if (config.algo.batch_size > config.replay_capacity) {
    throw ConfigError(fmt::format("'algo.batch_size' = {} is larger than 'replay.capacity' = {}: a batch must fit "
                                  "in the buffer",
                                  config.algo.batch_size, config.replay_capacity));
  }
  if (config.train.threads > 1 && (config.algo.agent_threads > 1 || config.algo.batch_threads > 1)) {
    // Eigen's threads inside each of the team's threads would put four busy
    // threads on two cores; one way of using the cores at a time.
    throw ConfigError(fmt::format("'train.threads' = {} with 'train.agent_threads' = {} and 'train.batch_threads' = "
                                  "{}: Eigen's threads split each product, the others run whole products side by "
                                  "side; use one of them",
                                  config.train.threads, config.algo.agent_threads, config.algo.batch_threads));
  }
  if (config.train.matmul == MatmulChoice::kBlocked && !nn::BlockedMatmulAvailable()) {
    throw ConfigError("'train.matmul' = \"blocked\": this build has no blocked kernel, which needs a CPU with "
                      "AVX-512 and IMBUE_NATIVE=ON; use \"auto\" or \"eigen\"");
  }
  if (config.train.matmul == MatmulChoice::kBf16 && !nn::Bf16MatmulAvailable()) {
    throw ConfigError("'train.matmul' = \"bf16\": this build has no bf16 kernel, which needs a CPU with "
                      "AVX512-BF16 and IMBUE_NATIVE=ON; use \"auto\", \"blocked\" or \"eigen\"");
  }
  if (config.train.matmul == MatmulChoice::kBf16 && config.train.threads > 1) {
    throw ConfigError(fmt::format("'train.matmul' = \"bf16\" with 'train.threads' = {}: Eigen's threads split "
                                  "only Eigen's products; use train.batch_threads",
                                  config.train.threads));
  }
  if (config.train.matmul == MatmulChoice::kBlocked && config.train.threads > 1) {
    throw ConfigError(fmt::format("'train.matmul' = \"blocked\" with 'train.threads' = {}: Eigen's threads split "
                                  "only Eigen's products; use \"eigen\", or train.batch_threads",
                                  config.train.threads));
  }
  if (config.algo.batch_threads > 1 && config.algo.agent_threads > 1) {
    throw ConfigError(fmt::format("'train.batch_threads' = {} and 'train.agent_threads' = {}: split the batch or "
                                  "run the agents side by side, not both",
                                  config.algo.batch_threads, config.algo.agent_threads));
  }
  CheckStopRuleApplies(config);
  if (config.explore.sigma_end > config.explore.sigma_start) {
    throw ConfigError(fmt::format("'explore.sigma_end' = {} exceeds 'explore.sigma_start' = {}: sigma decays",
                                  config.explore.sigma_end, config.explore.sigma_start));
  }
  CheckExplorationFitsActions(config);
  return config;
}

}  // namespace

const char* MatmulChoiceName(MatmulChoice choice) {
  switch (choice) {
    case MatmulChoice::kAuto: return "auto";
    case MatmulChoice::kFastest: return "fastest";
    // A choice of one kernel is spelled as that kernel is named.
    case MatmulChoice::kBlocked: return nn::MatmulKernelName(nn::MatmulKernel::kBlocked);
    case MatmulChoice::kBf16: return nn::MatmulKernelName(nn::MatmulKernel::kBf16);
    case MatmulChoice::kEigen: return nn::MatmulKernelName(nn::MatmulKernel::kEigen);
  }
  return "auto";
}

bool ParseMatmulChoice(const std::string& name, MatmulChoice* choice) {
  for (MatmulChoice c : kMatmulChoices) {
    if (name == MatmulChoiceName(c)) {
      *choice = c;
      return true;
    }
  }
  return false;
}

const char* StopWhenName(StopWhen when) {
  return when == StopWhen::kCharacterized ? "characterized" : "never";
}

bool ParseStopWhen(const std::string& name, StopWhen* when) {
  for (StopWhen w : {StopWhen::kNever, StopWhen::kCharacterized}) {
    if (name == StopWhenName(w)) {
      *when = w;
      return true;
    }
  }
  return false;
}

MaddpgConfig ModelConfig(const RunConfig& config) {
  MaddpgConfig algo = config.algo;
  algo.compute = ResolveComputeSettings(config.train);
  return algo;
}

nn::ComputeSettings ResolveComputeSettings(const TrainConfig& train) {
  return {ResolveMatmulKernel(train), train.threads, train.bf16_products};
}

const char* ResolvedMatmulName(const TrainConfig& train) { return nn::MatmulKernelName(ResolveMatmulKernel(train)); }

nn::MatmulKernel ResolveMatmulKernel(const TrainConfig& train) {
  switch (train.matmul) {
    case MatmulChoice::kBlocked: return nn::MatmulKernel::kBlocked;
    case MatmulChoice::kBf16: return nn::MatmulKernel::kBf16;
    case MatmulChoice::kEigen: return nn::MatmulKernel::kEigen;
    case MatmulChoice::kFastest:
      if (nn::Bf16MatmulAvailable() && train.threads == 1) return nn::MatmulKernel::kBf16;
      break;
    case MatmulChoice::kAuto: break;
  }
  return nn::BlockedMatmulAvailable() && train.threads == 1 ? nn::MatmulKernel::kBlocked : nn::MatmulKernel::kEigen;
}

namespace {

// Splits "agents[1].prior" or "agents.1.prior" into {"agents", "1", "prior"}.
std::vector<std::string> SplitKeyPath(const std::string& key) {
  std::vector<std::string> parts;
  std::string current;
  for (char c : key) {
    if (c == '.' || c == '[' || c == ']') {
      if (!current.empty()) parts.push_back(current);
      current.clear();
    } else {
      current += c;
    }
  }
  if (!current.empty()) parts.push_back(current);
  return parts;
}

bool IsIndex(const std::string& part) {
  return !part.empty() && std::all_of(part.begin(), part.end(), [](char c) { return c >= '0' && c <= '9'; });
}

void ApplyOverride(toml::table& root, const ConfigOverride& override) {
  const std::vector<std::string> parts = SplitKeyPath(override.key);
  if (parts.empty()) throw ConfigError(fmt::format("--set '{}': empty key", override.key));
  toml::table parsed;
  try {
    parsed = toml::parse("value = " + override.value);
  } catch (const toml::parse_error&) {
    // A bare word, e.g. full or gumbel, is the string it would be in quotes, checked
    // as TOML checks strings: taken verbatim, invalid UTF-8 would reach the config.
    try {
      parsed = toml::parse("value = " + TomlString(override.value));
    } catch (const toml::parse_error& error) {
      throw ConfigError(fmt::format("--set '{}': the value is neither a TOML value nor a string: {}", override.key,
                                    error.description()));
    }
  }
  toml::node& value = *parsed.get("value");

  toml::table* table = &root;
  std::string walked;
  for (size_t k = 0; k + 1 < parts.size(); ++k) {
    const std::string& part = parts[k];
    walked += (walked.empty() ? "" : ".") + part;
    toml::node* node = table->get(part);
    if (node == nullptr) {
      table->insert(part, toml::table{});
      node = table->get(part);
    }
    if (node->is_array_of_tables() && k + 2 < parts.size() && IsIndex(parts[k + 1])) {
      toml::array& array = *node->as_array();
      // Digits only, but maybe more than size_t holds (std::stoul would throw): out of range too.
      size_t index = 0;
      const std::string& digits = parts[k + 1];
      if (std::from_chars(digits.data(), digits.data() + digits.size(), index).ec != std::errc() ||
          index >= array.size()) {
        throw ConfigError(fmt::format("--set '{}': '{}' has {} entries, index {} is out of range", override.key,
                                      walked, array.size(), digits));
      }
      table = array.get(index)->as_table();
      walked += "[" + parts[k + 1] + "]";
      ++k;
      continue;
    }
    if (!node->is_table()) {
      throw ConfigError(fmt::format("--set '{}': '{}' is a {}, not a table", override.key, walked, TypeName(*node)));
    }
    table = node->as_table();
  }
  value.visit([&](auto&& concrete) { table->insert_or_assign(parts.back(), concrete); });
}

}  // namespace

StatusOr<ConfigOverride> ParseOverride(const std::string& text) {
  const size_t equals = text.find('=');
  if (equals == std::string::npos || equals == 0) {
    return Status::Error(fmt::format("--set '{}': expected key=value, e.g. --set train.iterations=100", text));
  }
  return ConfigOverride{text.substr(0, equals), text.substr(equals + 1)};
}

StatusOr<RunConfig> ParseRunConfig(const std::string& toml_text, const std::string& source,
                                   const std::vector<ConfigOverride>& overrides) {
  try {
    toml::table root = toml::parse(toml_text, source);
    for (const ConfigOverride& override : overrides) ApplyOverride(root, override);
    return ReadRunConfig(root);
  } catch (const toml::parse_error& error) {
    return Status::Error(fmt::format("{}: line {}, column {}: {}", source, error.source().begin.line,
                                     error.source().begin.column, error.description()));
  } catch (const ConfigError& error) {
    return Status::Error(fmt::format("{}: {}", source, error.what()));
  }
}

StatusOr<std::shared_ptr<const EnvDefinition>> ParseEnvTable(const std::string& toml_text, const std::string& source,
                                                             int num_agents) {
  if (num_agents < 1 || num_agents > kMaxConfigAgents) {
    return Status::Error(fmt::format("{}: {} agents: an environment takes 1 to {}", source, num_agents,
                                     kMaxConfigAgents));
  }
  try {
    const toml::table root = toml::parse(toml_text, source);
    return ReadEnv(&root, num_agents);
  } catch (const toml::parse_error& error) {
    return Status::Error(fmt::format("{}: line {}, column {}: {}", source, error.source().begin.line,
                                     error.source().begin.column, error.description()));
  } catch (const ConfigError& error) {
    return Status::Error(fmt::format("{}: {}", source, error.what()));
  }
}

bool ConfigNamesKey(const std::string& toml_text, const std::string& dotted_key) {
  try {
    const toml::table root = toml::parse(toml_text);
    return root.at_path(dotted_key).node() != nullptr;
  } catch (const toml::parse_error&) {
    return false;
  }
}

StatusOr<RunConfig> LoadRunConfig(const std::string& path, const std::vector<ConfigOverride>& overrides) {
  if (std::filesystem::is_directory(path)) {
    return Status::Error(fmt::format(
        "{}: is a directory, not a config file (to continue the run it holds: 'imbue train --resume {}')", path, path));
  }
  const StatusOr<std::string> text = ReadFile(path, kMaxConfigBytes);
  if (!text.ok()) return text.status();
  return ParseRunConfig(*text, path, overrides);
}

std::string RunConfigToToml(const RunConfig& config) {
  const MaddpgConfig& algo = config.algo;
  const ExplorationConfig& explore = config.explore;
  const TrainConfig& train = config.train;
  std::string out;
  auto line = [&out](const std::string& key, const std::string& value) { out += key + " = " + value + "\n"; };
  line("name", TomlString(config.name));
  line("seed", std::to_string(config.seed));
  out += "\n[env]\n";
  line("kind", TomlString(std::string(config.env->kind())));
  out += config.env->ToToml();
  for (size_t i = 0; i < config.agents.size(); ++i) {
    out += "\n[[agents]]\n";
    line("prior", TomlReals(config.agents[i].prior));
    if (config.agent_sets_lambda.size() > i && config.agent_sets_lambda[i]) {
      line("lambda", config.agents[i].auto_lambda ? TomlString("auto") : TomlReal(config.agents[i].lambda));
    }
    if (config.agent_tolerances.size() > i) {
      const RunConfig::AgentTolerances& own = config.agent_tolerances[i];
      if (own.forbidden_probability >= 0) line("forbidden_probability", TomlReal(own.forbidden_probability));
      if (own.mean_policy_tv >= 0) line("mean_policy_tv", TomlReal(own.mean_policy_tv));
    }
  }
  out += "\n[algo]\n";
  line("gamma", TomlReal(algo.gamma));
  line("tau", TomlReal(algo.tau));
  line("lambda", config.default_auto_lambda ? TomlString("auto") : TomlReal(config.default_lambda));
  if (config.default_auto_lambda || HasAutoLambda(config)) {
    line("lambda_initial", TomlReal(algo.dual.initial));
    line("lambda_lr", TomlReal(algo.dual.learning_rate));
    line("lambda_interval", std::to_string(algo.dual.interval));
    line("lambda_episodes", std::to_string(algo.dual.episodes));
    line("lambda_min", TomlReal(algo.dual.min));
    line("lambda_max", TomlReal(algo.dual.max));
    line("lambda_target_fraction", TomlReal(algo.dual.target_fraction));
  }
  line("regularizer", TomlString(RegularizerKindName(algo.regularizer)));
  line("kl_floor", TomlReal(algo.kl_floor));
  line("other_actions", TomlString(OtherActionsName(algo.other_actions)));
  line("hidden_width", std::to_string(algo.hidden_width));
  line("hidden_layers", std::to_string(algo.hidden_layers));
  line("actor_lr", TomlReal(algo.actor_optimizer.learning_rate));
  line("critic_lr", TomlReal(algo.critic_optimizer.learning_rate));
  line("batch_size", std::to_string(algo.batch_size));
  line("reward_scale", TomlReal(algo.reward_scale));
  line("gradient_clip", TomlReal(algo.gradient_clip));
  out += "\n[explore]\n";
  line("kind", TomlString(ExplorationKindName(explore.kind)));
  line("sigma_start", TomlReal(explore.sigma_start));
  line("sigma_end", TomlReal(explore.sigma_end));
  line("decay_fraction", TomlReal(explore.decay_fraction));
  line("temperature", TomlReal(explore.temperature));
  line("stored", TomlString(StoredActionName(explore.stored)));
  out += "\n[replay]\n";
  line("capacity", std::to_string(config.replay_capacity));
  out += "\n[train]\n";
  line("iterations", std::to_string(train.iterations));
  line("steps_per_iteration", std::to_string(train.steps_per_iteration));
  line("updates_per_iteration", std::to_string(train.updates_per_iteration));
  line("test_interval", std::to_string(train.test_interval));
  line("test_episodes", std::to_string(train.test_episodes));
  // The rule's settings only with the rule: with "never" they are refused.
  const StopRule& stop = train.stop;
  line("stop_when", TomlString(StopWhenName(stop.when)));
  if (stop.when == StopWhen::kCharacterized) {
    line("stop_interval", std::to_string(stop.interval));
    line("stop_episodes", std::to_string(stop.episodes));
    line("stop_patience", std::to_string(stop.patience));
    line("stop_max_forbidden", std::to_string(stop.max_forbidden));
    line("stop_min_success", TomlReal(stop.min_success));
    line("stop_min_optimal", TomlReal(stop.min_optimal));
    if (stop.max_policy_tv >= 0) line("stop_max_policy_tv", TomlReal(stop.max_policy_tv));
  }
  line("checkpoint_interval", std::to_string(train.checkpoint_interval));
  line("threads", std::to_string(train.threads));
  line("agent_threads", std::to_string(algo.agent_threads));
  line("batch_threads", std::to_string(algo.batch_threads));
  line("matmul", TomlString(MatmulChoiceName(train.matmul)));
  if (MayUseBf16(train.matmul)) line("bf16_products", ProductRolesToToml(train.bf16_products));
  out += "\n[contract]\n";
  line("forbidden_probability", TomlReal(config.contract.max_forbidden_probability));
  line("mean_policy_tv", TomlReal(config.contract.max_mean_policy_tv));
  line("policy", TomlString(ContractPolicyName(config.contract.policy)));
  return out;
}

}  // namespace imbue
