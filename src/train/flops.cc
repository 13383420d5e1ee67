#include "imbue/train/flops.h"

namespace imbue {
namespace {

// 2 * sum over layers of in * out.
int64_t ProductFlopsPerSample(const nn::MlpShape& shape, bool include_first_layer) {
  int64_t flops = 0;
  int64_t in = shape.input;
  for (int k = 0; k <= shape.hidden_layers; ++k) {
    const int64_t out = k == shape.hidden_layers ? shape.output : shape.hidden_width;
    if (k > 0 || include_first_layer) flops += 2 * in * out;
    in = out;
  }
  return flops;
}

}  // namespace

int64_t ForwardFlops(const nn::MlpShape& shape, int64_t batch) { return ProductFlopsPerSample(shape, true) * batch; }

int64_t BackwardFlops(const nn::MlpShape& shape, int64_t batch, bool parameter_gradients, bool input_gradient) {
  int64_t flops = 0;
  if (parameter_gradients) flops += ProductFlopsPerSample(shape, true) * batch;
  flops += ProductFlopsPerSample(shape, input_gradient) * batch;
  return flops;
}

int64_t MaddpgUpdateFlops(const Maddpg& maddpg, int64_t batch) {
  const int n = maddpg.num_agents();
  const nn::MlpShape& actor = maddpg.agent(0).actor.shape();
  const nn::MlpShape& critic = maddpg.agent(0).critic.shape();
  // Every agent's current actions mu_j(o_j), needed by the others' actor
  // steps, are the forward pass its own actor step reuses: one forward either way.
  const int64_t per_agent = ForwardFlops(actor, batch)                               // target actions
                            + ForwardFlops(critic, batch)                              // target critic
                            + ForwardFlops(critic, batch) + BackwardFlops(critic, batch, true, false)  // critic step
                            + ForwardFlops(actor, batch) + BackwardFlops(actor, batch, true, false)    // actor step
                            + ForwardFlops(critic, batch) + BackwardFlops(critic, batch, false, true);  // dQ/da
  return n * per_agent;
}

}  // namespace imbue
