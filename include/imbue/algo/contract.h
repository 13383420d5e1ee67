#pragma once
// An agent's character as a contract: the tolerances its policy must meet
// against its prior, and the dual (Lagrangian) update that finds the lambda
// meeting them when the config says `lambda = "auto"`.
//
// The contract has two terms. delta bounds the probability the forbidden
// actions (prior 0) may have, together, in any state; epsilon bounds the
// total variation between the mean policy and the prior, under the policy
// the contract names. Every `interval` iterations the trainer runs
// `episodes` episodes of the training distribution under that policy (the
// same episodes each time), measures both as `imbue eval` does, and moves
// log lambda up while either is above its target and down while both are
// below: SAC's automatic temperature and PPO-Lagrangian's multiplier, on the
// paper's regularizer. The measure is on the policy's own states because the
// replay batch's are not: on the grid, a batch mean within 0.02 of a soft
// prior was 0.1 away over the states the sampling policy visits. The targets
// sit at `target_fraction` of the tolerances: the margin absorbs the check's
// sampling error, so the evaluated figure stays under the stated one.

#include <algorithm>
#include <cmath>
#include <string>

namespace imbue {

// The policy whose figures the contract is stated for, named as `imbue eval
// --policy` names it: the one that samples each action from mu (its mean
// policy is the mean of mu over visited states), or the deterministic one
// (argmax for discrete actions; for allocations the weights mu themselves).
enum class ContractPolicy { kSample, kArgmax };
inline const char* ContractPolicyName(ContractPolicy policy) {
  return policy == ContractPolicy::kSample ? "sample" : "argmax";
}
inline bool ParseContractPolicy(const std::string& name, ContractPolicy* policy) {
  if (name == "sample") return *policy = ContractPolicy::kSample, true;
  if (name == "argmax") return *policy = ContractPolicy::kArgmax, true;
  return false;
}

struct CharacterContract {
  double max_forbidden_probability = 0.01;  // delta: contract.forbidden_probability
  double max_mean_policy_tv = 0.05;         // epsilon: contract.mean_policy_tv
  ContractPolicy policy = ContractPolicy::kSample;
};

// algo.lambda = "auto": the dual update's settings (algo.lambda_*).
struct DualLambdaConfig {
  double initial = 1.0;           // lambda before the first check.
  double learning_rate = 0.1;     // Step on log lambda per check, at full violation.
  int interval = 10;              // Iterations between checks.
  int episodes = 20;              // Episodes per check.
  double min = 1e-4;              // Bounds on lambda: the dual never leaves them.
  double max = 1e4;
  double target_fraction = 0.6;   // The checks aim at this fraction of each tolerance.
};

// What one check measured of an agent's contract.
struct ContractMeasure {
  double mean_policy_tv = 0;             // TV(mean policy, prior), under the contract's policy
  double max_forbidden_probability = 0;  // The forbidden actions' largest mass in a visited state
};

// The normalized violation in [-1, 1]: positive while either measure is above
// its target, the larger relative excess deciding; negative (slack) when both
// are below, by the smaller relative slack. 0 exactly at the binding target.
inline double ContractViolation(const ContractMeasure& measure, const CharacterContract& contract,
                                double target_fraction) {
  const double tv_target = target_fraction * contract.max_mean_policy_tv;
  const double forbidden_target = target_fraction * contract.max_forbidden_probability;
  // A tolerance of 0 cannot be met by a softmax policy; it is refused by the
  // config reader, and guarded here so that a zero target reads as violated.
  const double tv_ratio = tv_target > 0 ? measure.mean_policy_tv / tv_target : 2.0;
  const double forbidden_ratio = forbidden_target > 0 ? measure.max_forbidden_probability / forbidden_target : 2.0;
  return std::clamp(std::max(tv_ratio, forbidden_ratio) - 1.0, -1.0, 1.0);
}

// One dual step: log lambda += learning_rate * violation, within [min, max].
inline double DualLambdaStep(double lambda, double violation, const DualLambdaConfig& dual) {
  const double log_lambda = std::log(std::clamp(lambda, dual.min, dual.max)) + dual.learning_rate * violation;
  return std::clamp(std::exp(log_lambda), dual.min, dual.max);
}

}  // namespace imbue
