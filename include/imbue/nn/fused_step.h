#pragma once
// An update's last passes over a network's parameters, fused: the finite
// checks, Adam's step and the soft target update. Run one after another over
// the whole vector they read and write about 15 floats per parameter, each
// pass bringing a network's 2 MB arrays (paper-dual's 700-wide networks) in
// from L3 again; run on chunks small enough for L2, each array comes in once.
// Every chunk does the operations of the separate passes in their order, so
// the parameters are the same bits.

#include <algorithm>

#include "imbue/nn/adam.h"
#include "imbue/nn/mlp.h"

namespace imbue::nn {

// Whether the step's gradients, and the parameters after it, were finite.
struct StepChecks {
  bool gradients_finite = true;
  bool parameters_finite = true;
};

// Checks network's gradients, clips them to gradient_clip (0: off), takes
// optimizer's step on its parameters and checks them, then
// target <- tau * network + (1 - tau) * target.
template <class S>
StepChecks StepAndSoftUpdate(BasicMlp<S>& network, BasicAdam<S>& optimizer, double gradient_clip, S tau,
                             BasicMlp<S>& target) {
  // 8192 floats: the chunk's five arrays (parameters, gradients, both
  // moments, the target's parameters) take 160 KB.
  constexpr Eigen::Index kChunk = 8192;
  StepChecks checks;
  Vector<S>& gradients = network.gradients();
  // Clipping needs the whole gradient's norm first, and the check comes before it.
  const bool clipping = gradient_clip > 0.0;
  if (clipping) {
    checks.gradients_finite = AllFinite(gradients);
    ClipGradientNorm(gradients, gradient_clip);
  }
  Vector<S>& parameters = network.parameters();
  Vector<S>& target_parameters = target.parameters();
  optimizer.BeginStep();
  for (Eigen::Index begin = 0; begin < parameters.size(); begin += kChunk) {
    const Eigen::Index count = std::min(kChunk, parameters.size() - begin);
    if (!clipping && !AllFinite(gradients.segment(begin, count))) checks.gradients_finite = false;
    optimizer.StepRange(parameters, gradients, begin, count);
    if (!AllFinite(parameters.segment(begin, count))) checks.parameters_finite = false;
    SoftUpdateRange(parameters, tau, target_parameters, begin, count);
  }
  return checks;
}

}  // namespace imbue::nn
