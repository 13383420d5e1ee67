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

// 8192 floats: a chunk's five arrays (parameters, gradients, both moments,
// the target's parameters) take 160 KB.
inline constexpr Eigen::Index kStepChunk = 8192;

// Entries [begin, end) of the step, for one thread's range: chunk by chunk,
// prepare(b, n) readies the gradients of [b, b + n) (the batch split sums its
// parts' there; nothing for one network), the step is taken, the parameters
// checked (and, where they are not finite and check_gradients, the
// gradients) and soft-updated into target_parameters. Chunks end at multiples of
// kStepChunk, so every chunk but the range's first starts aligned and Eigen
// evaluates each entry as it would over the whole range: the same bits.
// optimizer.BeginStep() comes first, once, on one thread.
// finish(b, n), where given, follows each chunk: [b, b + n) of both
// parameter vectors hold their new values, in cache.
template <class S, class Prepare, class Finish>
StepChecks StepRangeAndSoftUpdate(Vector<S>& parameters, const Vector<S>& gradients, BasicAdam<S>& optimizer, S tau,
                                  Vector<S>& target_parameters, Eigen::Index begin, Eigen::Index end,
                                  bool check_gradients, const Prepare& prepare, const Finish& finish) {
  StepChecks checks;
  while (begin < end) {
    const Eigen::Index count = std::min(end, (begin / kStepChunk + 1) * kStepChunk) - begin;
    prepare(begin, count);
    optimizer.StepRange(parameters, gradients, begin, count);
    if (!AllFinite(parameters.segment(begin, count))) {
      checks.parameters_finite = false;
      // Only such a chunk can hold a non-finite gradient: NaN or an infinity
      // in Adam's moments makes m / sqrt(v) NaN, so its parameter NaN. The
      // flags are those of checking every chunk's gradients, for half the reads.
      if (check_gradients && !AllFinite(gradients.segment(begin, count))) checks.gradients_finite = false;
    }
    SoftUpdateRange(parameters, tau, target_parameters, begin, count);
    finish(begin, count);
    begin += count;
  }
  return checks;
}

template <class S, class Prepare>
StepChecks StepRangeAndSoftUpdate(Vector<S>& parameters, const Vector<S>& gradients, BasicAdam<S>& optimizer, S tau,
                                  Vector<S>& target_parameters, Eigen::Index begin, Eigen::Index end,
                                  bool check_gradients, const Prepare& prepare) {
  return StepRangeAndSoftUpdate(parameters, gradients, optimizer, tau, target_parameters, begin, end, check_gradients,
                                prepare, [](Eigen::Index, Eigen::Index) {});
}

// Checks network's gradients, clips them to gradient_clip (0: off), takes
// optimizer's step on its parameters and checks them, then
// target <- tau * network + (1 - tau) * target. On the bf16 kernel both
// networks leave it packed for their next products (the target, which only
// infers, for its forward products), each chunk packed as it is finished
// (BasicMlp::PackBf16ProductsThrough): read again from memory after the
// step, the weights would cost a product's pass over them.
template <class S>
StepChecks StepAndSoftUpdate(BasicMlp<S>& network, BasicAdam<S>& optimizer, double gradient_clip, S tau,
                             BasicMlp<S>& target) {
  Vector<S>& gradients = network.gradients();
  // Clipping needs the whole gradient's norm first, and the check comes before it.
  const bool clipping = gradient_clip > 0.0;
  const bool finite_before_clipping = !clipping || AllFinite(gradients);
  if (clipping) ClipGradientNorm(gradients, gradient_clip);
  Vector<S>& parameters = network.parameters();
  optimizer.BeginStep();
  StepChecks checks = StepRangeAndSoftUpdate(
      parameters, gradients, optimizer, tau, target.parameters(), 0, parameters.size(), !clipping,
      [](Eigen::Index, Eigen::Index) {},
      [&](Eigen::Index begin, Eigen::Index count) {
        network.PackBf16ProductsThrough(begin + count);
        target.PackBf16ProductsThrough(begin + count, static_cast<ProductRoles>(ProductRole::kForward));
      });
  checks.gradients_finite = checks.gradients_finite && finite_before_clipping;
  return checks;
}

}  // namespace imbue::nn
