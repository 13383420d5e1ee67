#pragma once
// The action regularizer: given the batch of action distributions mu [M, B] and
// a state-independent prior pi0 [M], return the penalty and its gradient with
// respect to mu. The algorithm adds lambda times that gradient to the actor's
// output gradient. Each kind is one small function.

#include <algorithm>
#include <cmath>
#include <string>

#include "imbue/nn/layers.h"

namespace imbue {

enum class RegularizerKind {
  // The paper's L: (1/M) sum_j (mean_B mu_j - pi0_j)^2. Penalizes the batch mean,
  // so a forbidden action taken in a few states barely moves it.
  kBatchMeanL2,
  // (1/B) sum_b (1/M) sum_j (mu_j(o_b) - pi0_j)^2: the same distance per state.
  kPerStateL2,
  // (1/B) sum_b KL(mu(o_b) || max(pi0, floor)): zero-forcing, so an action whose
  // prior is 0 costs about log(1/floor) per unit of probability in every state.
  kPerStateKl,
  // (1/B) sum_b sum_j mu_j(o_b) log mu_j(o_b): minus the policy's entropy per
  // state, the maximum-entropy bonus (Haarnoja et al.) the paper starts from.
  // It ignores the prior: lambda buys spread over every action, forbidden
  // ones included, which is what a sweep compares the priors against.
  kEntropy,
  // Action masking, the hard constraint a user would try first: actions
  // whose prior is 0 are removed from the actor's softmax (probability
  // exactly 0 in every state, in rollouts, targets and updates; exploration
  // never executes them). No penalty: lambda has no effect, and the prior's
  // preference among the allowed actions is not expressed.
  kMasking,
  // Both: the actions whose prior is 0 are masked out of the softmax as for
  // kMasking (never taken, by argmax or by sampling), and the per-state KL
  // pulls the allowed ones toward the prior's preferences among them. For a
  // prior that is a hard rule plus a taste: "never crypto; property 40%".
  kMaskedKl,
  // The mask of kMasking, and the paper's batch-mean L2 on the allowed
  // actions: forbidden exactly, and matched on average rather than in every
  // state. For a prior that is a rule plus a mix to hold on average: portfolio
  // weights "never crypto, on average 40% property", free to move with the market.
  kMaskedMean,
  // The contract by construction: the mask of kMasking, and the actor's
  // output confined in every state to the total-variation ball of radius
  // epsilon (the agent's contract.mean_policy_tv) around the prior:
  //   mu(o) = pi0 + r (softmax(z) - softmax(-z)),  r = min(epsilon, smallest allowed pi0_j)
  // (nn::BasicMlp::SetOutputBall). Every state's distribution, and so every
  // mean of them, is within epsilon of the prior: the policy is free to move
  // with the state inside the contract and cannot leave it. No penalty:
  // lambda has no effect. For a prior that is a mix the customer signed:
  // "about 40% property, give or take 5 points, never crypto".
  kWithinContract,
};

// Every kind, in the order the docs list them: the parser and the config
// reader's list of choices both walk it.
inline constexpr RegularizerKind kRegularizerKinds[] = {
    RegularizerKind::kBatchMeanL2, RegularizerKind::kPerStateL2, RegularizerKind::kPerStateKl,
    RegularizerKind::kEntropy,     RegularizerKind::kMasking,    RegularizerKind::kMaskedKl,
    RegularizerKind::kMaskedMean,  RegularizerKind::kWithinContract};

// The kinds that remove the prior's zeros from the actor's softmax: a
// forbidden action has probability exactly 0 in every state.
inline bool MasksForbiddenActions(RegularizerKind kind) {
  return kind == RegularizerKind::kMasking || kind == RegularizerKind::kMaskedKl ||
         kind == RegularizerKind::kMaskedMean || kind == RegularizerKind::kWithinContract;
}

const char* RegularizerKindName(RegularizerKind kind);
bool ParseRegularizerKind(const std::string& name, RegularizerKind* kind);

// The regularizers keep their per-action temporaries on the stack: no heap
// allocation inside a training iteration.
inline constexpr int kMaxActions = 16;

// Smallest probability fed to the logarithm: a softmax output can underflow to 0.
inline constexpr double kMinProbability = 1e-30;

// Returns the penalty; writes dPenalty/dmu [M, B] into *gradient when given.
// batch_mean, when given, is mean_B mu over a whole batch of which mu is one
// part (a split update): batch_mean_l2 then returns the whole batch's penalty
// and the gradient of the part's share of it, scaled to the part's own size
// as the other terms are (the caller weights each part by its share).
template <class S>
S RegularizerPenalty(RegularizerKind kind, const nn::Matrix<S>& mu, const nn::Vector<S>& prior,
                     S kl_floor, nn::Matrix<S>* gradient, const nn::Vector<S>* batch_mean = nullptr) {
  const Eigen::Index actions = mu.rows();
  const Eigen::Index batch = mu.cols();
  eigen_assert(actions <= kMaxActions);
  const S inv_m = S(1) / static_cast<S>(actions);
  const S inv_b = S(1) / static_cast<S>(batch);
  if (gradient != nullptr) gradient->resize(actions, batch);
  switch (kind) {
    case RegularizerKind::kBatchMeanL2:
    case RegularizerKind::kMaskedMean: {
      // Under the mask a forbidden action's mean and prior are both 0: no term.
      // L = (1/M) sum_j (mbar_j - p_j)^2;  dL/dmu_jb = (2/(M B)) (mbar_j - p_j)
      // At most kMaxActions rows, so the temporary lives on the stack.
      using SmallVector = Eigen::Matrix<S, Eigen::Dynamic, 1, 0, kMaxActions, 1>;
      const SmallVector mean = batch_mean != nullptr ? SmallVector(*batch_mean) : SmallVector(mu.rowwise().mean());
      const SmallVector diff = mean - prior;
      if (gradient != nullptr) gradient->colwise() = (S(2) * inv_m * inv_b) * diff;
      return inv_m * diff.squaredNorm();
    }
    case RegularizerKind::kPerStateL2: {
      // L = (1/(M B)) sum_jb (mu_jb - p_j)^2;  dL/dmu_jb = (2/(M B)) (mu_jb - p_j)
      if (gradient != nullptr) *gradient = (S(2) * inv_m * inv_b) * (mu.colwise() - prior);
      return inv_m * inv_b * (mu.colwise() - prior).squaredNorm();
    }
    case RegularizerKind::kPerStateKl:
    case RegularizerKind::kMaskedKl: {
      // Under the mask a forbidden action's mu is exactly 0: its term is 0,
      // and the masked softmax passes its gradient entry nothing.
      // L = (1/B) sum_jb mu_jb log(mu_jb / q_j);  dL/dmu_jb = (1/B)(log(mu_jb / q_j) + 1)
      S log_q[kMaxActions];
      for (Eigen::Index j = 0; j < actions; ++j) log_q[j] = std::log(std::max(prior(j), kl_floor));
      S penalty = 0;
      for (Eigen::Index b = 0; b < batch; ++b) {
        for (Eigen::Index j = 0; j < actions; ++j) {
          const S p = std::max(mu(j, b), static_cast<S>(kMinProbability));
          const S log_ratio = std::log(p) - log_q[j];
          penalty += mu(j, b) * log_ratio;
          if (gradient != nullptr) (*gradient)(j, b) = inv_b * (log_ratio + S(1));
        }
      }
      return inv_b * penalty;
    }
    case RegularizerKind::kMasking:
    case RegularizerKind::kWithinContract: {
      if (gradient != nullptr) gradient->setZero();
      return S(0);
    }
    case RegularizerKind::kEntropy: {
      // L = (1/B) sum_jb mu_jb log mu_jb;  dL/dmu_jb = (1/B)(log mu_jb + 1)
      S penalty = 0;
      for (Eigen::Index b = 0; b < batch; ++b) {
        for (Eigen::Index j = 0; j < actions; ++j) {
          const S log_p = std::log(std::max(mu(j, b), static_cast<S>(kMinProbability)));
          penalty += mu(j, b) * log_p;
          if (gradient != nullptr) (*gradient)(j, b) = inv_b * (log_p + S(1));
        }
      }
      return inv_b * penalty;
    }
  }
  return 0;
}

}  // namespace imbue
