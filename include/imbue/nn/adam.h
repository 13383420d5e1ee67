#pragma once
// Adam (Kingma & Ba, 2015) over one flat parameter vector. The optimizer owns a
// single step counter, so bias correction advances once per step, not per tensor.

#include <cmath>
#include <cstdint>

#include "imbue/nn/layers.h"

namespace imbue::nn {

struct AdamConfig {
  double learning_rate = 1e-3;
  double beta1 = 0.9;    // Decay of the first-moment (mean) estimate.
  double beta2 = 0.999;  // Decay of the second-moment (uncentred variance) estimate.
  double epsilon = 1e-8;  // Added to sqrt(v_hat); guards against division by zero.
};

template <class S>
class BasicAdam {
 public:
  BasicAdam() = default;
  BasicAdam(const AdamConfig& config, Eigen::Index size) : config_(config) {
    first_moment_.setZero(size);
    second_moment_.setZero(size);
  }

  // m <- b1 m + (1-b1) g;  v <- b2 v + (1-b2) g^2;
  // p <- p - lr * (m / (1-b1^t)) / (sqrt(v / (1-b2^t)) + eps)
  void Step(Vector<S>& parameters, const Vector<S>& gradients) {
    BeginStep();
    StepRange(parameters, gradients, 0, parameters.size());
  }

  // One step in pieces, for threads that each own a range of the parameters:
  // BeginStep once, then StepRange on disjoint ranges that cover the vector.
  void BeginStep() { ++step_; }
  void StepRange(Vector<S>& parameters, const Vector<S>& gradients, Eigen::Index begin, Eigen::Index count) {
    const S b1 = static_cast<S>(config_.beta1);
    const S b2 = static_cast<S>(config_.beta2);
    auto m = first_moment_.segment(begin, count);
    auto v = second_moment_.segment(begin, count);
    const auto g = gradients.segment(begin, count);
    m = b1 * m + (S(1) - b1) * g;
    v = b2 * v + (S(1) - b2) * g.cwiseAbs2();
    const S correction1 = static_cast<S>(1.0 - std::pow(config_.beta1, static_cast<double>(step_)));
    const S correction2 = static_cast<S>(1.0 - std::pow(config_.beta2, static_cast<double>(step_)));
    const S step_size = static_cast<S>(config_.learning_rate) / correction1;
    const S inv_sqrt_correction2 = S(1) / std::sqrt(correction2);
    const S epsilon = static_cast<S>(config_.epsilon);
    parameters.segment(begin, count).array() -=
        step_size * m.array() / (v.array().sqrt() * inv_sqrt_correction2 + epsilon);
  }

  int64_t step() const { return step_; }
  const AdamConfig& config() const { return config_; }
  Vector<S>& first_moment() { return first_moment_; }
  Vector<S>& second_moment() { return second_moment_; }
  const Vector<S>& first_moment() const { return first_moment_; }
  const Vector<S>& second_moment() const { return second_moment_; }
  void set_step(int64_t step) { step_ = step; }

 private:
  AdamConfig config_;
  Vector<S> first_moment_;
  Vector<S> second_moment_;
  int64_t step_ = 0;
};

using Adam = BasicAdam<float>;

// g <- g * min(1, max_norm / ||g||): caps the step's gradient norm; 0 disables.
template <class S>
void ClipGradientNorm(Vector<S>& gradient, double max_norm) {
  if (max_norm <= 0.0) return;
  const S norm = gradient.norm();
  if (norm > static_cast<S>(max_norm)) gradient *= static_cast<S>(max_norm) / norm;
}

}  // namespace imbue::nn
