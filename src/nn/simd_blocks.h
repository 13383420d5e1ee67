#pragma once
// AVX-512 building blocks shared by the fp32 and bf16 matrix kernels
// (matmul.cc, matmul_bf16.cc): lane masks and a 16 x 16 register transpose.
// Internal to src/nn; only included where __AVX512F__ is defined.

#include <immintrin.h>

#include <algorithm>
#include <stdexcept>
#include <string>

#include <Eigen/Core>

#include "imbue/nn/matmul.h"

namespace imbue::nn::simd {

// The first `rows` of 16 lanes (all for 16 or more, none for 0 or fewer).
inline __mmask16 RowMask(Eigen::Index rows) {
  return rows >= 16 ? __mmask16(0xFFFF) : rows <= 0 ? 0 : __mmask16((1u << rows) - 1);
}

// Transposes a 16 x 16 block held as 16 rows: afterwards rows[j][i] is the
// old rows[i][j]. Three rounds of shuffles: 32-bit pairs, 64-bit pairs, then
// 128-bit lanes.
inline void Transpose16x16(__m512 rows[16]) {
  __m512 pairs[16];
  for (int i = 0; i < 8; ++i) {
    pairs[2 * i] = _mm512_unpacklo_ps(rows[2 * i], rows[2 * i + 1]);
    pairs[2 * i + 1] = _mm512_unpackhi_ps(rows[2 * i], rows[2 * i + 1]);
  }
  // quads[4 i + q], lane L: element 4 L + q of rows 4 i .. 4 i + 3.
  __m512 quads[16];
  for (int i = 0; i < 4; ++i) {
    const __m512d lo = _mm512_castps_pd(pairs[4 * i]), lo2 = _mm512_castps_pd(pairs[4 * i + 2]);
    const __m512d hi = _mm512_castps_pd(pairs[4 * i + 1]), hi2 = _mm512_castps_pd(pairs[4 * i + 3]);
    quads[4 * i + 0] = _mm512_castpd_ps(_mm512_unpacklo_pd(lo, lo2));
    quads[4 * i + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(lo, lo2));
    quads[4 * i + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(hi, hi2));
    quads[4 * i + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(hi, hi2));
  }
  for (int q = 0; q < 4; ++q) {
    const __m512 low_lanes_0 = _mm512_shuffle_f32x4(quads[q], quads[4 + q], 0x44);
    const __m512 high_lanes_0 = _mm512_shuffle_f32x4(quads[q], quads[4 + q], 0xEE);
    const __m512 low_lanes_1 = _mm512_shuffle_f32x4(quads[8 + q], quads[12 + q], 0x44);
    const __m512 high_lanes_1 = _mm512_shuffle_f32x4(quads[8 + q], quads[12 + q], 0xEE);
    rows[q] = _mm512_shuffle_f32x4(low_lanes_0, low_lanes_1, 0x88);
    rows[4 + q] = _mm512_shuffle_f32x4(low_lanes_0, low_lanes_1, 0xDD);
    rows[8 + q] = _mm512_shuffle_f32x4(high_lanes_0, high_lanes_1, 0x88);
    rows[12 + q] = _mm512_shuffle_f32x4(high_lanes_0, high_lanes_1, 0xDD);
  }
}

// Entries [r, r + 16) of column j of a tile (those in mask) through the
// epilogue, whose pointers are already offset to the tile's first entry: the
// bias add, ReLU and positive-output mask of nn::Epilogue, in its order.
inline __m512 FinishEntries(const Epilogue& epilogue, __m512 value, __mmask16 mask, Eigen::Index r, Eigen::Index j) {
  const __m512 zero = _mm512_setzero_ps();
  if (epilogue.bias != nullptr) value = _mm512_add_ps(value, _mm512_maskz_loadu_ps(mask, epilogue.bias + r));
  // max_ps returns its second operand where either is NaN or both are zeros:
  // what std::max(x, 0) and Eigen's cwiseMax(0) give, NaN kept.
  if (epilogue.relu) value = _mm512_max_ps(zero, value);
  if (epilogue.positive != nullptr) {
    const __m512 output = _mm512_maskz_loadu_ps(mask, epilogue.positive + r + j * epilogue.positive_stride);
    value = _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(output, zero, _CMP_GT_OQ), value);
  }
  return value;
}

// What both blocked kernels answer before they pack: operands whose shapes do
// not match (std::invalid_argument, naming the kernel), an empty C, and a zero
// depth (C = 0, or unchanged when accumulating, then the epilogue). True
// when that was the whole product.
inline bool ProductWithoutDepth(const char* kernel, const MatmulOperand& a, const MatmulOperand& b, float* c,
                                Eigen::Index ldc, bool accumulate, const Epilogue& epilogue) {
  const Eigen::Index m = a.op_rows(), n = b.op_cols();
  if (b.op_rows() != a.op_cols() || ldc < m) {
    throw std::invalid_argument(std::string(kernel) + ": operand shapes do not match");
  }
  if (m == 0 || n == 0) return true;
  if (a.op_cols() > 0) return false;
  if (!accumulate) {
    for (Eigen::Index j = 0; j < n; ++j) std::fill(c + j * ldc, c + j * ldc + m, 0.0f);
  }
  if (!epilogue.empty()) ApplyEpilogue(epilogue, c, ldc, m, n);
  return true;
}

// The epilogue as it applies to the tile of C at (row, col).
inline Epilogue TileEpilogue(const Epilogue& epilogue, Eigen::Index row, Eigen::Index col) {
  Epilogue tile = epilogue;
  if (tile.bias != nullptr) tile.bias += row;
  if (tile.positive != nullptr) tile.positive += row + col * tile.positive_stride;
  return tile;
}

}  // namespace imbue::nn::simd
