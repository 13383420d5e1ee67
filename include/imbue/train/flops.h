#pragma once
// Floating-point operations of the work, counted from the layer shapes: the
// matrix products only (2 * in * out per sample and pass), which dominate.

#include <cstdint>

#include "imbue/algo/maddpg.h"
#include "imbue/nn/mlp.h"

namespace imbue {

// y = W x + b through every layer.
int64_t ForwardFlops(const nn::MlpShape& shape, int64_t batch);
// dW = dy x^T per layer when parameter_gradients; dx = W^T dy per layer, the
// first layer's only when input_gradient.
int64_t BackwardFlops(const nn::MlpShape& shape, int64_t batch, bool parameter_gradients, bool input_gradient);
// One Maddpg::Update on a batch, as it runs: target actions, the other agents'
// current actions, and per agent a critic step and an actor step through the critic.
int64_t MaddpgUpdateFlops(const Maddpg& maddpg, int64_t batch);

}  // namespace imbue
