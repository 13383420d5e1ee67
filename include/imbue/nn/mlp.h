#pragma once
// A multilayer perceptron on Eigen: Linear -> ReLU -> ... -> Linear -> output
// activation. The network owns one flat parameter vector and one flat gradient
// vector; every layer's W and b are views into them, so Adam, soft target
// updates, checkpoints and NaN checks each touch one contiguous array.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "imbue/core/rng.h"
#include "imbue/nn/layers.h"

namespace imbue::nn {

enum class OutputActivation { kIdentity, kSoftmax };

// A process-wide sequence of parameter versions (1, 2, ...): a network takes a
// fresh one whenever its parameters may change, and a copy keeps its source's,
// so two networks with the same version hold the same parameters.
inline uint64_t NextParameterVersion() {
  static std::atomic<uint64_t> last{0};
  return last.fetch_add(1, std::memory_order_relaxed) + 1;
}

// A float network's weights rounded to bf16 and packed for one-column
// inference (BasicMlp::InferBf16): an actor's rollout steps read them
// hundreds of times between two updates. version is the network's
// parameter_version() when they were packed; 0: never.
struct Bf16Weights {
  std::vector<Bf16PackedMatrix> layers;  // Per layer; rows 0 where the layer stays fp32.
  uint64_t version = 0;
};

// A float network's weights packed as the left operands of its batch
// products on the bf16 kernel (PackBf16Lhs): per layer, W for the forward
// pass and W^T for the input gradient; rows 0 where that product is not
// taken by the bf16 kernel. version as in Bf16Weights.
struct Bf16ProductPacks {
  std::vector<Bf16PackedLhs> forward;
  std::vector<Bf16PackedLhs> input_gradient;
  uint64_t version = 0;
  // While packing in pieces: the version being packed, and the parameters
  // [0, packed_through) whose words are written.
  uint64_t packing_version = 0;
  Eigen::Index packed_through = 0;
};

// The products whose weights a network packs (the weight gradient's left
// operand is the batch's deltas, not a weight).
inline constexpr ProductRoles kPackedProductRoles =
    static_cast<unsigned>(ProductRole::kForward) | static_cast<unsigned>(ProductRole::kInputGradient);

struct MlpShape {
  int input = 1;
  int hidden_width = 64;
  int hidden_layers = 2;
  int output = 1;
  OutputActivation output_activation = OutputActivation::kIdentity;

  friend bool operator==(const MlpShape&, const MlpShape&) = default;
};

template <class S>
class BasicMlp {
 public:
  using MatrixS = Matrix<S>;
  using VectorS = Vector<S>;
  using MatrixMap = Eigen::Map<MatrixS>;
  using VectorMap = Eigen::Map<VectorS>;

  BasicMlp() = default;

  // Weights and biases ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)), as PyTorch's Linear.
  BasicMlp(const MlpShape& shape, Rng& rng) : shape_(shape) {
    if (shape.input < 1 || shape.hidden_width < 1 || shape.hidden_layers < 0 || shape.output < 1) {
      throw std::invalid_argument("MlpShape: sizes must be positive");
    }
    std::vector<int> widths = {shape.input};
    for (int k = 0; k < shape.hidden_layers; ++k) widths.push_back(shape.hidden_width);
    widths.push_back(shape.output);
    Eigen::Index offset = 0;
    for (size_t k = 0; k + 1 < widths.size(); ++k) {
      layers_.push_back({widths[k], widths[k + 1], offset});
      offset += static_cast<Eigen::Index>(widths[k]) * widths[k + 1] + widths[k + 1];
    }
    parameters_.resize(offset);
    gradients_.setZero(offset);
    for (const Layer& layer : layers_) {
      const double bound = 1.0 / std::sqrt(static_cast<double>(layer.in));
      const Eigen::Index count = static_cast<Eigen::Index>(layer.in) * layer.out + layer.out;
      for (Eigen::Index p = 0; p < count; ++p) {
        parameters_[layer.offset + p] = static_cast<S>((2.0 * rng.Uniform() - 1.0) * bound);
      }
    }
    activations_.resize(layers_.size() + 1);
    deltas_.resize(layers_.size());
  }

  const MlpShape& shape() const { return shape_; }
  Eigen::Index num_parameters() const { return parameters_.size(); }
  // Mutable access to the parameters gives the network a new version, which
  // tells packed copies (Bf16Weights) to pack again: change them through
  // parameters(), weights(k) or bias(k) before the next inference that reads
  // a packed copy, not through a reference kept from before it.
  VectorS& parameters() {
    version_ = NextParameterVersion();
    return parameters_;
  }
  const VectorS& parameters() const { return parameters_; }
  uint64_t parameter_version() const { return version_; }
  // dLoss/dtheta, summed over the Backward calls since ZeroGradients.
  VectorS& gradients() {
    ApplyPendingZero();
    return gradients_;
  }
  const VectorS& gradients() const {
    ApplyPendingZero();
    return gradients_;
  }
  int num_layers() const { return static_cast<int>(layers_.size()); }

  // Layer k's weights [out, in] and bias [out], as views of the flat storage.
  MatrixMap weights(int k) {
    version_ = NextParameterVersion();
    return WeightsView(k);
  }
  VectorMap bias(int k) {
    version_ = NextParameterVersion();
    return BiasView(k);
  }
  Eigen::Map<const MatrixS> weights(int k) const {
    return {parameters_.data() + layers_[k].offset, layers_[k].out, layers_[k].in};
  }
  Eigen::Map<const VectorS> bias(int k) const {
    return {parameters_.data() + layers_[k].offset + WeightCount(k), layers_[k].out};
  }
  MatrixMap weight_gradients(int k) {
    ApplyPendingZero();
    return WeightGradientsView(k);
  }
  VectorMap bias_gradients(int k) {
    ApplyPendingZero();
    return BiasGradientsView(k);
  }

  // Deferred: the next Backward that computes parameter gradients writes
  // them rather than adding them to zeros, which saves a pass over the
  // vector and the products' reads of it. An accessor that comes first
  // zeroes them then. Either way gradients() reads as if zeroed here.
  void ZeroGradients() { zero_pending_ = true; }

  // A softmax output over the allowed entries only (one flag per output):
  // the others are exactly 0 in every forward pass, and get no gradient.
  // Empty: every output allowed. Not a parameter: whoever builds the network
  // sets it (algo/maddpg.cc, from the prior, for the "masking" regularizer).
  void SetOutputMask(std::vector<uint8_t> allowed) {
    if (!allowed.empty() && (static_cast<int>(allowed.size()) != shape_.output ||
                             shape_.output_activation != OutputActivation::kSoftmax ||
                             std::none_of(allowed.begin(), allowed.end(), [](uint8_t a) { return a != 0; }))) {
      throw std::invalid_argument("SetOutputMask: one flag per softmax output, at least one allowed");
    }
    output_allowed_ = std::move(allowed);
  }
  const std::vector<uint8_t>& output_mask() const { return output_allowed_; }

  // A softmax output confined to a total-variation ball: with z the last
  // layer's pre-activation, the output is
  //   y = center + radius (softmax(z) - softmax(-z))
  // (both softmaxes over the mask's allowed entries). Each column sums to 1,
  // its total variation to center is at most radius, it is at least
  // center - radius entrywise (so radius <= the smallest allowed center entry
  // keeps it a distribution), and a masked entry whose center is 0 stays
  // exactly 0. z = 0 gives the center. Whoever builds the network sets it
  // (algo/maddpg.cc, for the "within_contract" regularizer); radius 0: off.
  void SetOutputBall(const std::vector<double>& center, double radius) {
    if (shape_.output_activation != OutputActivation::kSoftmax || static_cast<int>(center.size()) != shape_.output ||
        !(radius >= 0) || !std::isfinite(radius)) {
      throw std::invalid_argument("SetOutputBall: one center entry per softmax output, radius finite and >= 0");
    }
    for (int j = 0; j < shape_.output; ++j) {
      const bool allowed = output_allowed_.empty() || output_allowed_[j] != 0;
      if (center[j] < (allowed ? radius : 0.0) - 1e-12 || (!allowed && center[j] != 0)) {
        throw std::invalid_argument(
            "SetOutputBall: every allowed center entry must be at least the radius, every masked one 0");
      }
    }
    ball_center_.resize(shape_.output);
    for (int j = 0; j < shape_.output; ++j) ball_center_(j) = static_cast<S>(center[j]);
    ball_radius_ = static_cast<S>(radius);
  }
  double output_ball_radius() const { return static_cast<double>(ball_radius_); }

  // Forward pass that caches every layer's output for Backward. x: [input, B].
  // Returns the output [output, B], valid until the next Forward.
  template <class X>
  const MatrixS& Forward(const X& x) {
    activations_[0] = x;
    for (int k = 0; k < num_layers(); ++k) {
      MatrixS& out = activations_[k + 1];
      out.resize(layers_[k].out, x.cols());
      if (k < num_layers() - 1) {
        LinearReluForward(WeightsView(k), BiasView(k), activations_[k], out, ForwardPack(k));
      } else {
        LinearForward(WeightsView(k), BiasView(k), activations_[k], out, ForwardPack(k));
        ActivateOutput(out, &ball_up_, &ball_down_);
      }
    }
    return activations_.back();
  }

  // The output of the last Forward [output, B].
  const MatrixS& output() const { return activations_.back(); }

  // Inference without touching the cache; scratch buffers are the caller's.
  // x: [input, B]; y: [output, B].
  template <class X>
  void Infer(const X& x, MatrixS& y, MatrixS& scratch_a, MatrixS& scratch_b) const {
    InferEachLayer(x, y, scratch_a, scratch_b,
                   [this](int k, const auto& input, MatrixS& out) { ComputeLayer(k, input, out); });
  }

  // Packs this network's weights into packed unless it already holds this
  // version of them. Layers of fewer than 16 outputs (an output layer) stay
  // fp32, as in Infer. Reuses packed's storage: no allocation after the first.
  void PackBf16(Bf16Weights* packed) const {
    if (packed->version == version_ && packed->version != 0) return;
    packed->layers.resize(layers_.size());
    for (int k = 0; k < num_layers(); ++k) {
      if (layers_[k].out >= kBlockedMinRows) {
        PackBf16Matrix({parameters_.data() + layers_[k].offset, layers_[k].out, layers_[k].in, layers_[k].out, false},
                       &packed->layers[k]);
      } else {
        packed->layers[k].rows = 0;
      }
    }
    packed->version = version_;
  }

  // Packs this version's weights for the batch products of `roles` (forward,
  // input gradient) that the calling thread's settings put on the bf16
  // kernel (Bf16ProductPacks), unless they are packed already; nothing on
  // another kernel. Forward, Infer and Backward then read the packs while the
  // parameters keep this version, and compute as without them otherwise: the
  // same bits either way. A target network, which only infers, needs only
  // the forward packs. Not during an Infer of this network on another
  // thread. Reuses the packs' storage.
  void PackBf16Products(ProductRoles roles = kPackedProductRoles) { PackBf16ProductsThrough(num_parameters(), roles); }
  // Whether the packs hold this version: the batch products read them.
  bool HoldsBf16ProductPacks() const { return product_packs_.version == version_; }

  // PackBf16Products in pieces, for an update step that finishes the
  // parameters in order (nn::StepAndSoftUpdate): parameters [0, end) hold
  // this version's values, and the packs' words that come from them only are
  // written now, while they are in cache. The first call after a change
  // starts over; the one that reaches the end makes the packs this version's.
  void PackBf16ProductsThrough(Eigen::Index end, ProductRoles roles = kPackedProductRoles) {
    if constexpr (std::is_same_v<S, float>) {
      if (CurrentMatmulKernel() != MatmulKernel::kBf16 || product_packs_.version == version_) return;
      if (product_packs_.packing_version != version_) StartBf16Packs(roles & CurrentBf16Roles());
      const Eigen::Index begin = product_packs_.packed_through;
      if (end <= begin) return;
      for (int k = 0; k < num_layers(); ++k) {
        const Layer& layer = layers_[k];
        for (Bf16PackedLhs* pack : {&product_packs_.forward[k], &product_packs_.input_gradient[k]}) {
          if (pack->rows == 0) continue;
          const Eigen::Index unit = Bf16LhsColumnUnit(pack->transposed);
          PackBf16LhsColumns({parameters_.data() + layer.offset, layer.out, layer.in, layer.out, pack->transposed},
                             FinishedColumns(k, begin, unit), FinishedColumns(k, end, unit), pack);
        }
      }
      product_packs_.packed_through = end;
      if (end >= num_parameters()) product_packs_.version = version_;
    }
  }

  // Infer for one column x [input, 1], each packed layer's product from
  // packed (which PackBf16 must have filled from this version), the others
  // as in Infer.
  void InferBf16(const Bf16Weights& packed, const MatrixS& x, MatrixS& y, MatrixS& scratch_a,
                 MatrixS& scratch_b) const {
    if (packed.version != version_ || x.cols() != 1) {
      throw std::invalid_argument("InferBf16: weights packed from another version, or more than one column");
    }
    InferEachLayer(x, y, scratch_a, scratch_b, [&](int k, const MatrixS& input, MatrixS& out) {
      if (packed.layers[k].rows == 0) {
        ComputeLayer(k, input, out);
        return;
      }
      Epilogue epilogue;
      epilogue.bias = bias(k).data();
      epilogue.relu = k < num_layers() - 1;
      Bf16MatrixVector(packed.layers[k], input.data(), out.data(), epilogue);
    });
  }

  // One column x [input, 1] as an agent acting sees it: through InferBf16
  // from packed (packed again first if this version is not in it) where the
  // calling thread's settings name the "act" role, else through Infer.
  void InferToAct(const MatrixS& x, MatrixS& y, MatrixS& scratch_a, MatrixS& scratch_b, Bf16Weights* packed) const {
    if (ActsInBf16()) {
      PackBf16(packed);
      InferBf16(*packed, x, y, scratch_a, scratch_b);
    } else {
      Infer(x, y, scratch_a, scratch_b);
    }
  }

  // Backward pass from d_output = dLoss/d(output) [output, B] of the last Forward.
  // accumulate_parameter_gradients adds dLoss/dtheta to gradients(); d_input, if
  // given, receives dLoss/dx [input, B]. An actor update needs only d_input of the
  // critic, so the critic's weight gradients are skipped there.
  void Backward(const MatrixS& d_output, bool accumulate_parameter_gradients, MatrixS* d_input) {
    // deltas_[k] holds dLoss/d(pre-activation of layer k) [out_k, B]: one buffer
    // per layer keeps every shape fixed, so repeated calls allocate nothing.
    MatrixS& top = deltas_[num_layers() - 1];
    if (ball_radius_ > S(0)) {
      // y = c + r (q - s) with q = softmax(z), s = softmax(-z): dy/dz = r (J_q + J_s).
      top.resize(d_output.rows(), d_output.cols());
      SoftmaxBackward(ball_up_, d_output, top);
      ball_scratch_.resize(d_output.rows(), d_output.cols());
      SoftmaxBackward(ball_down_, d_output, ball_scratch_);
      top = ball_radius_ * (top + ball_scratch_);
    } else if (shape_.output_activation == OutputActivation::kSoftmax) {
      top.resize(d_output.rows(), d_output.cols());
      SoftmaxBackward(activations_.back(), d_output, top);
    } else {
      top = d_output;
    }
    // Every layer's gradients are computed below: after a ZeroGradients
    // they are written, not added. The zeros stay owed until every layer is
    // written, so a product that throws part-way leaves gradients that read
    // as zeroed, never half written.
    const bool add = !zero_pending_;
    for (int k = num_layers() - 1; k >= 0; --k) {
      if (accumulate_parameter_gradients) {
        LinearBackwardParams(deltas_[k], activations_[k], WeightGradientsView(k), BiasGradientsView(k), add);
      }
      if (k == 0) {
        if (d_input != nullptr) LinearBackwardInput(WeightsView(0), deltas_[0], *d_input, InputGradientPack(0));
        break;
      }
      MatrixS& below = deltas_[k - 1];
      below.resize(layers_[k].in, deltas_[k].cols());
      // Layer k's input is layer k - 1's ReLU output.
      LinearBackwardInputRelu(WeightsView(k), deltas_[k], activations_[k], below, InputGradientPack(k));
    }
    if (accumulate_parameter_gradients) zero_pending_ = false;
  }

 private:
  struct Layer {
    int in;
    int out;
    Eigen::Index offset;
  };

  Eigen::Index WeightCount(int k) const { return static_cast<Eigen::Index>(layers_[k].in) * layers_[k].out; }
  // Layer k of an inference from input into out (sized): its bias and, for a
  // hidden layer, the ReLU.
  template <class In>
  void ComputeLayer(int k, const In& input, MatrixS& out) const {
    if (k < num_layers() - 1) {
      LinearReluForward(weights(k), bias(k), input, out, ForwardPack(k));
    } else {
      LinearForward(weights(k), bias(k), input, out, ForwardPack(k));
    }
  }
  // Sizes the packs for this version and roles: per layer, W where it is a
  // forward product's left operand and W^T where it is an input gradient's,
  // at the shapes Multiply gives the bf16 kernel (batches of at least
  // kBlockedMinCols columns).
  void StartBf16Packs(ProductRoles roles) {
    product_packs_.forward.resize(layers_.size());
    product_packs_.input_gradient.resize(layers_.size());
    for (int k = 0; k < num_layers(); ++k) {
      const Layer& layer = layers_[k];
      const MatmulOperand w = {parameters_.data() + layer.offset, layer.out, layer.in, layer.out, false};
      if (Includes(roles, ProductRole::kForward) && layer.out >= kBlockedMinRows && layer.in >= kBlockedMinDepth) {
        PrepareBf16Lhs(w, &product_packs_.forward[k]);
      } else {
        product_packs_.forward[k].rows = 0;
      }
      if (Includes(roles, ProductRole::kInputGradient) && layer.in >= kBlockedMinRows &&
          layer.out >= kBlockedMinDepth) {
        PrepareBf16Lhs({w.data, w.rows, w.cols, w.outer_stride, true}, &product_packs_.input_gradient[k]);
      } else {
        product_packs_.input_gradient[k].rows = 0;
      }
    }
    product_packs_.packing_version = version_;
    product_packs_.packed_through = 0;
  }
  // How many of layer k's weight columns lie wholly in parameters [0, end),
  // rounded down to a multiple of unit unless that is all of them.
  Eigen::Index FinishedColumns(int k, Eigen::Index end, Eigen::Index unit) const {
    const Layer& layer = layers_[k];
    const Eigen::Index columns = std::clamp<Eigen::Index>((end - layer.offset) / layer.out, 0, layer.in);
    return columns == layer.in ? columns : columns / unit * unit;
  }
  // Layer k's packs (PackBf16Products) while they hold this version; else null.
  const Bf16PackedLhs* ForwardPack(int k) const {
    return product_packs_.version == version_ && product_packs_.forward[k].rows > 0 ? &product_packs_.forward[k]
                                                                                     : nullptr;
  }
  const Bf16PackedLhs* InputGradientPack(int k) const {
    return product_packs_.version == version_ && product_packs_.input_gradient[k].rows > 0
               ? &product_packs_.input_gradient[k]
               : nullptr;
  }
  // The layer loop of Infer and InferBf16, which differ only in how a layer
  // is computed: compute(k, input, out) does layer k, and the output
  // activation follows the last. Hidden outputs alternate between the scratch
  // buffers.
  template <class X, class Compute>
  void InferEachLayer(const X& x, MatrixS& y, MatrixS& scratch_a, MatrixS& scratch_b, const Compute& compute) const {
    const MatrixS* in = nullptr;
    for (int k = 0; k < num_layers(); ++k) {
      MatrixS& out = (k == num_layers() - 1) ? y : (k % 2 == 0 ? scratch_a : scratch_b);
      out.resize(layers_[k].out, x.cols());
      if (k == 0) {
        compute(k, x, out);
      } else {
        compute(k, *in, out);
      }
      if (k == num_layers() - 1) ActivateOutput(out);
      in = &out;
    }
  }
  // weights(k) and bias(k) for the passes themselves, which change nothing
  // (Forward, Infer) or only the gradients (Backward): no new version.
  MatrixMap WeightGradientsView(int k) {
    return {gradients_.data() + layers_[k].offset, layers_[k].out, layers_[k].in};
  }
  VectorMap BiasGradientsView(int k) { return {gradients_.data() + layers_[k].offset + WeightCount(k), layers_[k].out}; }
  void ApplyPendingZero() const {
    if (!zero_pending_) return;
    gradients_.setZero();
    zero_pending_ = false;
  }
  MatrixMap WeightsView(int k) { return {parameters_.data() + layers_[k].offset, layers_[k].out, layers_[k].in}; }
  VectorMap BiasView(int k) { return {parameters_.data() + layers_[k].offset + WeightCount(k), layers_[k].out}; }

  // up and down, when given, keep the ball's two softmaxes for Backward.
  void ActivateOutput(MatrixS& out, MatrixS* up = nullptr, MatrixS* down = nullptr) const {
    if (ball_radius_ > S(0)) {
      MatrixS local_up, local_down;
      MatrixS& q = up != nullptr ? *up : local_up;
      MatrixS& s = down != nullptr ? *down : local_down;
      q.resize(out.rows(), out.cols());
      s.resize(out.rows(), out.cols());
      if (output_allowed_.empty()) {
        SoftmaxForward(out, q);
        SoftmaxForward(-out, s);
      } else {
        MaskedSoftmaxForward(out, q, output_allowed_);
        MaskedSoftmaxForward(-out, s, output_allowed_);
      }
      out = (ball_radius_ * (q - s)).colwise() + ball_center_;
      return;
    }
    if (shape_.output_activation == OutputActivation::kSoftmax) {
      if (output_allowed_.empty()) {
        SoftmaxForward(out, out);
      } else {
        MaskedSoftmaxForward(out, out, output_allowed_);
      }
    }
  }

  MlpShape shape_;
  std::vector<Layer> layers_;
  VectorS parameters_;
  // Mutable for ApplyPendingZero: a const reader sees the zeros it is owed.
  mutable VectorS gradients_;
  mutable bool zero_pending_ = false;
  std::vector<MatrixS> activations_;  // [0] is the input; [k+1] is layer k's output.
  std::vector<MatrixS> deltas_;       // [k]: dLoss/d(pre-activation of layer k).
  std::vector<uint8_t> output_allowed_;  // SetOutputMask's; empty: all allowed.
  VectorS ball_center_;                  // SetOutputBall's; radius 0: no ball.
  S ball_radius_ = 0;
  MatrixS ball_up_, ball_down_;          // Forward's softmax(z), softmax(-z), for Backward.
  MatrixS ball_scratch_;
  Bf16ProductPacks product_packs_;       // PackBf16Products'; derived, never saved.
  uint64_t version_ = NextParameterVersion();
};

using Mlp = BasicMlp<float>;

// target <- tau * source + (1 - tau) * target, over the flat parameter vectors.
template <class S>
void SoftUpdate(const BasicMlp<S>& source, S tau, BasicMlp<S>& target) {
  target.parameters() = tau * source.parameters() + (S(1) - tau) * target.parameters();
}

// SoftUpdate on entries [begin, begin + count) of two networks' parameter
// vectors, for threads that split it: the caller takes target.parameters()
// (a new version) once, before the threads start.
template <class S>
void SoftUpdateRange(const Vector<S>& source, S tau, Vector<S>& target, Eigen::Index begin, Eigen::Index count) {
  target.segment(begin, count) = tau * source.segment(begin, count) + (S(1) - tau) * target.segment(begin, count);
}

}  // namespace imbue::nn
