#include "imbue/config/config.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <toml++/toml.h>

namespace imbue {
namespace {

struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::string Where(const toml::node& node) {
  const auto& begin = node.source().begin;
  if (begin.line == 0) return "";
  return fmt::format(" (line {}, column {})", begin.line, begin.column);
}

std::string TypeName(const toml::node& node) {
  std::ostringstream out;
  out << node.type();
  return out.str();
}

// A number node's value. Not value<double>(): it is empty for an integer beyond
// 2^53, which a double cannot hold exactly (every range check rejects those).
double NumberValue(const toml::node& node) {
  if (const toml::value<int64_t>* integer = node.as_integer()) return static_cast<double>(integer->get());
  return node.as_floating_point()->get();
}

// Reads the keys of one table, remembers which exist, and rejects the rest.
class TableReader {
 public:
  TableReader(const toml::table& table, std::string path) : table_(table), path_(std::move(path)) {}

  std::string KeyPath(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  const toml::node* Find(const std::string& key) {
    known_.push_back(key);
    return table_.get(key);
  }

  void Int(const std::string& key, int* out, long long min, long long max) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    if (!node->is_integer()) Fail(key, *node, fmt::format("an integer in [{}, {}]", min, max));
    const long long value = node->as_integer()->get();
    if (value < min || value > max) {
      Fail(key, *node, fmt::format("an integer in [{}, {}], got {}", min, max, value));
    }
    *out = static_cast<int>(value);
  }

  void Seed(const std::string& key, uint64_t* out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    if (!node->is_integer() || node->as_integer()->get() < 0) Fail(key, *node, "a non-negative integer");
    *out = static_cast<uint64_t>(node->as_integer()->get());
  }

  // A real number; integers are accepted. Bounds are closed unless open_min/open_max.
  void Real(const std::string& key, double* out, double min, double max, bool open_min = false,
            bool open_max = false) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    const std::string range = fmt::format("{}{}, {}{}", open_min ? "(" : "[", min, max, open_max ? ")" : "]");
    if (!node->is_number()) Fail(key, *node, "a number in " + range);
    const double value = NumberValue(*node);
    const bool below = open_min ? !(value > min) : !(value >= min);
    const bool above = open_max ? !(value < max) : !(value <= max);
    if (below || above) Fail(key, *node, fmt::format("a number in {}, got {}", range, value));
    *out = value;
  }

  void String(const std::string& key, std::string* out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    if (!node->is_string()) Fail(key, *node, "a string");
    *out = node->as_string()->get();
  }

  // A string that must be one of choices; parse maps it to the enum.
  template <class E, class ParseFn>
  void Choice(const std::string& key, E* out, ParseFn parse, const std::vector<std::string>& choices) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    std::string joined;
    for (const std::string& c : choices) joined += (joined.empty() ? "" : ", ") + ("\"" + c + "\"");
    if (!node->is_string()) Fail(key, *node, "one of " + joined);
    const std::string value = node->as_string()->get();
    if (!parse(value, out)) Fail(key, *node, fmt::format("one of {}, got \"{}\"", joined, value));
  }

  std::vector<double> Numbers(const std::string& key, const toml::node& node, size_t expected_size) {
    const std::string expected = expected_size > 0 ? fmt::format("an array of {} numbers", expected_size)
                                                   : "an array of numbers";
    if (!node.is_array()) Fail(key, node, expected);
    const toml::array& array = *node.as_array();
    std::vector<double> values;
    for (const toml::node& element : array) {
      if (!element.is_number()) Fail(key, node, expected + ", found a " + TypeName(element));
      values.push_back(NumberValue(element));
    }
    if (expected_size > 0 && values.size() != expected_size) {
      Fail(key, node, fmt::format("{}, got {}", expected, values.size()));
    }
    return values;
  }

  const toml::table* Table(const std::string& key) {
    const toml::node* node = Find(key);
    if (node == nullptr) return nullptr;
    if (!node->is_table()) Fail(key, *node, "a table [" + KeyPath(key) + "]");
    return node->as_table();
  }

  // Every key that was not asked for is an error naming the closest known key.
  void RejectUnknownKeys() const {
    for (auto&& [key, node] : table_) {
      const std::string name(key.str());
      if (std::find(known_.begin(), known_.end(), name) != known_.end()) continue;
      std::string best;
      int best_distance = std::numeric_limits<int>::max();
      for (const std::string& candidate : known_) {
        const int distance = EditDistance(name, candidate);
        if (distance < best_distance) {
          best_distance = distance;
          best = candidate;
        }
      }
      std::string hint;
      if (!best.empty() && best_distance <= std::max<int>(2, static_cast<int>(name.size()) / 2)) {
        hint = fmt::format(" (did you mean '{}'?)", KeyPath(best));
      } else if (!known_.empty()) {
        std::string all;
        for (const std::string& k : known_) all += (all.empty() ? "" : ", ") + k;
        hint = fmt::format(" (known keys here: {})", all);
      }
      throw ConfigError(fmt::format("unknown key '{}'{}{}", KeyPath(name), Where(node), hint));
    }
  }

  [[noreturn]] void Fail(const std::string& key, const toml::node& node, const std::string& expected) const {
    throw ConfigError(fmt::format("'{}'{}: expected {}", KeyPath(key), Where(node), expected));
  }

 private:
  const toml::table& table_;
  std::string path_;
  std::vector<std::string> known_;
};

void ReadEnv(const toml::table& table, RunConfig& config) {
  TableReader reader(table, "env");
  EnvConfig& env = config.env;
  reader.Int("width", &env.width, 2, 1024);
  reader.Int("height", &env.height, 2, 1024);
  reader.Int("max_steps", &env.max_steps, 1, 1000000);
  reader.Int("start_heading", &env.start_heading, 0, 3);
  if (const toml::node* node = reader.Find("start")) {
    const std::vector<double> start = reader.Numbers("start", *node, 2);
    for (double v : start) {
      if (v != std::floor(v)) reader.Fail("start", *node, "two integers [x, y]");
    }
    // Checked before the cast: a double outside int's range (3e9, inf) makes it undefined.
    if (start[0] < 0 || start[0] >= env.width || start[1] < 0 || start[1] >= env.height) {
      reader.Fail("start", *node,
                  fmt::format("a cell inside the {}x{} grid (0 <= x < {}, 0 <= y < {}), got [{}, {}]", env.width,
                              env.height, env.width, env.height, start[0], start[1]));
    }
    env.start = {static_cast<int>(start[0]), static_cast<int>(start[1])};
  } else if (env.start.x >= env.width || env.start.y >= env.height) {
    // A smaller grid without a start of its own: the default start must fit it too.
    throw ConfigError(fmt::format("'env.start' is not given and its default [{}, {}] lies outside the {}x{} grid: "
                                  "give a start inside it",
                                  env.start.x, env.start.y, env.width, env.height));
  }
  reader.Choice("observation", &env.observation, ParseObservationMode, {"displacement", "heading", "full"});
  reader.Choice("reward", &env.reward, ParseRewardKind, {"distance", "step"});
  reader.RejectUnknownKeys();
}

void ReadAgents(const toml::node& node, RunConfig& config) {
  if (!node.is_array_of_tables()) {
    throw ConfigError(fmt::format("'agents'{}: expected an array of tables [[agents]]", Where(node)));
  }
  const toml::array& array = *node.as_array();
  config.agents.clear();
  config.agent_sets_lambda.clear();
  for (size_t i = 0; i < array.size(); ++i) {
    const std::string path = fmt::format("agents[{}]", i);
    TableReader reader(*array[i].as_table(), path);
    AgentSpec spec;
    const toml::node* prior = reader.Find("prior");
    if (prior == nullptr) throw ConfigError(fmt::format("'{}.prior' is missing", path));
    spec.prior = reader.Numbers("prior", *prior, kNumActions);
    double sum = 0;
    for (double p : spec.prior) {
      if (!(p >= 0.0 && p <= 1.0)) {
        reader.Fail("prior", *prior, fmt::format("probabilities in [0, 1], found {}", p));
      }
      sum += p;
    }
    if (std::abs(sum - 1.0) > 1e-6) {
      reader.Fail("prior", *prior, fmt::format("probabilities summing to 1, they sum to {}", sum));
    }
    double lambda = -1.0;
    reader.Real("lambda", &lambda, 0.0, 1e9);
    config.agent_sets_lambda.push_back(lambda >= 0.0);
    spec.lambda = lambda;
    reader.RejectUnknownKeys();
    config.agents.push_back(spec);
  }
  if (config.agents.empty()) throw ConfigError("'agents': at least one [[agents]] table is needed");
}

void ReadAlgo(const toml::table& table, RunConfig& config) {
  TableReader reader(table, "algo");
  MaddpgConfig& algo = config.algo;
  reader.Real("gamma", &algo.gamma, 0.0, 1.0);
  reader.Real("tau", &algo.tau, 0.0, 1.0, /*open_min=*/true);
  reader.Real("lambda", &config.default_lambda, 0.0, 1e9);
  reader.Choice("regularizer", &algo.regularizer, ParseRegularizerKind,
                {"batch_mean_l2", "per_state_l2", "per_state_kl"});
  reader.Real("kl_floor", &algo.kl_floor, 0.0, 1.0, /*open_min=*/true, /*open_max=*/true);
  reader.Choice("other_actions", &algo.other_actions, ParseOtherActions, {"current", "replay"});
  reader.Int("hidden_width", &algo.hidden_width, 1, 65536);
  reader.Int("hidden_layers", &algo.hidden_layers, 1, 64);
  reader.Real("actor_lr", &algo.actor_optimizer.learning_rate, 0.0, 1e6, /*open_min=*/true);
  reader.Real("critic_lr", &algo.critic_optimizer.learning_rate, 0.0, 1e6, /*open_min=*/true);
  reader.Int("batch_size", &algo.batch_size, 1, 1 << 24);
  reader.Real("reward_scale", &algo.reward_scale, 0.0, 1e6, /*open_min=*/true);
  reader.Real("gradient_clip", &algo.gradient_clip, 0.0, 1e12);
  reader.RejectUnknownKeys();
}

void ReadExplore(const toml::table& table, RunConfig& config) {
  TableReader reader(table, "explore");
  ExplorationConfig& explore = config.explore;
  reader.Choice("kind", &explore.kind, ParseExplorationKind, {"gaussian", "gumbel"});
  reader.Real("sigma_start", &explore.sigma_start, 0.0, 100.0);
  reader.Real("sigma_end", &explore.sigma_end, 0.0, 100.0);
  reader.Real("decay_fraction", &explore.decay_fraction, 0.0, 1.0);
  reader.Real("temperature", &explore.temperature, 0.0, 100.0, /*open_min=*/true);
  reader.Choice("stored", &explore.stored, ParseStoredAction, {"behaviour", "executed"});
  reader.RejectUnknownKeys();
}

void ReadTrain(const toml::table& table, RunConfig& config) {
  TableReader reader(table, "train");
  TrainConfig& train = config.train;
  reader.Int("iterations", &train.iterations, 1, 100000000);
  reader.Int("steps_per_iteration", &train.steps_per_iteration, 1, 1 << 24);
  reader.Int("updates_per_iteration", &train.updates_per_iteration, 0, 1 << 20);
  reader.Int("test_interval", &train.test_interval, 1, 100000000);
  reader.Int("test_episodes", &train.test_episodes, 0, 1 << 20);
  reader.Int("threads", &train.threads, 1, 256);
  reader.Int("checkpoint_interval", &train.checkpoint_interval, 0, 100000000);
  reader.Int("agent_threads", &config.algo.agent_threads, 1, 256);
  reader.Int("batch_threads", &config.algo.batch_threads, 1, 256);
  reader.Choice("matmul", &train.matmul, ParseMatmulChoice, {"auto", "blocked", "eigen"});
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
  if (const toml::table* env = reader.Table("env")) ReadEnv(*env, config);
  const toml::node* agents = reader.Find("agents");
  if (agents == nullptr) throw ConfigError("'agents' is missing: give each agent a [[agents]] table with a prior");
  ReadAgents(*agents, config);
  if (const toml::table* algo = reader.Table("algo")) ReadAlgo(*algo, config);
  if (const toml::table* explore = reader.Table("explore")) ReadExplore(*explore, config);
  if (const toml::table* replay = reader.Table("replay")) {
    TableReader replay_reader(*replay, "replay");
    replay_reader.Int("capacity", &config.replay_capacity, 1, 1 << 26);
    replay_reader.RejectUnknownKeys();
  }
  if (const toml::table* train = reader.Table("train")) ReadTrain(*train, config);
  reader.RejectUnknownKeys();

  for (size_t i = 0; i < config.agents.size(); ++i) {
    if (!config.agent_sets_lambda[i]) config.agents[i].lambda = config.default_lambda;
  }
  config.env.num_agents = static_cast<int>(config.agents.size());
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
  if (config.explore.sigma_end > config.explore.sigma_start) {
    throw ConfigError(fmt::format("'explore.sigma_end' = {} exceeds 'explore.sigma_start' = {}: sigma decays",
                                  config.explore.sigma_end, config.explore.sigma_start));
  }
  return config;
}

}  // namespace

const char* MatmulChoiceName(MatmulChoice choice) {
  switch (choice) {
    case MatmulChoice::kAuto: return "auto";
    case MatmulChoice::kBlocked: return "blocked";
    case MatmulChoice::kEigen: return "eigen";
  }
  return "auto";
}

bool ParseMatmulChoice(const std::string& name, MatmulChoice* choice) {
  for (MatmulChoice c : {MatmulChoice::kAuto, MatmulChoice::kBlocked, MatmulChoice::kEigen}) {
    if (name == MatmulChoiceName(c)) {
      *choice = c;
      return true;
    }
  }
  return false;
}

nn::MatmulKernel ResolveMatmulKernel(const TrainConfig& train) {
  switch (train.matmul) {
    case MatmulChoice::kBlocked: return nn::MatmulKernel::kBlocked;
    case MatmulChoice::kEigen: return nn::MatmulKernel::kEigen;
    case MatmulChoice::kAuto: break;
  }
  return nn::BlockedMatmulAvailable() && train.threads == 1 ? nn::MatmulKernel::kBlocked : nn::MatmulKernel::kEigen;
}

namespace {

std::string TomlString(const std::string& value) {
  std::string quoted = "\"";
  for (char c : value) {
    if (c == '"' || c == '\\') quoted += '\\';
    quoted += c;
  }
  return quoted + "\"";
}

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

int EditDistance(const std::string& a, const std::string& b) {
  std::vector<int> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = static_cast<int>(j);
  for (size_t i = 1; i <= a.size(); ++i) {
    int diagonal = row[0];
    row[0] = static_cast<int>(i);
    for (size_t j = 1; j <= b.size(); ++j) {
      const int above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

std::optional<ConfigOverride> ParseOverride(const std::string& text, std::string* error) {
  const size_t equals = text.find('=');
  if (equals == std::string::npos || equals == 0) {
    *error = fmt::format("--set '{}': expected key=value, e.g. --set train.iterations=100", text);
    return std::nullopt;
  }
  return ConfigOverride{text.substr(0, equals), text.substr(equals + 1)};
}

ConfigResult ParseRunConfig(const std::string& toml_text, const std::string& source,
                            const std::vector<ConfigOverride>& overrides) {
  ConfigResult result;
  try {
    toml::table root = toml::parse(toml_text, source);
    for (const ConfigOverride& override : overrides) ApplyOverride(root, override);
    result.config = ReadRunConfig(root);
  } catch (const toml::parse_error& error) {
    result.error = fmt::format("{}: line {}, column {}: {}", source, error.source().begin.line,
                               error.source().begin.column, error.description());
  } catch (const ConfigError& error) {
    result.error = fmt::format("{}: {}", source, error.what());
  }
  return result;
}

bool ConfigNamesKey(const std::string& toml_text, const std::string& dotted_key) {
  try {
    const toml::table root = toml::parse(toml_text);
    return root.at_path(dotted_key).node() != nullptr;
  } catch (const toml::parse_error&) {
    return false;
  }
}

ConfigResult LoadRunConfig(const std::string& path, const std::vector<ConfigOverride>& overrides) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return {std::nullopt, fmt::format("{}: cannot open config file", path)};
  std::stringstream text;
  text << file.rdbuf();
  if (file.bad()) return {std::nullopt, fmt::format("{}: cannot read config file", path)};
  return ParseRunConfig(text.str(), path, overrides);
}

namespace {

// A TOML float in its shortest round-trip form ("0.6", not "0.59999999999999998").
std::string TomlReal(double value) {
  std::string text = fmt::format("{}", value);
  if (text.find_first_of(".eEn") == std::string::npos) text += ".0";  // n: inf, nan
  return text;
}

std::string TomlReals(const std::vector<double>& values) {
  std::string text = "[";
  for (size_t k = 0; k < values.size(); ++k) text += (k ? ", " : "") + TomlReal(values[k]);
  return text + "]";
}

}  // namespace

std::string RunConfigToToml(const RunConfig& config) {
  const EnvConfig& env = config.env;
  const MaddpgConfig& algo = config.algo;
  const ExplorationConfig& explore = config.explore;
  const TrainConfig& train = config.train;
  std::string out;
  auto line = [&out](const std::string& key, const std::string& value) { out += key + " = " + value + "\n"; };
  line("name", TomlString(config.name));
  line("seed", std::to_string(config.seed));
  out += "\n[env]\n";
  line("width", std::to_string(env.width));
  line("height", std::to_string(env.height));
  line("start", fmt::format("[{}, {}]", env.start.x, env.start.y));
  line("start_heading", std::to_string(env.start_heading));
  line("max_steps", std::to_string(env.max_steps));
  line("observation", TomlString(ObservationModeName(env.observation)));
  line("reward", TomlString(RewardKindName(env.reward)));
  for (size_t i = 0; i < config.agents.size(); ++i) {
    out += "\n[[agents]]\n";
    line("prior", TomlReals(config.agents[i].prior));
    if (config.agent_sets_lambda.size() > i && config.agent_sets_lambda[i]) {
      line("lambda", TomlReal(config.agents[i].lambda));
    }
  }
  out += "\n[algo]\n";
  line("gamma", TomlReal(algo.gamma));
  line("tau", TomlReal(algo.tau));
  line("lambda", TomlReal(config.default_lambda));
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
  line("checkpoint_interval", std::to_string(train.checkpoint_interval));
  line("threads", std::to_string(train.threads));
  line("agent_threads", std::to_string(algo.agent_threads));
  line("batch_threads", std::to_string(algo.batch_threads));
  line("matmul", TomlString(MatmulChoiceName(train.matmul)));
  return out;
}

}  // namespace imbue
