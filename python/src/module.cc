// imbue's Python module (_imbue): environments as arrays, training with the
// GIL released, trained policies on batched numpy arrays, characterization.
// The Python package `imbue` (python/imbue/) wraps it in PettingZoo-style
// classes and plain functions; this file is its only C++.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <cstring>
#include <limits>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"
#include "imbue/env/env.h"
#include "imbue/env/registry.h"
#include "imbue/env/vector_env.h"
#include "imbue/core/rng.h"
#include "imbue/io/coding.h"
#include "imbue/io/table_reader.h"
#include "imbue/nn/matmul.h"
#include "imbue/train/run.h"
#include "python_env.h"

namespace imbue::python {
namespace {

using namespace pybind11::literals;

template <class T>
T Unwrap(StatusOr<T> result) {
  if (!result.ok()) throw ImbueError(result.message());
  return std::move(*result);
}

// A numpy array viewing `data` without a copy, kept alive by `owner`;
// read-only, since the buffer is the environment's.
template <class T>
py::array View(const T* data, std::vector<py::ssize_t> shape, py::handle owner) {
  py::array view(py::dtype::of<T>(), shape, data, owner);
  py::detail::array_proxy(view.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return view;
}

py::array BoolView(const uint8_t* data, std::vector<py::ssize_t> shape, py::handle owner) {
  py::array view(py::dtype("bool"), shape, {}, data, owner);
  py::detail::array_proxy(view.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return view;
}

py::dict SpecDict(const EnvSpec& spec) {
  return py::dict("num_agents"_a = spec.num_agents, "observation_sizes"_a = spec.observation_sizes,
                  "num_actions"_a = spec.num_actions, "action_names"_a = spec.action_names,
                  "max_steps"_a = spec.max_steps, "defines_success"_a = spec.defines_success);
}

// Actions as C ints, refusing arrays that are not of integers: a float
// action would otherwise be truncated without a word.
using IntArray = py::array_t<int, py::array::c_style | py::array::forcecast>;
// A seed argument: a Python integer (or anything with __index__) in
// [0, 2^64), named when it is not, where pybind11 would say only
// "incompatible function arguments" (issue 33, class 12).
uint64_t SeedArgument(const py::handle& seed) {
  const auto refuse = [&] {
    return py::value_error(fmt::format("seed: expected an integer 0 to 2**64 - 1, got {} ({})",
                                       py::repr(seed).cast<std::string>(),
                                       py::str(py::type::handle_of(seed).attr("__name__")).cast<std::string>()));
  };
  if (py::isinstance<py::bool_>(seed) || !py::hasattr(seed, "__index__")) throw refuse();
  const py::int_ value(seed.attr("__index__")());
  if (value < py::int_(0) || value >= py::int_(1).attr("__lshift__")(64)) throw refuse();
  return value.cast<uint64_t>();
}

IntArray IntActions(const py::handle& actions) {
  const py::array array = py::array::ensure(actions);
  if (!array) throw py::type_error("actions: expected an array of integers");
  const char kind = array.dtype().kind();
  if (kind != 'i' && kind != 'u') {
    throw py::type_error(fmt::format("actions: expected integers, got an array of dtype {}",
                                     std::string(py::str(array.dtype()))));
  }
  // Checked at 64 bits before the cast to C ints, which would wrap: 2**32 + 2
  // must be refused, not executed as action 2. (A uint64 above 2**63 reads
  // as negative here, and is refused as well.)
  using WideArray = py::array_t<int64_t, py::array::c_style | py::array::forcecast>;
  const WideArray wide = WideArray::ensure(array);
  const int64_t* values = wide.data();
  for (py::ssize_t k = 0; k < wide.size(); ++k) {
    if (values[k] < 0 || values[k] > std::numeric_limits<int>::max()) {
      throw py::value_error(fmt::format("actions[{}] = {}: not an action (actions are 0 to the number of actions - 1)",
                                        k, kind == 'u' ? std::to_string(static_cast<uint64_t>(values[k]))
                                                       : std::to_string(values[k])));
    }
  }
  return IntArray::ensure(array);
}

// One built-in environment, stepped from Python.
class Env {
 public:
  Env(std::shared_ptr<const EnvDefinition> definition)
      : definition_(std::move(definition)), env_(definition_->Make()), actions_(env_->spec().num_agents) {
    AnalysisContext context;
    context.priors.assign(env_->spec().num_agents,
                          std::vector<double>(env_->spec().num_actions, 1.0 / env_->spec().num_actions));
    analyzer_ = definition_->MakeAnalyzer(context);
  }

  const EnvSpec& spec() const { return env_->spec(); }
  void Reset(const py::handle& seed) {
    if (!seed.is_none()) {
      env_->Reset(SeedArgument(seed));
    } else {
      env_->ResetNext();
    }
  }
  void Step(const py::handle& given) {
    const IntArray actions = IntActions(given);
    if (env_->done()) throw std::logic_error("step: the episode has ended; call reset()");
    if (static_cast<size_t>(actions.size()) != actions_.size()) {
      throw py::value_error(fmt::format("step: expected {} actions (one per agent), got {}", actions_.size(),
                                        actions.size()));
    }
    std::memcpy(actions_.data(), actions.data(), sizeof(int) * actions_.size());
    env_->Step(actions_);
  }
  // Steps with the GIL released, for timing the environment from Python.
  void StepMany(const py::handle& given) {
    const IntArray actions = IntActions(given);
    const size_t n = actions_.size();
    if (actions.size() % static_cast<py::ssize_t>(n) != 0) throw py::value_error("step_many: actions per step");
    const int* data = actions.data();
    const size_t steps = static_cast<size_t>(actions.size()) / n;
    py::gil_scoped_release release;
    for (size_t s = 0; s < steps; ++s) {
      env_->Step(std::span<const int>(data + s * n, n));
      if (env_->done()) env_->ResetNext();
    }
  }
  const MultiAgentEnv& env() const { return *env_; }
  // The exact state as the kind's checkpoint section codes it (Save), and
  // back (Load: checked first, unchanged on a refused state). For tests that
  // place imbue and another implementation in the same state.
  py::bytes SaveState() const {
    ByteWriter out;
    env_->Save(out);
    return py::bytes(out.bytes());
  }
  void LoadState(const std::string& bytes) {
    auto load = [&bytes](MultiAgentEnv& target) {
      ByteReader in(bytes, 0, "load_state");
      Status status = target.Load(in);
      if (status.ok()) status = in.Finish();  // Nothing may be left over.
      if (!status.ok()) throw ImbueError(status.message());
    };
    load(*definition_->Make());  // A trial copy first: a refused state leaves this one as it was.
    load(*env_);
  }
  std::string Render() const { return analyzer_ ? analyzer_->Render(*env_) : std::string(); }
  std::string Toml() const {
    return "kind = " + TomlString(std::string(definition_->kind())) + "\n" + definition_->ToToml();
  }

 private:
  std::shared_ptr<const EnvDefinition> definition_;
  std::unique_ptr<MultiAgentEnv> env_;
  std::unique_ptr<EpisodeAnalyzer> analyzer_;
  std::vector<int> actions_;
};

std::shared_ptr<const EnvDefinition> ParseEnv(const std::string& toml_text, int num_agents) {
  return Unwrap(ParseEnvTable(toml_text, "make_env", num_agents));
}

py::dict ProgressDict(const IterationMetrics& m, const RunProgress& p) {
  return py::dict("iteration"_a = p.iteration, "iterations"_a = p.iterations, "env_steps"_a = m.env_steps,
                  "episodes_ended"_a = m.episodes_ended, "train_return"_a = m.train_return,
                  "test_return"_a = m.test_return ? py::cast(*m.test_return) : py::none(),
                  "last_test_return"_a = p.last_test_return, "rollout_seconds"_a = m.rollout_seconds,
                  "update_seconds"_a = m.update_seconds, "session_start_iteration"_a = p.session_start_iteration,
                  "last_check"_a = p.last_check.empty() ? py::none() : py::cast(p.last_check),
                  "stops_characterized"_a = p.stops_characterized);
}

py::dict OutcomeDict(const TrainOutcome& outcome) {
  return py::dict("stopped"_a = outcome.stopped, "characterized"_a = outcome.characterized,
                  "iteration"_a = outcome.iteration,
                  "resumed_from"_a = outcome.resumed_from, "already_complete"_a = outcome.already_complete,
                  "checkpoint_path"_a = outcome.checkpoint_path);
}

// Runs a training call with the GIL released. The progress callback runs
// with the GIL held; returning False (or raising) stops the run after the
// iteration, once it is checkpointed. An exception from the callback or from
// a Python environment is raised again here, as it was.
template <class Call>
py::dict RunTraining(py::object progress, Call call) {
  TrainOptions options;
  std::exception_ptr callback_error;
  if (!progress.is_none()) {
    options.on_iteration = [&](const IterationMetrics& m, const RunProgress& p) -> bool {
      py::gil_scoped_acquire gil;
      try {
        if (PyErr_CheckSignals() != 0) throw py::error_already_set();
        const py::object answer = progress(ProgressDict(m, p));
        return answer.is_none() || py::bool_(answer);
      } catch (...) {
        callback_error = std::current_exception();
        return false;
      }
    };
  } else {
    options.on_iteration = [&](const IterationMetrics&, const RunProgress&) -> bool {
      py::gil_scoped_acquire gil;
      if (PyErr_CheckSignals() != 0) {
        callback_error = std::make_exception_ptr(py::error_already_set());
        return false;
      }
      return true;
    };
  }
  std::exception_ptr failure;
  std::optional<StatusOr<TrainOutcome>> result;
  {
    py::gil_scoped_release release;
    try {
      result.emplace(call(options));
    } catch (...) {
      failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  if (callback_error) std::rethrow_exception(callback_error);
  return OutcomeDict(Unwrap(std::move(*result)));
}

std::vector<ConfigOverride> Overrides(const std::vector<std::string>& texts) {
  std::vector<ConfigOverride> out;
  for (const std::string& text : texts) out.push_back(Unwrap(ParseOverride(text)));
  return out;
}

std::shared_ptr<const PythonEnvDefinition> DefinitionFor(const py::object& env_factory, int max_steps,
                                                         Horizon horizon = Horizon::kRequired) {
  if (env_factory.is_none()) return nullptr;
  const py::object sample = env_factory();
  return std::make_shared<PythonEnvDefinition>(InspectPythonEnv(sample, max_steps, horizon), env_factory);
}

// A run's trained policies.
class Run {
 public:
  Run(LoadedRun loaded) : run_(std::move(loaded)) {}
  const RunConfig& config() const { return run_.config; }
  Maddpg& maddpg() { return *run_.maddpg; }

  // The policy's distributions mu_i(o) for a batch of observations
  // [batch, observation_size] -> [batch, num_actions].
  py::array_t<float> Probabilities(int agent, const py::array_t<float, py::array::c_style | py::array::forcecast>& x) {
    CheckAgent(agent);
    const int size = run_.maddpg->observation_size(agent);
    const bool single = x.ndim() == 1;
    if ((x.ndim() != 1 && x.ndim() != 2) || x.shape(x.ndim() - 1) != size) {
      throw py::value_error(fmt::format("agent {}: observations must be [batch, {}] (or [{}]), got shape {}", agent,
                                        size, size, ShapeText(x)));
    }
    const py::ssize_t batch = single ? 1 : x.shape(0);
    const int actions = run_.maddpg->num_actions();
    py::array_t<float> out(single ? std::vector<py::ssize_t>{actions} : std::vector<py::ssize_t>{batch, actions});
    if (batch == 0) return out;
    const float* input = x.data();
    float* output = out.mutable_data();
    {
      py::gil_scoped_release release;
      const nn::ScopedCompute compute(run_.maddpg->config().compute);
      // numpy's row-major [batch, size] is Eigen's column-major [size, batch].
      const Eigen::Map<const Eigen::MatrixXf> observations(input, size, batch);
      const nn::Mlp& actor = std::as_const(*run_.maddpg).agent(agent).actor;
      Eigen::MatrixXf y, a, b;
      if (nn::ActsInBf16()) {
        // As the agents act in training and evaluation (Maddpg::Act): one
        // observation at a time, from a bf16 copy of the weights, packed once.
        const std::lock_guard<std::mutex> lock(*bf16_mutex_);
        bf16_actors_.resize(run_.maddpg->num_agents());
        Eigen::MatrixXf column(size, 1);
        for (py::ssize_t k = 0; k < batch; ++k) {
          column = observations.col(k);
          actor.InferToAct(column, y, a, b, &bf16_actors_[agent]);
          std::memcpy(output + k * actions, y.data(), sizeof(float) * static_cast<size_t>(actions));
        }
      } else {
        actor.Infer(observations, y, a, b);
        std::memcpy(output, y.data(), sizeof(float) * static_cast<size_t>(y.size()));
      }
    }
    return out;
  }

  py::array_t<int> Act(int agent, const py::array_t<float, py::array::c_style | py::array::forcecast>& x) {
    const py::array_t<float> p = Probabilities(agent, x);
    const int actions = run_.maddpg->num_actions();
    const py::ssize_t batch = p.size() / actions;
    py::array_t<int> out(x.ndim() == 1 ? std::vector<py::ssize_t>{} : std::vector<py::ssize_t>{batch});
    const float* probabilities = p.data();
    int* chosen = out.mutable_data();
    for (py::ssize_t b = 0; b < batch; ++b) {
      // The first of equal maxima, as the evaluation's argmax policy.
      int best = 0;
      for (int a = 1; a < actions; ++a) {
        if (probabilities[b * actions + a] > probabilities[b * actions + best]) best = a;
      }
      chosen[b] = best;
    }
    return out;
  }

 private:
  void CheckAgent(int agent) const {
    if (agent < 0 || agent >= run_.maddpg->num_agents()) {
      throw py::index_error(fmt::format("agent {}: the run has agents 0 to {}", agent, run_.maddpg->num_agents() - 1));
    }
  }
  static std::string ShapeText(const py::array& x) {
    std::string text = "(";
    for (py::ssize_t d = 0; d < x.ndim(); ++d) text += (d ? ", " : "") + std::to_string(x.shape(d));
    return text + (x.ndim() == 1 ? ",)" : ")");
  }
  LoadedRun run_;
  // Per agent, the actor's weights for the bf16 "act" role; Python threads
  // may ask side by side.
  std::unique_ptr<std::mutex> bf16_mutex_ = std::make_unique<std::mutex>();
  std::vector<nn::Bf16Weights> bf16_actors_;
};

PolicyMode Policy(const std::string& name) {
  PolicyMode mode;
  if (!ParsePolicyMode(name, &mode)) {
    throw py::value_error(
        fmt::format("policy: expected \"argmax\", \"sample\", \"random\" or \"scripted\", got \"{}\"", name));
  }
  return mode;
}

// The characterization of a run (or of a baseline on a config) as JSON text,
// with the episodes' trajectories when asked.
py::tuple Evaluate(const std::string& run_dir, const std::string& config_path, int episodes, uint64_t seed,
                   const std::string& policy_name, bool trajectories, const py::object& env_factory, int max_steps) {
  if (episodes < 1 || episodes > 100000000) {
    throw py::value_error(fmt::format("episodes: expected 1 to 100000000, got {}", episodes));
  }
  const PolicyMode policy = Policy(policy_name);
  const std::shared_ptr<const PythonEnvDefinition> python_env = DefinitionFor(env_factory, max_steps, Horizon::kFromRun);
  std::optional<AttachPythonEnv> attach;
  if (python_env) attach.emplace(python_env);
  std::optional<LoadedRun> run;
  std::optional<RunConfig> config;
  if (!config_path.empty()) {
    config = Unwrap(LoadRunConfig(config_path));
  } else {
    run.emplace(Unwrap(LoadRunDirectory(run_dir)));
  }
  const RunConfig& used = config ? *config : run->config;
  EvaluationOptions options;
  options.episodes = episodes;
  options.seed = seed;
  options.policy = policy;
  options.gamma = used.algo.gamma;
  std::vector<std::string> episodes_json;
  if (trajectories) options.on_episode = [&](const nlohmann::json& t) { episodes_json.push_back(t.dump()); };
  StatusOr<Characterization> measured = Status::Error("not evaluated");
  {
    py::gil_scoped_release release;
    measured = EvaluateRun(used, run ? run->maddpg.get() : nullptr, options);
  }
  const Characterization result = Unwrap(std::move(measured));
  return py::make_tuple(ToJson(result).dump(), episodes_json);
}

// Steps a Python environment from C++ with random actions: the cost per step
// of the path imbue.train takes, for the benchmark.
double TimePythonEnvSteps(const py::object& env_factory, int max_steps, int64_t steps, uint64_t seed) {
  const std::shared_ptr<const PythonEnvDefinition> definition = DefinitionFor(env_factory, max_steps);
  std::unique_ptr<MultiAgentEnv> env = definition->Make();
  std::vector<int> actions(env->spec().num_agents);
  Rng rng(seed);
  py::gil_scoped_release release;
  const auto start = std::chrono::steady_clock::now();
  for (int64_t s = 0; s < steps; ++s) {
    for (int& a : actions) a = static_cast<int>(rng.UniformInt(env->spec().num_actions));
    env->Step(actions);
    if (env->done()) env->ResetNext();
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace
}  // namespace imbue::python

PYBIND11_MODULE(_imbue, m) {
  using namespace imbue;
  using namespace imbue::python;
  using namespace pybind11::literals;
  m.doc() = "imbue's C++ core: environments, training, trained policies and characterization";
  static py::exception<ImbueError> error(m, "Error", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const ImbueError& e) {
      PyErr_SetString(error.ptr(), e.what());
    }
  });
  if (FindEnvKind("python") == nullptr) {
    const Status registered = RegisterEnvKind(PythonEnvKind());
    if (!registered.ok()) throw ImbueError(registered.message());
  }

  m.def("env_kinds", &EnvKindNames, "The registered [env] kinds.");
  m.def(
      "env_kind_defaults",
      [](const std::string& name) {
        const EnvKind* kind = FindEnvKind(name);
        if (kind == nullptr) {
          throw py::value_error(fmt::format("no environment kind \"{}\" (imbue.env_kinds() lists them)", name));
        }
        return py::make_tuple(kind->default_agents, kind->new_env_toml);
      },
      "kind"_a, "(agents, [env] TOML lines) a new environment of the kind gets where its caller gives none.");
  m.def("vector_seeds", &VectorEnvSeeds, "seed"_a, "num_envs"_a,
        "The seeds VectorEnv.reset(seed) gives its copies, copy by copy.");
  m.def("parse_env", &ParseEnv, "toml"_a, "num_agents"_a);
  py::class_<EnvDefinition, std::shared_ptr<EnvDefinition>>(m, "EnvDefinition")
      .def_property_readonly("kind", [](const EnvDefinition& d) { return std::string(d.kind()); })
      .def_property_readonly("spec", [](const EnvDefinition& d) { return SpecDict(d.spec()); })
      .def("to_toml", &EnvDefinition::ToToml);

  py::class_<Env>(m, "Env", "One environment; its arrays view imbue's own buffers (no copy).")
      .def(py::init([](const std::string& toml, int num_agents) { return std::make_unique<Env>(ParseEnv(toml, num_agents)); }),
           "toml"_a, "num_agents"_a)
      .def_property_readonly("spec", [](const Env& e) { return SpecDict(e.spec()); })
      .def("reset", &Env::Reset, "seed"_a = py::none())
      .def("step", &Env::Step, "actions"_a)
      .def("step_many", &Env::StepMany, "actions"_a)
      .def_property_readonly("observations",
                             [](py::object self) {
                               const Env& e = self.cast<const Env&>();
                               const std::span<const float> obs = e.env().observations();
                               const EnvSpec& spec = e.spec();
                               const bool equal = std::all_of(spec.observation_sizes.begin(), spec.observation_sizes.end(),
                                                              [&](int s) { return s == spec.observation_sizes[0]; });
                               if (equal) return View(obs.data(), {spec.num_agents, spec.observation_sizes[0]}, self);
                               return View(obs.data(), {static_cast<py::ssize_t>(obs.size())}, self);
                             })
      .def_property_readonly("rewards",
                             [](py::object self) {
                               const std::span<const float> r = self.cast<const Env&>().env().rewards();
                               return View(r.data(), {static_cast<py::ssize_t>(r.size())}, self);
                             })
      .def_property_readonly("terminated",
                             [](py::object self) {
                               const std::span<const uint8_t> t = self.cast<const Env&>().env().terminated();
                               return BoolView(t.data(), {static_cast<py::ssize_t>(t.size())}, self);
                             })
      .def_property_readonly("succeeded",
                             [](py::object self) {
                               const std::span<const uint8_t> t = self.cast<const Env&>().env().succeeded();
                               return BoolView(t.data(), {static_cast<py::ssize_t>(t.size())}, self);
                             })
      .def_property_readonly("truncated", [](const Env& e) { return e.env().truncated(); })
      .def_property_readonly("done", [](const Env& e) { return e.env().done(); })
      .def_property_readonly("step_count", [](const Env& e) { return e.env().step_count(); })
      .def("render", &Env::Render)
      .def("save_state", &Env::SaveState, "The exact state, coded as in a checkpoint (bytes).")
      .def("load_state", &Env::LoadState, "state"_a, "Restores a state save_state gave (checked first).")
      .def("to_toml", &Env::Toml);

  py::class_<VectorEnv>(m, "VectorEnv", "Copies of one environment stepped by one call, auto-reset.")
      .def(py::init([](const std::string& toml, int num_agents, int num_envs) {
             if (num_envs < 1 || num_envs > (1 << 20)) {
               throw py::value_error(fmt::format("num_envs: expected 1 to {}, got {}", 1 << 20, num_envs));
             }
             return std::make_unique<VectorEnv>(*ParseEnv(toml, num_agents), num_envs);
           }),
           "toml"_a, "num_agents"_a, "num_envs"_a)
      .def_property_readonly("spec", [](const VectorEnv& e) { return SpecDict(e.spec()); })
      .def_property_readonly("num_envs", &VectorEnv::num_envs)
      .def("reset", [](VectorEnv& e, const py::handle& seed) { e.Reset(SeedArgument(seed)); }, "seed"_a)
      .def(
          "step",
          [](VectorEnv& e, const py::handle& given) {
            const IntArray actions = IntActions(given);
            const size_t expected = static_cast<size_t>(e.num_envs()) * e.spec().num_agents;
            if (static_cast<size_t>(actions.size()) != expected) {
              throw py::value_error(fmt::format("step: expected {} actions ({} copies x {} agents), got {}", expected,
                                                e.num_envs(), e.spec().num_agents, actions.size()));
            }
            const std::span<const int> span(actions.data(), expected);
            py::gil_scoped_release release;
            e.Step(span);
          },
          "actions"_a)
      .def_property_readonly("observations",
                             [](py::object self) {
                               const VectorEnv& e = self.cast<const VectorEnv&>();
                               const int size = e.spec().total_observation_size();
                               return View(e.observations().data(), {e.num_envs(), size}, self);
                             })
      .def_property_readonly("final_observations",
                             [](py::object self) {
                               const VectorEnv& e = self.cast<const VectorEnv&>();
                               const int size = e.spec().total_observation_size();
                               return View(e.final_observations().data(), {e.num_envs(), size}, self);
                             })
      .def_property_readonly("rewards",
                             [](py::object self) {
                               const VectorEnv& e = self.cast<const VectorEnv&>();
                               return View(e.rewards().data(), {e.num_envs(), e.spec().num_agents}, self);
                             })
      .def_property_readonly("terminated",
                             [](py::object self) {
                               const VectorEnv& e = self.cast<const VectorEnv&>();
                               return BoolView(e.terminated().data(), {e.num_envs(), e.spec().num_agents}, self);
                             })
      .def_property_readonly("truncated",
                             [](py::object self) {
                               const VectorEnv& e = self.cast<const VectorEnv&>();
                               return BoolView(e.truncated().data(), {e.num_envs()}, self);
                             })
      .def_property_readonly("done", [](py::object self) {
        const VectorEnv& e = self.cast<const VectorEnv&>();
        return BoolView(e.done().data(), {e.num_envs()}, self);
      });

  m.def(
      "train",
      [](const std::string& config_toml, const std::string& source, const std::vector<std::string>& overrides,
         const std::string& out, bool overwrite, py::object progress, py::object env_factory, int max_steps) {
        const std::shared_ptr<const PythonEnvDefinition> python_env = DefinitionFor(env_factory, max_steps);
        RunConfig config;
        std::string run_dir = out;
        {
          std::optional<AttachPythonEnv> attach;
          if (python_env) attach.emplace(python_env);
          config = Unwrap(ParseRunConfig(config_toml, source, Overrides(overrides)));
        }
        if (run_dir.empty()) run_dir = fmt::format("runs/{}-seed{}", config.name, config.seed);
        py::dict outcome = RunTraining(progress, [&](const TrainOptions& base) {
          TrainOptions options = base;
          options.overwrite = overwrite;
          return TrainToDirectory(config, run_dir, options);
        });
        outcome["run_dir"] = run_dir;
        return outcome;
      },
      "config_toml"_a, "source"_a, "overrides"_a, "out"_a, "overwrite"_a, "progress"_a, "env_factory"_a,
      "max_steps"_a);
  m.def(
      "resume",
      [](const std::string& run_dir, py::object progress, py::object env_factory, int max_steps) {
        const std::shared_ptr<const PythonEnvDefinition> python_env =
            DefinitionFor(env_factory, max_steps, Horizon::kFromRun);
        // The config is read again inside the resume, on the training
        // thread: the scope holds across it.
        py::dict outcome = RunTraining(progress, [&](const TrainOptions& options) {
          std::optional<AttachPythonEnv> attach;
          if (python_env) attach.emplace(python_env);
          return ResumeRunDirectory(run_dir, options);
        });
        outcome["run_dir"] = run_dir;
        return outcome;
      },
      "run_dir"_a, "progress"_a, "env_factory"_a, "max_steps"_a);
  m.def("parse_config",
        [](const std::string& config_toml, const std::string& source, const std::vector<std::string>& overrides) {
          return RunConfigToToml(Unwrap(ParseRunConfig(config_toml, source, Overrides(overrides))));
        });

  py::class_<Run>(m, "Run", "A trained run's policies.")
      .def(py::init([](const std::string& run_dir) { return std::make_unique<Run>(Unwrap(LoadRunDirectory(run_dir))); }),
           "run_dir"_a)
      .def_property_readonly("num_agents", [](Run& r) { return r.maddpg().num_agents(); })
      .def_property_readonly("spec", [](Run& r) { return SpecDict(r.config().env_spec()); })
      .def_property_readonly("env_kind", [](Run& r) { return std::string(r.config().env->kind()); })
      .def_property_readonly("config_toml", [](Run& r) { return RunConfigToToml(r.config()); })
      .def_property_readonly("priors",
                             [](Run& r) {
                               std::vector<std::vector<double>> priors;
                               for (const AgentSpec& a : r.config().agents) priors.push_back(a.prior);
                               return priors;
                             })
      .def("probabilities", &Run::Probabilities, "agent"_a, "observations"_a)
      .def("act", &Run::Act, "agent"_a, "observations"_a);

  m.def("evaluate", &Evaluate, "run_dir"_a, "config_path"_a, "episodes"_a, "seed"_a, "policy"_a, "trajectories"_a,
        "env_factory"_a, "max_steps"_a);
  m.def("time_python_env_steps", &TimePythonEnvSteps, "env_factory"_a, "max_steps"_a, "steps"_a, "seed"_a);
}
