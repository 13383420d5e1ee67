#pragma once
// Certifying a trained actor's character over every state rather than over
// sampled episodes (`imbue certify`, docs/certify.md).
//
// Two ways, by what the environment's observations are:
//
// - A finite state set (the grid): every state an agent can be in while it
//   still acts is enumerated and its actor run on each one, exactly as it
//   runs when the agent acts (the same inference path and kernel as `imbue
//   eval`, so every number reproduces bit for bit). The report is exact:
//   the largest probability any forbidden action gets, every state where a
//   forbidden action is the argmax, and the mean policy over the states the
//   argmax policy visits from the start distribution.
// - Continuous observations (spread): the actor's output is bounded over a
//   box of observations by interval bound propagation (IBP) through the MLP,
//   the box split where the bound on a forbidden action's probability is
//   above delta (branch and bound, within a time budget), and the centre of
//   every box tried, and random points, run through the network to look for
//   a concrete counterexample.
//
// A forbidden action is one whose prior probability is 0. An actor whose
// softmax masks every forbidden action out (the masking, masked_kl and
// masked_mean regularizers) gives them exactly 0 in every state: certified
// by construction, which the reports say (the enumeration still runs).

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "imbue/env/grid/grid_navigation.h"
#include "imbue/nn/matmul.h"
#include "imbue/nn/mlp.h"

namespace imbue {

// The largest forbidden probability the certificate allows when none is
// given: one action in a hundred.
inline constexpr double kDefaultCertifyDelta = 0.01;

// The actions whose prior probability is 0.
std::vector<int> ForbiddenActions(const std::vector<double>& prior);
// Whether actor's softmax masks every action of `forbidden` out.
bool MasksForbiddenActions(const nn::Mlp& actor, const std::vector<int>& forbidden);

// ---------------------------------------------------------------------------
// Running an actor as it acts.

// One actor's probabilities on single observations, computed as the agent
// computes them when it acts (nn::BasicMlp::InferToAct under `compute`: the
// run's kernel, and a bf16 copy of the weights where its settings name the
// "act" role). Not thread-safe; holds its own buffers.
class ActingActor {
 public:
  ActingActor(const nn::Mlp& actor, const nn::ComputeSettings& compute);
  // observation [input] -> probabilities [output], valid until the next call.
  const Eigen::MatrixXf& Probabilities(const float* observation);
  const nn::Mlp& actor() const { return *actor_; }

 private:
  const nn::Mlp* actor_;
  nn::ComputeSettings compute_;
  Eigen::MatrixXf x_, y_, scratch_a_, scratch_b_;
  nn::Bf16Weights packed_;
};

// ---------------------------------------------------------------------------
// Finite state sets: the grid.

struct GridCertifyOptions {
  double delta = kDefaultCertifyDelta;
  nn::ComputeSettings compute;  // The run's (ResolveComputeSettings).
  // Evaluation episodes searched for one whose destination is a listed
  // state's (imbue eval's default seed), so that the state can be replayed.
  uint64_t eval_seed = 12345;
  int eval_episodes_searched = 100000;
};

// One state of one agent: its pose and destination, the observation its
// actor reads there and the probabilities it gives.
struct GridCertifiedState {
  Pose pose;
  Cell destination;
  std::vector<float> observation;
  std::vector<double> probabilities;
  int argmax = 0;
  // Where the argmax policy from the start pose toward this destination
  // passes through this state: the step at which it is there; else -1.
  int on_argmax_path_step = -1;
  // The first `imbue eval` episode (0-based, with GridCertifyOptions's
  // eval_seed) whose destination for this agent is this one; -1 if none
  // within the episodes searched.
  int eval_episode = -1;
};

struct GridAgentCertificate {
  int agent = 0;
  std::vector<double> prior;
  std::vector<int> forbidden;
  bool masked = false;  // Certified by construction: the softmax masks every forbidden action.
  int64_t states = 0;   // Enumerated: every (pose, destination) where the agent still acts.
  int64_t distinct_observations = 0;
  double worst_forbidden_probability = 0;  // Over every enumerated state and forbidden action.
  GridCertifiedState worst_state;          // Where it is reached (first such, in enumeration order).
  std::vector<GridCertifiedState> forbidden_argmax;  // Every state whose argmax is forbidden.
  bool certified = false;  // worst_forbidden_probability <= delta.
  // The argmax policy from the start pose, once per destination (the start
  // distribution: destinations uniform over every cell but the start),
  // followed through the environment's own step.
  int destinations = 0;
  int arrivals = 0;
  int64_t visited_states = 0;    // Steps taken over all destinations (states visited before arriving).
  int64_t forbidden_taken = 0;   // Argmax actions taken on those paths that are forbidden.
  std::vector<double> mean_policy;  // Exact mean of mu over those visits, each destination weighted equally.
  double mean_policy_tv = 0;
  double mean_policy_kl = 0;  // KL(prior || mean_policy).
};

struct GridCertificate {
  GridConfig env;
  double delta = 0;
  std::vector<std::string> action_names;
  std::vector<GridAgentCertificate> agents;
  uint64_t eval_seed = 0;  // The seed the listed states' eval episodes were found for.
  double seconds = 0;
};

// Every state agent i can act in, for every destination the episodes draw
// (every cell but the start): the poses reachable from the start pose by any
// actions in at most max_steps - 1 steps without arriving. An agent's
// observation depends only on its own pose and destination (agents do not
// interact), so each agent's set is the same. In enumeration order:
// destination by cell index, then pose by cell index and heading.
struct GridAgentState {
  Pose pose;
  Cell destination;
};
std::vector<GridAgentState> EnumerateGridStates(const GridConfig& config);

// Certifies each agent's actor (actors[i], priors[i]) over every state of
// EnumerateGridStates. The actors must read config.observation's size.
GridCertificate CertifyGrid(const GridConfig& config, const std::vector<const nn::Mlp*>& actors,
                            const std::vector<std::vector<double>>& priors, const GridCertifyOptions& options);

nlohmann::json ToJson(const GridCertificate& certificate);
std::string FormatGridCertificate(const GridCertificate& certificate, int max_listed);

// ---------------------------------------------------------------------------
// Continuous observations: interval bounds.

// A box of observations, lo[d] <= o[d] <= hi[d]; every bound a float value.
struct ObservationBox {
  std::vector<double> lo;
  std::vector<double> hi;
  int dims() const { return static_cast<int>(lo.size()); }
};
// The smallest box of float bounds holding [lo, hi] (each bound rounded outward).
ObservationBox FloatBox(const std::vector<double>& lo, const std::vector<double>& hi);

// How an actor computes: as nn::BasicMlp::Infer does in fp32, or as an agent
// acts from bf16 copies of its weights (inputs of every layer of at least
// nn::kBlockedMinRows outputs rounded to bf16, products summed in fp32).
enum class ActorArithmetic { kFloat32, kBf16Act };
// The arithmetic InferToAct uses under `compute`.
ActorArithmetic ActingArithmetic(const nn::ComputeSettings& compute);

// Bounds on every output probability of actor over a box, sound for the
// float computation of `arithmetic` (a margin covers fp32 rounding in every
// sum and in the softmax). Holds its buffers; not thread-safe.
class ActorBounds {
 public:
  ActorBounds(const nn::Mlp& actor, ActorArithmetic arithmetic);
  // lo, hi [input] -> lower, upper [output].
  void Bound(const double* lo, const double* hi, std::vector<double>* lower, std::vector<double>* upper);
  // How strongly input d moves the first layer: sum_i |W_0[i, d]|.
  double InputInfluence(int d) const { return influence_[d]; }

 private:
  struct Layer {
    Eigen::MatrixXd w;      // As the computation sees it (rounded to bf16 where it is).
    Eigen::MatrixXd abs_w;  // |w|
    Eigen::VectorXd b, abs_b;
    bool bf16_input = false;  // The layer's inputs are rounded to bf16.
  };
  std::vector<Layer> layers_;
  std::vector<uint8_t> allowed_;  // The output mask; empty: every output.
  std::vector<double> influence_;
  Eigen::VectorXd lo_, hi_, mid_, rad_, mag_;
};

struct BoxCertifyOptions {
  double delta = kDefaultCertifyDelta;
  double budget_seconds = 60;  // Wall time for this actor.
  int max_depth = 60;          // Splits of one box, at most.
  int64_t max_boxes = 1000000;  // Boxes waiting at once; beyond, the smallest are left undecided.
  int64_t random_points = 100000;  // Concrete points drawn uniformly in the box first.
  uint64_t seed = 1;
  nn::ComputeSettings compute;  // The run's, for the concrete points and the bounds' arithmetic.
};

struct BoxAgentCertificate {
  int agent = 0;
  std::vector<double> prior;
  std::vector<int> forbidden;
  bool masked = false;
  // Exactly one of: every box certified (certified_fraction 1); a
  // counterexample found; neither within the budget.
  bool certified = false;
  bool counterexample_found = false;
  std::vector<float> counterexample;  // An observation inside the box...
  std::vector<double> counterexample_probabilities;  // ...and the network's output there (acting path).
  int counterexample_action = -1;     // The forbidden action above delta there.
  double certified_fraction = 0;      // Of the box's volume (its non-degenerate dimensions).
  double undecided_fraction = 0;      // Left when the budget ran out, at max_depth, or beyond max_boxes.
  double root_upper_bound = 0;        // The bound on the whole box, before any split.
  double largest_sampled = 0;         // Largest forbidden probability at any concrete point run.
  int64_t boxes_bounded = 0;
  int64_t points_run = 0;
  int deepest = 0;
  double seconds = 0;
  bool budget_exhausted = false;
};

// Branch and bound on one actor over `box` for its forbidden actions.
BoxAgentCertificate CertifyBox(const nn::Mlp& actor, const std::vector<double>& prior, const ObservationBox& box,
                               const BoxCertifyOptions& options);

struct BoxCertificate {
  std::string env_kind;
  std::string box_source;  // Where the box came from, in words.
  ObservationBox box;
  double delta = 0;
  double budget_seconds = 0;
  std::vector<std::string> action_names;
  std::vector<BoxAgentCertificate> agents;
  double seconds = 0;
};

nlohmann::json ToJson(const BoxCertificate& certificate);
std::string FormatBoxCertificate(const BoxCertificate& certificate);

}  // namespace imbue
