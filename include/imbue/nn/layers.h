#pragma once
// The layer set of imbue's networks as free functions on Eigen expressions.
// Layout: features along rows, the batch along columns, so x is [in, batch].
// Each backward formula sits as a one-line comment above the code computing it.

#include <cmath>

#include <cstdint>
#include <limits>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "imbue/nn/matmul.h"

namespace imbue::nn {

template <class S>
using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
template <class S>
using Vector = Eigen::Matrix<S, Eigen::Dynamic, 1>;

// True when no entry is infinite or NaN. x * 0 is 0 for every finite x and NaN
// otherwise, and a sum of zeros cannot overflow, so one vectorized sum checks
// the vector; Eigen's allFinite() is a scalar loop, 2.5% of a training run.
template <class X>
bool AllFinite(const Eigen::DenseBase<X>& x) {
  using S = typename X::Scalar;
  return !std::isnan((x.derived().array() * S(0)).sum());
}

// The layer products below take an optional packed_w: W (forward) or W^T
// (input gradient) packed by PackBf16Lhs from W's present values, which a
// bf16 product reads instead of packing W (Multiply).

// y = W x + b        W [out, in], b [out], x [in, B], y [out, B]
template <class W, class B, class X, class Y>
void LinearForward(const W& w, const B& b, const X& x, Y&& y, const Bf16PackedLhs* packed_w = nullptr) {
  Multiply(w, Op::kPlain, x, Op::kPlain, y, /*accumulate=*/false, ProductRole::kForward, {}, packed_w);
  y.colwise() += b;
}

// dW += dy x^T; db += rowsum(dy). With add false, = instead of +=.
template <class DY, class X, class DW, class DB>
void LinearBackwardParams(const DY& dy, const X& x, DW&& dw, DB&& db, bool add = true) {
  Multiply(dy, Op::kPlain, x, Op::kTransposed, dw, /*accumulate=*/add, ProductRole::kWeightGradient);
  if (add) {
    db.noalias() += dy.rowwise().sum();
  } else {
    db.noalias() = dy.rowwise().sum();
  }
}

// dx = W^T dy
template <class W, class DY, class DX>
void LinearBackwardInput(const W& w, const DY& dy, DX&& dx, const Bf16PackedLhs* packed_wt = nullptr) {
  Multiply(w, Op::kTransposed, dy, Op::kPlain, dx, /*accumulate=*/false, ProductRole::kInputGradient, {}, packed_wt);
}

// y = max(x, 0)
template <class X, class Y>
void ReluForward(const X& x, Y&& y) {
  y = x.cwiseMax(typename X::Scalar(0));
}

// dx = dy * [y > 0]; y is the forward output, which is positive exactly where x is.
template <class Y, class DY, class DX>
void ReluBackward(const Y& y, const DY& dy, DX&& dx) {
  using S = typename Y::Scalar;
  dx = (y.array() > S(0)).select(dy.array(), S(0)).matrix();
}

// y_j = exp(x_j - max x) / sum_k exp(x_k - max x), per column.
template <class X, class Y>
void SoftmaxForward(const X& x, Y&& y) {
  for (Eigen::Index b = 0; b < x.cols(); ++b) {
    const auto column_max = x.col(b).maxCoeff();
    y.col(b) = (x.col(b).array() - column_max).exp().matrix();
    y.col(b) /= y.col(b).sum();
  }
}

// The softmax over the allowed rows only (allowed[j] != 0): the others are
// exactly 0. The backward pass is SoftmaxBackward's: with y_j = 0 a masked
// row gets no gradient, and the allowed rows' Jacobian is that of the
// softmax over them.
template <class X, class Y>
void MaskedSoftmaxForward(const X& x, Y&& y, const std::vector<uint8_t>& allowed) {
  using S = typename std::decay_t<Y>::Scalar;
  for (Eigen::Index b = 0; b < x.cols(); ++b) {
    S column_max = -std::numeric_limits<S>::infinity();
    for (Eigen::Index j = 0; j < x.rows(); ++j) {
      if (allowed[j]) column_max = std::max(column_max, static_cast<S>(x(j, b)));
    }
    S sum = 0;
    for (Eigen::Index j = 0; j < x.rows(); ++j) {
      const S e = allowed[j] ? std::exp(static_cast<S>(x(j, b)) - column_max) : S(0);
      y(j, b) = e;
      sum += e;
    }
    y.col(b) /= sum;
  }
}

// dx = y * (dy - <dy, y>), per column; the softmax Jacobian is diag(y) - y y^T.
template <class Y, class DY, class DX>
void SoftmaxBackward(const Y& y, const DY& dy, DX&& dx) {
  for (Eigen::Index b = 0; b < y.cols(); ++b) {
    const auto inner = y.col(b).dot(dy.col(b));
    dx.col(b) = (y.col(b).array() * (dy.col(b).array() - inner)).matrix();
  }
}

// y = max(W x + b, 0): a hidden layer, its bias and ReLU applied as the
// product stores each entry (nn::Epilogue), the same bits as LinearForward
// then ReluForward.
template <class W, class B, class X, class Y>
void LinearReluForward(const W& w, const B& b, const X& x, Y&& y, const Bf16PackedLhs* packed_w = nullptr) {
  if constexpr (std::is_same_v<typename std::decay_t<Y>::Scalar, float>) {
    Epilogue epilogue;
    epilogue.bias = b.data();
    epilogue.relu = true;
    Multiply(w, Op::kPlain, x, Op::kPlain, y, /*accumulate=*/false, ProductRole::kForward, epilogue, packed_w);
  } else {
    LinearForward(w, b, x, y);
    ReluForward(y, y);
  }
}

// dx = (W^T dy) * [y > 0]: the input gradient of a layer whose input y is a
// ReLU's output, masked as the product stores it; the same bits as
// LinearBackwardInput then ReluBackward.
template <class W, class DY, class Y, class DX>
void LinearBackwardInputRelu(const W& w, const DY& dy, const Y& y, DX&& dx, const Bf16PackedLhs* packed_wt = nullptr) {
  if constexpr (std::is_same_v<typename std::decay_t<DX>::Scalar, float>) {
    Epilogue epilogue;
    epilogue.positive = y.data();
    epilogue.positive_stride = y.outerStride();
    Multiply(w, Op::kTransposed, dy, Op::kPlain, dx, /*accumulate=*/false, ProductRole::kInputGradient, epilogue,
             packed_wt);
  } else {
    LinearBackwardInput(w, dy, dx);
    ReluBackward(y, dx, dx);
  }
}

}  // namespace imbue::nn
