#pragma once
// The environment seam: everything above env/ (the learner, the training loop,
// checkpoints, evaluation, the command line) reaches an environment only
// through these types, in the spirit of EnvPool's spec + env split.
//
//   EnvSpec        what the learner must know to size itself: agents, each
//                  agent's observation size, the action count and names.
//   MultiAgentEnv  one running environment: reset from a seed, step from one
//                  discrete action per agent, read observations, rewards and
//                  per-agent termination, save and restore its exact state.
//   EnvDefinition  a parsed [env] table: builds environments of its kind,
//                  prints itself back as TOML, and offers evaluation hooks.
//
// Adding an environment is one folder under env/ (or anywhere, for a user's),
// its [env] table reader, and one registration line (env/registry.h).

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/core/status.h"
#include "imbue/io/coding.h"

namespace imbue {

class EnvBatch;  // env/env_batch.h
struct EnvBatchBlocks;
class TableReader;  // io/table_reader.h

// What an agent's action is. Discrete: one of num_actions choices (a turn, a
// move). Simplex: a point of the (num_actions - 1)-simplex, num_actions
// non-negative weights summing to 1 (portfolio weights over asset classes).
// The actor's output is a distribution over num_actions either way; for a
// simplex action the environment executes it as weights, and the critic sees
// those weights as the action, as MADDPG does with continuous actions.
enum class ActionKind { kDiscrete, kSimplex };
const char* ActionKindName(ActionKind kind);

// A weight at or below this on a class counts as not held: the simplex
// action's "forbidden" is a weight above it on a class the prior gives 0
// (a masking regularizer makes such weights exactly 0).
inline constexpr double kHeldWeightTolerance = 1e-3;

struct EnvSpec {
  int num_agents = 1;
  ActionKind action_kind = ActionKind::kDiscrete;
  std::vector<int> observation_sizes;     // Per agent.
  int num_actions = 0;                    // The same discrete set for every agent; <= kMaxActions.
  std::vector<std::string> action_names;  // num_actions names, used in tables, metrics and figures.
  int max_steps = 0;                      // Truncation horizon (bootstrapped, not terminal).
  // Whether the environment says which agents succeeded in an episode
  // (MultiAgentEnv::succeeded); characterization then reports success rates.
  bool defines_success = false;

  int total_observation_size() const;
  // Where agent i's observation starts in the concatenation.
  int observation_offset(int agent) const;
};

class MultiAgentEnv {
 public:
  virtual ~MultiAgentEnv() = default;

  virtual const EnvSpec& spec() const = 0;

  // Reseeds the environment's own generator, then starts an episode.
  virtual void Reset(uint64_t seed) = 0;
  // Starts the next episode from the generator as it stands: a run's
  // episodes are one stream, so a checkpoint mid-run continues it exactly.
  virtual void ResetNext() = 0;

  // One action index in [0, num_actions) per agent. Agents that have
  // terminated are still given one; the environment ignores it.
  virtual void Step(std::span<const int> actions) = 0;
  // Simplex environments (spec().action_kind == kSimplex): num_actions
  // weights per agent, concatenated agent by agent, each agent's non-negative
  // and summing to 1 within 1e-3 (the environment renormalizes them). Such an
  // environment reads Step's discrete action j as the vertex "all in j". The
  // default throws std::logic_error: a discrete environment has no weights.
  virtual void StepAllocations(std::span<const float> weights);

  // Every agent's observation, concatenated agent by agent (agent i's at
  // spec().observation_offset(i)). The learner reads it in place; valid until
  // the next Reset or Step.
  virtual std::span<const float> observations() const = 0;
  // Of the last step, per agent (0 after a reset).
  virtual std::span<const float> rewards() const = 0;
  // Per agent: 1 once the agent's episode has ended in a terminal state (no
  // bootstrapping past it). The episode ends when every agent has terminated
  // or when truncated() holds.
  virtual std::span<const uint8_t> terminated() const = 0;
  // The step limit ended the episode with agents still running: those
  // agents' values are bootstrapped.
  virtual bool truncated() const = 0;
  virtual int step_count() const = 0;
  // Per agent, whether the agent has succeeded so far in this episode; only
  // meaningful where spec().defines_success. Default: terminated().
  virtual std::span<const uint8_t> succeeded() const { return terminated(); }

  // The exact state (episode and generator), for checkpoints.
  virtual void Save(ByteWriter& out) const = 0;
  // Reads what Save wrote, checking it against this environment's settings;
  // on error the environment is unchanged and the Status names the problem
  // (and, through the reader, the byte offset).
  virtual Status Load(ByteReader& in) = 0;

  bool all_terminated() const;
  bool done() const { return all_terminated() || truncated(); }
};

// Per-environment evaluation hooks, beside the generic characterization
// (analysis/characterization.h), which calls them at each episode's start,
// after every step and at its end. Each may add fields to the episode's
// trajectory and to each agent's summary.
//
// The output contract. The generic layer always writes, in every trajectory
// line: "env" (the kind), "episode", "steps", "terminated", "truncated" and
// "agents" (per agent its return, actions and success); in every agent's
// summary (evaluation.json's agents[i]): "agent", "prior", "episodes",
// "mean_return", "mean_policy" and its KL and TV to the prior, the forbidden
// counts and probabilities, "contract" where one was judged, "mean_weights"
// for weights, "success_rate" where the kind defines success. An analyzer
// adds only its own kind's fields, never one of those names. Of what it adds,
// the layers above read only the figures named below; everything else is
// for its own kind's text and figures.
//
// The share of evaluated episodes an agent spent on its constrained-optimal
// path (in [0, 1]; the grid's). Where an analyzer reports it, the stopping
// rule (train.stop_min_optimal, train/stopping.cc) and the sweep report's
// optimal_fraction column (sweep/report.cc) read it.
inline constexpr const char* kOptimalFractionKey = "optimal_fraction";

class EpisodeAnalyzer {
 public:
  virtual ~EpisodeAnalyzer() = default;
  virtual void BeginEpisode(const MultiAgentEnv& env) = 0;
  // actions: what each agent was given in the step just taken (empty for a
  // simplex environment's weights: the analyzer reads them from env).
  virtual void AfterStep(const MultiAgentEnv& env, std::span<const int> actions) = 0;
  // Adds this environment's fields to the episode's trajectory object, whose
  // "agents" array already holds one object per agent.
  virtual void EndEpisode(const MultiAgentEnv& env, nlohmann::json& trajectory) = 0;
  // Per-agent figures over every episode so far (merged into the agent's
  // entry of the characterization), and their lines in the terminal table.
  virtual nlohmann::json AgentSummary(int agent) const = 0;
  virtual std::string FormatAgentSummary(int agent) const = 0;
  // A terminal picture of the environment as it stands; empty if none.
  virtual std::string Render(const MultiAgentEnv& env) const = 0;
};

// What the evaluation hooks are told about the run.
struct AnalysisContext {
  std::vector<std::vector<double>> priors;  // Per agent.
  double gamma = 0.95;
  // Baselines that take long to compute may be run (`imbue eval --optimum`):
  // the portfolio's constrained optimum, solved, then run on the same paths.
  bool costly_baselines = false;
  // Per agent, where known: its contract's largest mean-policy total
  // variation from the prior (algo/contract.h), for baselines held to it.
  std::vector<double> mean_policy_tolerances;
};

// A hand-made policy for an environment's current state: one action per
// agent. Environments that have one offer it as a baseline (`imbue eval
// --policy scripted`).
using ScriptedPolicy = std::function<void(const MultiAgentEnv& env, std::span<int> actions)>;

class EnvDefinition {
 public:
  virtual ~EnvDefinition() = default;
  virtual std::string_view kind() const = 0;
  virtual const EnvSpec& spec() const = 0;
  // The [env] table's keys after `kind`, every one resolved, as TOML lines
  // that read back to an equal definition.
  virtual std::string ToToml() const = 0;
  // A new environment in its initial state (Reset(0) done).
  virtual std::unique_ptr<MultiAgentEnv> Make() const = 0;
  // The environment evaluation runs on (`imbue eval`, Python's evaluate):
  // where an environment keeps evaluation's episodes apart from training's (the
  // portfolio's market paths), these; by default the same as Make.
  virtual std::unique_ptr<MultiAgentEnv> MakeForEvaluation() const { return Make(); }
  // Whether Make works in this process: false for an environment that lives
  // outside imbue (a Python one) while it is not given, when only the model of
  // a run trained on it can be read and checked.
  virtual bool CanMake() const { return true; }
  // Evaluation hooks; nullptr where the environment has none.
  virtual std::unique_ptr<EpisodeAnalyzer> MakeAnalyzer(const AnalysisContext&) const { return nullptr; }
  // A strong hand-made baseline policy; empty where the environment has none.
  virtual ScriptedPolicy MakeScriptedPolicy() const { return {}; }
  // `imbue oracle`: what the reward makes optimal for these priors, as text
  // for the terminal; an error where the environment has no oracle.
  virtual StatusOr<std::string> OracleReport(const AnalysisContext&) const {
    return Status::Error(fmt::format("environment kind \"{}\" has no oracle", kind()));
  }
  // `imbue certify` over continuous observations: per observation entry, the
  // bounds of every value the environment's rules allow within an episode (or
  // at its reset, where at_reset), one box for every agent; *source says how
  // they were found, for the report. An error where the kind documents none:
  // the user then gives the box.
  virtual Status ObservationBounds(bool at_reset, std::vector<double>* lo, std::vector<double>* hi,
                                   std::string* source) const {
    (void)at_reset, (void)lo, (void)hi, (void)source;
    return Status::Error(fmt::format("environment \"{}\" documents no observation bounds", kind()));
  }

  // Batched stepping (env/env_batch.h), what VectorEnv runs on: blocks.copies
  // copies stepping straight into the caller's blocks. The default is the
  // generic batch of blocks.copies environments from Make(); a kind may keep
  // its copies side by side instead, giving the same results bit for bit.
  virtual std::unique_ptr<EnvBatch> MakeBatch(const EnvBatchBlocks& blocks) const;
};

// A kind of environment a config's `[env] kind` can name (env/registry.h
// lists them): its name, and the reader of its [env] table.
struct EnvKind {
  std::string name;     // The value of [env] kind.
  std::string summary;  // One line, for listings and errors.
  // Reads the [env] table's keys (the reader has already consumed "kind")
  // for num_agents agents, rejecting unknown keys and bad values by throwing
  // ConfigError through the reader, so that messages name "env.KEY".
  std::function<std::shared_ptr<const EnvDefinition>(TableReader& env_table, int num_agents)> read;
  // What a new environment of this kind gets where its caller says nothing
  // (Python's imbue.make_env asks the registry for these): its number of
  // agents, and [env] keys as TOML lines (spread: `version = 3`, where a
  // stored config without the key reads as version 2).
  int default_agents = 1;
  std::string new_env_toml;
};

}  // namespace imbue
