#pragma once
// The two losses of Algorithm 1 with their backward passes, templated on the
// scalar so the tests can check them in double precision against finite
// differences while training runs them in float.

#include "imbue/algo/regularizer.h"
#include "imbue/nn/mlp.h"

namespace imbue {

// Scratch matrices reused across calls so that an update allocates nothing once
// the shapes are known.
template <class S>
struct LossScratch {
  nn::Matrix<S> d_output;
  nn::Matrix<S> d_input;
  nn::Matrix<S> d_action;
  nn::Matrix<S> regularizer_gradient;
};

// Critic TD loss: (1/B) sum_b (Q(x_b) - y_b)^2. x: [critic_input, B], y: [1, B].
// Accumulates dLoss/dtheta into critic.gradients() and returns the loss.
template <class S, class X, class Y>
S CriticTdLoss(nn::BasicMlp<S>& critic, const X& input, const Y& target, LossScratch<S>& scratch) {
  const nn::Matrix<S>& q = critic.Forward(input);
  const S inv_b = S(1) / static_cast<S>(q.cols());
  // dLoss/dQ_b = (2/B) (Q_b - y_b)
  scratch.d_output = (S(2) * inv_b) * (q - target);
  const S loss = inv_b * (q - target).squaredNorm();
  critic.Backward(scratch.d_output, /*accumulate_parameter_gradients=*/true, nullptr);
  return loss;
}

struct ActorLossValue {
  double total = 0;        // -mean_B Q + lambda * penalty
  double q_mean = 0;       // mean_B Q(o, mu_1(o_1), ..., mu_N(o_N))
  double penalty = 0;      // the regularizer, before lambda
};

// Actor loss of Algorithm 1: -mean_B Q_i(o, a_1, .., mu_i(o_i), .., a_N) + lambda R(mu_i).
// critic_input [critic_input, B] holds all observations and the other agents'
// actions; rows [action_row, action_row + M) are overwritten with mu_i(o_i).
// Only the actor receives parameter gradients: the critic runs an input-only
// backward.
//
// kReuseLast skips the actor's forward pass: the caller promises that the
// actor's last Forward was on this observation with its current parameters
// (MADDPG computes mu_i(o_i) once for the other agents' steps anyway).
// batch_mean: see RegularizerPenalty; for one part of a split batch.
enum class ActorForward { kRun, kReuseLast };

template <class S, class O>
ActorLossValue ActorLoss(nn::BasicMlp<S>& actor, nn::BasicMlp<S>& critic, const O& observation,
                         nn::Matrix<S>& critic_input, Eigen::Index action_row, RegularizerKind kind,
                         const nn::Vector<S>& prior, S lambda, S kl_floor, LossScratch<S>& scratch,
                         ActorForward forward = ActorForward::kRun, const nn::Vector<S>* batch_mean = nullptr) {
  const nn::Matrix<S>& mu = forward == ActorForward::kRun ? actor.Forward(observation) : actor.output();
  const Eigen::Index actions = mu.rows();
  critic_input.middleRows(action_row, actions) = mu;
  const nn::Matrix<S>& q = critic.Forward(critic_input);
  const S inv_b = S(1) / static_cast<S>(q.cols());
  ActorLossValue value;
  value.q_mean = static_cast<double>(q.mean());
  // d(-mean Q)/dQ_b = -1/B
  scratch.d_output.setConstant(1, q.cols(), -inv_b);
  critic.Backward(scratch.d_output, /*accumulate_parameter_gradients=*/false, &scratch.d_input);
  scratch.d_action = scratch.d_input.middleRows(action_row, actions);
  value.penalty = static_cast<double>(
      RegularizerPenalty<S>(kind, mu, prior, kl_floor, &scratch.regularizer_gradient, batch_mean));
  // dLoss/dmu = -(1/B) dQ/da + lambda dR/dmu
  scratch.d_action += lambda * scratch.regularizer_gradient;
  actor.Backward(scratch.d_action, /*accumulate_parameter_gradients=*/true, nullptr);
  value.total = -value.q_mean + static_cast<double>(lambda) * value.penalty;
  return value;
}

}  // namespace imbue
