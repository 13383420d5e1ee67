#include "python_env.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "imbue/algo/regularizer.h"
#include "imbue/io/table_reader.h"

namespace imbue::python {
namespace {

using namespace pybind11::literals;

// The definition an AttachPythonEnv scope offers to the "python" kind's reader.
thread_local std::shared_ptr<const PythonEnvDefinition> attached_definition;

// value as a T, or an error that names what it is and what it should be:
// pybind11's own ("Unable to cast Python instance to C++ type") names
// neither (issue 33, class 12).
template <class T>
T CastNamed(const py::handle value, const std::string& what, const char* expected) {
  try {
    return value.cast<T>();
  } catch (const py::cast_error&) {
    throw std::invalid_argument(fmt::format("{} is {} ({}), not {}", what, py::repr(value).cast<std::string>(),
                                            py::str(py::type::handle_of(value).attr("__name__")).cast<std::string>(),
                                            expected));
  }
}

// part of what reset or step returned, as the dict the parallel API promises.
py::dict DictNamed(const py::handle part, const std::string& what) {
  if (!py::isinstance<py::dict>(part)) {
    throw std::invalid_argument(fmt::format("{} is a {}, not a dict keyed by agent", what,
                                            py::str(py::type::handle_of(part).attr("__name__")).cast<std::string>()));
  }
  return py::reinterpret_borrow<py::dict>(part);
}

int SpaceSize(const py::object& space, const std::string& what) {
  if (!py::hasattr(space, "shape")) throw std::invalid_argument(what + " has no shape");
  const py::tuple shape = py::tuple(space.attr("shape"));
  long long size = 1;
  for (const py::handle dim : shape) size *= CastNamed<long long>(dim, what + ".shape's entry", "an integer");
  if (size < 1 || size > (1 << 20)) throw std::invalid_argument(fmt::format("{} holds {} floats", what, size));
  return static_cast<int>(size);
}

// A finished episode's agents: leave it to the next reset.
class PythonEnv final : public MultiAgentEnv {
 public:
  PythonEnv(const PythonEnvSpec& spec, py::object env)
      : spec_(spec),
        env_(std::move(env)),
        observations_(static_cast<size_t>(spec.spec.total_observation_size()), 0.0f),
        rewards_(spec.agents.size(), 0.0f),
        terminated_(spec.agents.size(), 0) {
    for (size_t i = 0; i < spec_.agents.size(); ++i) agent_keys_.append(py::str(spec_.agents[i]));
    Reset(0);
  }

  // Trainers are destroyed on threads without the GIL: the references are
  // dropped with it held, leaving the members empty for their destructors.
  ~PythonEnv() override {
    py::gil_scoped_acquire gil;
    env_.release().dec_ref();
    agent_keys_.release().dec_ref();
  }

  const EnvSpec& spec() const override { return spec_.spec; }

  void Reset(uint64_t seed) override {
    py::gil_scoped_acquire gil;
    Begin(env_.attr("reset")("seed"_a = seed));
  }

  void ResetNext() override {
    py::gil_scoped_acquire gil;
    Begin(env_.attr("reset")("seed"_a = py::none()));
  }

  void Step(std::span<const int> actions) override {
    const size_t n = spec_.agents.size();
    if (actions.size() != n) {
      throw std::invalid_argument(fmt::format("{}: Step takes one action per agent ({}), got {}", spec_.name, n,
                                              actions.size()));
    }
    if (done()) throw std::logic_error(fmt::format("{}: Step after the episode ended; call ResetNext", spec_.name));
    py::gil_scoped_acquire gil;
    // Actions for the live agents only, as the parallel API wants.
    py::dict action_dict;
    for (size_t i = 0; i < n; ++i) {
      if (!terminated_[i]) action_dict[agent_keys_[i]] = py::int_(actions[i]);
    }
    const py::object result = env_.attr("step")(action_dict);
    if (!py::isinstance<py::tuple>(result) && !py::isinstance<py::list>(result)) {
      throw std::invalid_argument(fmt::format("{}.step returned a {}; the parallel API returns five dicts "
                                              "(observations, rewards, terminations, truncations, infos)",
                                              spec_.name,
                                              py::str(py::type::handle_of(result).attr("__name__")).cast<std::string>()));
    }
    const py::tuple parts = py::tuple(result);
    if (parts.size() != 5) {
      throw std::invalid_argument(fmt::format("{}.step returned {} values; the parallel API returns five dicts "
                                              "(observations, rewards, terminations, truncations, infos)",
                                              spec_.name, parts.size()));
    }
    ReadObservations(DictNamed(parts[0], spec_.name + ".step's observations"), /*require_all=*/false);
    const py::dict rewards = DictNamed(parts[1], spec_.name + ".step's rewards");
    const py::dict terminations = DictNamed(parts[2], spec_.name + ".step's terminations");
    const py::dict truncations = DictNamed(parts[3], spec_.name + ".step's truncations");
    bool any_truncated = false;
    for (size_t i = 0; i < n; ++i) {
      if (terminated_[i]) {
        rewards_[i] = 0.0f;
        continue;
      }
      const py::handle key = agent_keys_[i];
      rewards_[i] = rewards.contains(key)
                        ? CastNamed<float>(rewards[key], fmt::format("{}.step's reward for agent \"{}\"", spec_.name,
                                                                     spec_.agents[i]),
                                           "a number")
                        : 0.0f;
      // A NaN, an infinity or a value past float32's range (1e39 rounds to
      // infinity) is the environment's fault: named here, not reported later
      // as the learner diverging with advice to lower its learning rates.
      if (!std::isfinite(rewards_[i])) {
        throw std::invalid_argument(fmt::format(
            "{}.step gave agent \"{}\" the reward {}, which is not a finite float32 (rewards must be finite and "
            "within +-3.4e38)",
            spec_.name, spec_.agents[i], py::str(rewards[key]).cast<std::string>()));
      }
      if (terminations.contains(key) && py::bool_(terminations[key])) terminated_[i] = 1;
      if (truncations.contains(key) && py::bool_(truncations[key]) && !terminated_[i]) any_truncated = true;
    }
    ++step_count_;
    // The episode is over when the env says so (every agent gone) or at
    // max_steps, the horizon the learner bootstraps at.
    const bool env_emptied = py::len(env_.attr("agents")) == 0;
    truncated_ = any_truncated || step_count_ >= spec_.spec.max_steps || (env_emptied && !all_terminated());
  }

  std::span<const float> observations() const override { return observations_; }
  std::span<const float> rewards() const override { return rewards_; }
  std::span<const uint8_t> terminated() const override { return terminated_; }
  bool truncated() const override { return truncated_; }
  int step_count() const override { return step_count_; }

  // A Python object's state cannot be captured: the checkpoint records where
  // the stream of episodes stood, and a resume starts a fresh episode seeded
  // from it (everything else of the run resumes exactly).
  void Save(ByteWriter& out) const override { out.Put<uint64_t>(episodes_begun_); }
  Status Load(ByteReader& in) override {
    const uint64_t episodes = in.Get<uint64_t>("python environment's episode count");
    IMBUE_RETURN_IF_ERROR(in.status());
    Reset(0x9E3779B97F4A7C15ull ^ episodes);
    episodes_begun_ = episodes;
    return OkStatus();
  }

 private:
  void Begin(const py::object& result) {
    if (!py::isinstance<py::tuple>(result) && !py::isinstance<py::list>(result)) {
      throw std::invalid_argument(fmt::format("{}.reset returned a {}; the parallel API returns (observations, infos)",
                                              spec_.name,
                                              py::str(py::type::handle_of(result).attr("__name__")).cast<std::string>()));
    }
    const py::tuple parts = py::tuple(result);
    if (parts.size() != 2) {
      throw std::invalid_argument(fmt::format("{}.reset returned {} values; the parallel API returns "
                                              "(observations, infos)",
                                              spec_.name, parts.size()));
    }
    std::fill(rewards_.begin(), rewards_.end(), 0.0f);
    std::fill(terminated_.begin(), terminated_.end(), 0);
    truncated_ = false;
    step_count_ = 0;
    ++episodes_begun_;
    ReadObservations(DictNamed(parts[0], spec_.name + ".reset's observations"), /*require_all=*/true);
  }

  void ReadObservations(const py::dict& observations, bool require_all) {
    for (size_t i = 0; i < spec_.agents.size(); ++i) {
      const py::handle key = agent_keys_[i];
      if (!observations.contains(key)) {
        if (require_all) {
          throw std::invalid_argument(fmt::format("{}.reset gave no observation for agent \"{}\"", spec_.name,
                                                  spec_.agents[i]));
        }
        continue;  // A departed agent keeps its last observation.
      }
      const auto values = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(observations[key]);
      if (!values) {
        throw std::invalid_argument(fmt::format("{}: agent \"{}\"'s observation is not an array of numbers",
                                                spec_.name, spec_.agents[i]));
      }
      const int size = spec_.spec.observation_sizes[i];
      if (values.size() != size) {
        throw std::invalid_argument(fmt::format("{}: agent \"{}\"'s observation has {} values, its observation "
                                                "space {}",
                                                spec_.name, spec_.agents[i], values.size(), size));
      }
      for (int k = 0; k < size; ++k) {
        if (!std::isfinite(values.data()[k])) {
          throw std::invalid_argument(fmt::format(
              "{}: agent \"{}\"'s observation[{}] is {}, not a finite float32 (observations must be finite and "
              "within +-3.4e38)",
              spec_.name, spec_.agents[i], k, values.data()[k]));
        }
      }
      std::memcpy(observations_.data() + spec_.spec.observation_offset(static_cast<int>(i)), values.data(),
                  sizeof(float) * static_cast<size_t>(size));
    }
  }

  PythonEnvSpec spec_;
  py::object env_;
  py::list agent_keys_;
  std::vector<float> observations_;
  std::vector<float> rewards_;
  std::vector<uint8_t> terminated_;
  bool truncated_ = false;
  int step_count_ = 0;
  uint64_t episodes_begun_ = 0;
};

}  // namespace

PythonEnvSpec InspectPythonEnv(const py::object& env, int max_steps, Horizon horizon) {
  PythonEnvSpec out;
  out.name = py::str(py::type::of(env).attr("__name__"));
  if (!py::hasattr(env, "possible_agents")) {
    throw std::invalid_argument(out.name + " has no possible_agents: imbue trains on PettingZoo-style parallel "
                                           "environments");
  }
  for (const py::handle agent : py::iter(env.attr("possible_agents"))) out.agents.push_back(py::str(agent));
  if (out.agents.empty()) throw std::invalid_argument(out.name + ".possible_agents is empty");
  EnvSpec& spec = out.spec;
  spec.num_agents = static_cast<int>(out.agents.size());
  for (size_t i = 0; i < out.agents.size(); ++i) {
    const py::object key = py::str(out.agents[i]);
    const py::object action_space = env.attr("action_space")(key);
    if (!py::hasattr(action_space, "n")) {
      throw std::invalid_argument(fmt::format("{}.action_space(\"{}\") has no n: imbue needs discrete actions",
                                              out.name, out.agents[i]));
    }
    const int n = CastNamed<int>(action_space.attr("n"), fmt::format("{}.action_space(\"{}\").n", out.name,
                                                                     out.agents[i]),
                                 "an integer");
    if (n < 2 || n > kMaxActions) {
      throw std::invalid_argument(fmt::format("{}.action_space(\"{}\").n is {}: imbue takes 2 to {} actions",
                                              out.name, out.agents[i], n, kMaxActions));
    }
    if (i > 0 && n != spec.num_actions) {
      throw std::invalid_argument(fmt::format("{}: agent \"{}\" has {} actions and agent \"{}\" {}: imbue needs one "
                                              "action set for every agent",
                                              out.name, out.agents[0], spec.num_actions, out.agents[i], n));
    }
    spec.num_actions = n;
    spec.observation_sizes.push_back(
        SpaceSize(env.attr("observation_space")(key), fmt::format("{}.observation_space(\"{}\")", out.name,
                                                                  out.agents[i])));
  }
  if (py::hasattr(env, "action_names")) {
    for (const py::handle name : py::iter(env.attr("action_names"))) spec.action_names.push_back(py::str(name));
    if (spec.action_names.size() != static_cast<size_t>(spec.num_actions)) {
      throw std::invalid_argument(fmt::format("{}.action_names has {} names for {} actions", out.name,
                                              spec.action_names.size(), spec.num_actions));
    }
  } else {
    for (int a = 0; a < spec.num_actions; ++a) spec.action_names.push_back(fmt::format("action{}", a));
  }
  if (max_steps <= 0) {
    for (const char* attribute : {"max_steps", "max_cycles"}) {
      if (py::hasattr(env, attribute)) {
        max_steps = CastNamed<int>(env.attr(attribute), fmt::format("{}.{}", out.name, attribute), "an integer");
        break;
      }
    }
  }
  if (max_steps <= 0 && horizon == Horizon::kFromRun) return out;  // spec.max_steps 0: the run's config says
  if (max_steps <= 0 || max_steps > 100000000) {
    throw std::invalid_argument(fmt::format("{}: the episode horizon is {}; pass max_steps= (1 to 100000000) or give "
                                            "the environment a max_steps attribute",
                                            out.name, max_steps));
  }
  spec.max_steps = max_steps;
  return out;
}

PythonEnvDefinition::PythonEnvDefinition(PythonEnvSpec spec, py::object factory)
    : spec_(std::move(spec)), factory_(new py::object(std::move(factory))) {}

PythonEnvDefinition::~PythonEnvDefinition() {
  // The last reference may go on a thread without the GIL (a trainer's).
  py::gil_scoped_acquire gil;
  delete factory_;
}

bool PythonEnvDefinition::attached() const { return !factory_->is_none(); }

std::shared_ptr<const PythonEnvDefinition> PythonEnvDefinition::WithHorizon(int max_steps) const {
  PythonEnvSpec spec = spec_;
  spec.spec.max_steps = max_steps;
  py::gil_scoped_acquire gil;
  return std::make_shared<PythonEnvDefinition>(std::move(spec), *factory_);
}

std::string PythonEnvDefinition::ToToml() const {
  std::string out;
  out += "name = " + TomlString(spec_.name) + "\n";
  std::string agents, sizes, actions;
  for (size_t i = 0; i < spec_.agents.size(); ++i) {
    agents += (i ? ", " : "") + TomlString(spec_.agents[i]);
    sizes += (i ? ", " : "") + std::to_string(spec_.spec.observation_sizes[i]);
  }
  for (size_t a = 0; a < spec_.spec.action_names.size(); ++a) actions += (a ? ", " : "") + TomlString(spec_.spec.action_names[a]);
  out += "agent_names = [" + agents + "]\n";
  out += "observation_sizes = [" + sizes + "]\n";
  out += "action_names = [" + actions + "]\n";
  out += "max_steps = " + std::to_string(spec_.spec.max_steps) + "\n";
  return out;
}

std::unique_ptr<MultiAgentEnv> PythonEnvDefinition::Make() const {
  py::gil_scoped_acquire gil;
  if (!attached()) {
    throw ImbueError(fmt::format("this run was trained on the Python environment {}: pass it (env=...) to "
                                 "imbue.evaluate or imbue.resume to run it",
                                         spec_.name));
  }
  py::object env = (*factory_)();
  const PythonEnvSpec made = InspectPythonEnv(env, spec_.spec.max_steps);
  if (made.agents != spec_.agents || made.spec.observation_sizes != spec_.spec.observation_sizes ||
      made.spec.num_actions != spec_.spec.num_actions) {
    throw std::invalid_argument(fmt::format("{}: a new copy of the environment has other agents, observation sizes "
                                            "or actions than the first",
                                            spec_.name));
  }
  return std::make_unique<PythonEnv>(spec_, std::move(env));
}

EnvKind PythonEnvKind() {
  EnvKind kind;
  kind.name = "python";
  kind.summary = "a Python environment following PettingZoo's parallel API (attached by imbue.train)";
  kind.read = [](TableReader& reader, int num_agents) -> std::shared_ptr<const EnvDefinition> {
    if (attached_definition && reader.Find("agent_names") == nullptr) {
      // imbue.train's own table: the environment given says what it is.
      const PythonEnvSpec& live = attached_definition->python_spec();
      if (live.spec.max_steps == 0) {
        throw ConfigError(fmt::format("env: {} gives no episode horizon and this config records none; pass "
                                      "max_steps= or give the environment a max_steps attribute",
                                      live.name));
      }
      if (static_cast<int>(live.agents.size()) != num_agents) {
        throw ConfigError(fmt::format("env: {} has {} agents ({}), the config {} [[agents]] tables", live.name,
                                      live.agents.size(), fmt::join(live.agents, ", "), num_agents));
      }
      return attached_definition;
    }
    PythonEnvSpec spec;
    spec.name = "PythonEnv";
    reader.String("name", &spec.name);
    if (const toml::node* node = reader.Find("agent_names")) spec.agents = reader.Strings("agent_names", *node, num_agents);
    std::vector<double> sizes;
    if (const toml::node* node = reader.Find("observation_sizes")) sizes = reader.Numbers("observation_sizes", *node, num_agents);
    if (const toml::node* node = reader.Find("action_names")) spec.spec.action_names = reader.Strings("action_names", *node, 0);
    reader.Int("max_steps", &spec.spec.max_steps, 1, 100000000);
    spec.spec.num_agents = num_agents;
    spec.spec.num_actions = static_cast<int>(spec.spec.action_names.size());
    for (double size : sizes) spec.spec.observation_sizes.push_back(static_cast<int>(size));
    if (spec.agents.empty() || sizes.empty() || spec.spec.action_names.empty() || spec.spec.max_steps == 0) {
      throw ConfigError("env: kind \"python\" needs agent_names, observation_sizes, action_names and max_steps "
                        "(imbue.train writes them)");
    }
    if (attached_definition) {
      const PythonEnvSpec& live = attached_definition->python_spec();
      if (live.agents != spec.agents || live.spec.observation_sizes != spec.spec.observation_sizes ||
          live.spec.action_names.size() != spec.spec.action_names.size()) {
        throw ConfigError(fmt::format("env: the run was trained on {} ({} agents, observation sizes and {} actions "
                                      "as its config.toml says), not on the {} given",
                                      spec.name, spec.agents.size(), spec.spec.action_names.size(), live.name));
      }
      // No horizon given: the run's. Another would resume a different training
      // (the learner bootstraps at it) and characterize other episodes than the run's.
      if (live.spec.max_steps == 0) return attached_definition->WithHorizon(spec.spec.max_steps);
      if (live.spec.max_steps != spec.spec.max_steps) {
        throw ConfigError(fmt::format("env.max_steps: the run was trained on {} with a horizon of {} steps, the "
                                      "environment given has {} (max_steps= or its max_steps attribute)",
                                      spec.name, spec.spec.max_steps, live.spec.max_steps));
      }
      return attached_definition;
    }
    py::gil_scoped_acquire gil;
    return std::make_shared<PythonEnvDefinition>(std::move(spec), py::none());
  };
  return kind;
}

AttachPythonEnv::AttachPythonEnv(std::shared_ptr<const PythonEnvDefinition> definition) {
  attached_definition = std::move(definition);
}

AttachPythonEnv::~AttachPythonEnv() { attached_definition.reset(); }

}  // namespace imbue::python
