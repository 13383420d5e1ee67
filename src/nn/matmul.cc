#include "imbue/nn/matmul.h"

#if defined(_OPENMP)
#include <omp.h>
#endif

#include <algorithm>
#include <array>
#include <atomic>
#include <cstring>
#include <stdexcept>
#include <utility>
#include <vector>

#if defined(__AVX512F__)
#include <immintrin.h>

#include "simd_blocks.h"
#endif

namespace imbue::nn {
namespace {

#if defined(__AVX512F__)
constexpr bool kBlockedBuilt = true;
#else
constexpr bool kBlockedBuilt = false;
#endif

// Per thread, so that two trainers in one process (bindings, in-process
// sweeps) each run on their own kernel. Constant-initialized: no allocation.
thread_local MatmulKernel current_kernel = kBlockedBuilt ? MatmulKernel::kBlocked : MatmulKernel::kEigen;
thread_local ProductRoles current_bf16_roles = kDefaultBf16Roles;

}  // namespace

bool BlockedMatmulAvailable() { return kBlockedBuilt; }

const char* MatmulKernelName(MatmulKernel kernel) {
  switch (kernel) {
    case MatmulKernel::kEigen: return "eigen";
    case MatmulKernel::kBlocked: return "blocked";
    case MatmulKernel::kBf16: return "bf16";
  }
  return "eigen";
}

bool IsMatmulKernelName(const std::string& name) {
  for (MatmulKernel kernel : kMatmulKernels) {
    if (name == MatmulKernelName(kernel)) return true;
  }
  return false;
}

MatmulKernel DefaultMatmulKernel() { return kBlockedBuilt ? MatmulKernel::kBlocked : MatmulKernel::kEigen; }

void SetMatmulKernel(MatmulKernel kernel) {
  if (kernel == MatmulKernel::kBlocked && !BlockedMatmulAvailable()) {
    throw std::invalid_argument("the blocked matrix kernel needs a build for a CPU with AVX-512 (IMBUE_NATIVE=ON)");
  }
  if (kernel == MatmulKernel::kBf16 && !Bf16MatmulAvailable()) {
    throw std::invalid_argument(
        "the bf16 matrix kernel needs a build for a CPU with AVX512-BF16 (IMBUE_NATIVE=ON on such a machine)");
  }
  current_kernel = kernel;
}

MatmulKernel CurrentMatmulKernel() { return current_kernel; }

const char* ProductRoleName(ProductRole role) {
  switch (role) {
    case ProductRole::kForward: return "forward";
    case ProductRole::kInputGradient: return "input_gradient";
    case ProductRole::kWeightGradient: return "weight_gradient";
    case ProductRole::kAct: return "act";
  }
  return "?";
}

bool ParseProductRole(const std::string& name, ProductRole* role) {
  for (ProductRole r : kProductRoles) {
    if (name == ProductRoleName(r)) {
      *role = r;
      return true;
    }
  }
  return false;
}

void SetBf16Roles(ProductRoles roles) { current_bf16_roles = roles & kAllProductRoles; }

ProductRoles CurrentBf16Roles() { return current_bf16_roles; }

int CurrentEigenThreads() {
#if defined(_OPENMP)
  return omp_get_max_threads();
#else
  return 1;
#endif
}

void SetEigenThreads(int threads) {
#if defined(_OPENMP)
  // Reading first: a thread's first omp_set_num_threads allocates its ICVs,
  // and most calls change nothing.
  if (omp_get_max_threads() != threads) omp_set_num_threads(threads);
#else
  (void)threads;
#endif
}

// The separate passes of layers.h, one vectorized pass per operation, so
// that Eigen's path (and the one-column path) keep their speed and bits.
void ApplyEpilogue(const Epilogue& epilogue, float* c, Eigen::Index ldc, Eigen::Index rows, Eigen::Index cols) {
  using Strided = Eigen::Map<Eigen::MatrixXf, 0, Eigen::OuterStride<>>;
  using ConstStrided = Eigen::Map<const Eigen::MatrixXf, 0, Eigen::OuterStride<>>;
  Strided result(c, rows, cols, Eigen::OuterStride<>(ldc));
  if (epilogue.bias != nullptr) result.colwise() += Eigen::Map<const Eigen::VectorXf>(epilogue.bias, rows);
  if (epilogue.relu) result = result.cwiseMax(0.0f);
  if (epilogue.positive != nullptr) {
    const ConstStrided positive(epilogue.positive, rows, cols, Eigen::OuterStride<>(epilogue.positive_stride));
    result = (positive.array() > 0.0f).select(result.array(), 0.0f).matrix();
  }
}

ScopedCompute::ScopedCompute(const ComputeSettings& settings)
    : previous_{CurrentMatmulKernel(), CurrentEigenThreads(), CurrentBf16Roles()} {
  SetMatmulKernel(settings.kernel);
  SetEigenThreads(settings.threads);
  SetBf16Roles(settings.bf16_roles);
}

ScopedCompute::~ScopedCompute() {
  current_kernel = previous_.kernel;
  current_bf16_roles = previous_.bf16_roles;
  SetEigenThreads(previous_.threads);
}

#if defined(__AVX512F__)
namespace {

using simd::RowMask;
using simd::Transpose16x16;

using Index = Eigen::Index;

// A 32 x 12 tile of C lives in 24 of the 32 zmm registers while the kernel
// walks the depth: per step two loads of A, twelve broadcasts of B, 24 FMAs,
// which keeps both of Zen 5's 512-bit FMA pipes busy (about 200 GFLOP/s on
// cache-resident panels, near the core's peak).
constexpr Index kTileRows = 32;
constexpr Index kTileCols = 12;
// Depth and row blocks: a packed 128 x 256 block of A (128 KB) stays in L2
// while a 256 x 12 panel of B (12 KB) stays in L1; measured best among
// depths 128-384 and row blocks 64-256 on the update's shapes.
constexpr Index kDepthBlock = 256;
constexpr Index kRowBlock = 128;

// Writes the transpose of `count` stored vectors of `depth` contiguous floats
// (source(v) + k, v < count <= 16) as depth rows of `width` floats at
// target + k * stride: target[k * stride + v] = source(v)[k], zero for
// count <= v < width. 16 x 16 blocks go through registers, so every read is
// contiguous and every write a vector.
template <class Source>
void TransposeInto(Source source, Index count, Index depth, float* target, Index stride, Index width) {
  const __mmask16 width_mask = RowMask(width);
  for (Index k0 = 0; k0 < depth; k0 += 16) {
    const Index steps = std::min<Index>(16, depth - k0);
    const __mmask16 step_mask = RowMask(steps);
    __m512 block[16];
    for (Index v = 0; v < 16; ++v) {
      block[v] = v < count ? _mm512_maskz_loadu_ps(step_mask, source(v) + k0) : _mm512_setzero_ps();
    }
    Transpose16x16(block);
    for (Index k = 0; k < steps; ++k) _mm512_mask_storeu_ps(target + (k0 + k) * stride, width_mask, block[k]);
  }
}

Index RoundUp(Index value, Index multiple) { return (value + multiple - 1) / multiple * multiple; }

// Rows [row0, row0 + rows) x depth [k0, k0 + depth) of op(A), as panels of
// kTileRows rows: panel p holds depth steps of kTileRows consecutive rows,
// zero past the last row, so the kernel needs no row test inside its loop.
void PackLhs(const MatmulOperand& a, Index row0, Index rows, Index k0, Index depth, float* out) {
  if (!a.transposed) {
    // A depth step of the block is one contiguous run of a column, read whole
    // and dealt to the panels 16 rows at a time: a panel at a time would read
    // each column in short runs at a stride, which the prefetcher follows badly.
    for (Index k = 0; k < depth; ++k) {
      const float* source = a.data + row0 + (k0 + k) * a.outer_stride;
      for (Index r = 0; r < RoundUp(rows, kTileRows); r += 16) {
        float* panel = out + (r / kTileRows) * kTileRows * depth;
        _mm512_storeu_ps(panel + k * kTileRows + r % kTileRows, _mm512_maskz_loadu_ps(RowMask(rows - r), source + r));
      }
    }
    return;
  }
  for (Index p = 0; p < rows; p += kTileRows) {
    const Index valid = std::min(kTileRows, rows - p);
    float* panel = out + p * depth;
    // Row r of op(A) is column r of the stored matrix: contiguous in depth.
    for (Index half = 0; half < kTileRows; half += 16) {
      const auto column = [&](Index v) { return a.data + k0 + (row0 + p + half + v) * a.outer_stride; };
      TransposeInto(column, std::clamp<Index>(valid - half, 0, 16), depth, panel + half, kTileRows, 16);
    }
  }
}

// Depth [k0, k0 + depth) x columns [col0, col0 + cols) of op(B), as panels of
// kTileCols columns, zero past the last column.
void PackRhs(const MatmulOperand& b, Index k0, Index depth, Index col0, Index cols, float* out) {
  for (Index p = 0; p < cols; p += kTileCols) {
    const Index valid = std::min(kTileCols, cols - p);
    float* panel = out + p * depth;
    if (b.transposed) {
      // Column j of op(B) is row j of the stored matrix: a depth step is contiguous.
      const __mmask16 mask = RowMask(valid);
      for (Index k = 0; k < depth; ++k) {
        const float* source = b.data + (col0 + p) + (k0 + k) * b.outer_stride;
        _mm512_mask_storeu_ps(panel + k * kTileCols, RowMask(kTileCols), _mm512_maskz_loadu_ps(mask, source));
      }
    } else {
      const auto column = [&](Index v) { return b.data + k0 + (col0 + p + v) * b.outer_stride; };
      TransposeInto(column, valid, depth, panel, kTileCols, kTileCols);
    }
  }
}

// C[rows, cols] (+)= packed A panel [32, depth] x B panel [depth, 12].
// Only the valid rows and columns of C are read or written. kLowerHalf off
// computes only the panel's first 16 rows, for a last panel of at most 16
// (a 200-row layer ends in 8): half the FMAs where the rest would be padding.
// B is read where it lies, as kColumnsContiguous says: element (k, j) at
// rhs[k + j * rhs_stride] (a plain matrix) or rhs[k * rhs_stride + j] (a
// transposed one, or a packed panel with stride 12). A 12-column panel of
// depth 256 is 12 KB and stays in L1 while the kernel walks the row panels,
// so packing B would only copy it.
// A non-null epilogue (offset to this tile) finishes each entry as it is stored.
// kCols < 12 serves a product's last, narrower column panel, which would
// otherwise compute zeros; a column's sums do not depend on its neighbours'.
template <bool kAccumulate, bool kLowerHalf, bool kColumnsContiguous, int kCols = kTileCols>
void Tile(Index depth, const float* __restrict lhs, const float* __restrict rhs, Index rhs_stride, float* c,
          Index ldc, Index rows, Index cols, const Epilogue* epilogue) {
  __m512 upper[kCols];
  __m512 lower[kCols];
#pragma GCC unroll 12
  for (Index j = 0; j < kCols; ++j) {
    upper[j] = _mm512_setzero_ps();
    lower[j] = _mm512_setzero_ps();
  }
  for (Index k = 0; k < depth; ++k) {
    const __m512 a_upper = _mm512_loadu_ps(lhs + k * kTileRows);
    const __m512 a_lower = kLowerHalf ? _mm512_loadu_ps(lhs + k * kTileRows + 16) : _mm512_setzero_ps();
#pragma GCC unroll 12
    for (Index j = 0; j < kCols; ++j) {
      const __m512 b = _mm512_set1_ps(kColumnsContiguous ? rhs[k + j * rhs_stride] : rhs[k * rhs_stride + j]);
      upper[j] = _mm512_fmadd_ps(a_upper, b, upper[j]);
      if constexpr (kLowerHalf) lower[j] = _mm512_fmadd_ps(a_lower, b, lower[j]);
    }
  }
  const __mmask16 upper_mask = RowMask(rows);
  const __mmask16 lower_mask = RowMask(rows - 16);
  // Unrolled to constant indices, so the accumulators stay registers: a
  // loop to the run-time `cols` made them a stack array, zeroed by two
  // memset calls per tile (3-5% of a product's time).
#pragma GCC unroll 12
  for (Index j = 0; j < kCols; ++j) {
    if (j == cols) break;
    float* column = c + j * ldc;
    if constexpr (kAccumulate) {
      upper[j] = _mm512_add_ps(_mm512_maskz_loadu_ps(upper_mask, column), upper[j]);
    }
    if (epilogue != nullptr) upper[j] = simd::FinishEntries(*epilogue, upper[j], upper_mask, 0, j);
    _mm512_mask_storeu_ps(column, upper_mask, upper[j]);
    if constexpr (kLowerHalf) {
      if constexpr (kAccumulate) {
        lower[j] = _mm512_add_ps(_mm512_maskz_loadu_ps(lower_mask, column + 16), lower[j]);
      }
      if (epilogue != nullptr) lower[j] = simd::FinishEntries(*epilogue, lower[j], lower_mask, 16, j);
      _mm512_mask_storeu_ps(column + 16, lower_mask, lower[j]);
    }
  }
}

using TileFn = void (*)(Index, const float*, const float*, Index, float*, Index, Index, Index, const Epilogue*);

template <bool kColumnsContiguous, int kCols = kTileCols>
TileFn TileFor(bool accumulate, Index rows) {
  if (rows > 16) {
    return accumulate ? &Tile<true, true, kColumnsContiguous, kCols> : &Tile<false, true, kColumnsContiguous, kCols>;
  }
  return accumulate ? &Tile<true, false, kColumnsContiguous, kCols> : &Tile<false, false, kColumnsContiguous, kCols>;
}

// The packed last panel's tile: the narrowest of 4, 8 and 12 columns that holds `cols`.
TileFn PackedPanelTileFor(bool accumulate, Index rows, Index cols) {
  if (cols <= 4) return TileFor<false, 4>(accumulate, rows);
  if (cols <= 8) return TileFor<false, 8>(accumulate, rows);
  return TileFor<false>(accumulate, rows);
}

// Packing buffers per thread, 64-byte aligned; they grow to the largest shape
// seen and are then reused.
struct PackBuffers {
  std::vector<float, Eigen::aligned_allocator<float>> lhs;
  std::vector<float, Eigen::aligned_allocator<float>> rhs;
};

PackBuffers& ThreadPackBuffers() {
  thread_local PackBuffers buffers;
  return buffers;
}

// y[16 kVectors rows] (+)= A[those rows, depth] x, A plain with column
// stride lda; the last vector's rows are masked. One FMA per vector and depth
// step: up to 16 vectors keep both FMA pipes busy and every load a full line,
// where the general kernel would pad one column to twelve. With few vectors
// (an output layer of 3 rows) one accumulator per vector would wait on the
// FMA latency every step, so kChains accumulators take alternate depth steps
// and are summed at the end, always in the same order.
template <int kVectors>
void MatrixVectorRows(const float* a, Index lda, Index depth, const float* x, float* y, __mmask16 last_mask,
                      bool accumulate) {
  constexpr int kChains = kVectors >= 8 ? 1 : kVectors >= 4 ? 2 : 4;
  __m512 sums[kChains][kVectors];
  for (int chain = 0; chain < kChains; ++chain) {
    for (int v = 0; v < kVectors; ++v) sums[chain][v] = _mm512_setzero_ps();
  }
  const auto step = [&](Index k, __m512* chain_sums) {
    const float* column = a + k * lda;
    const __m512 xk = _mm512_set1_ps(x[k]);
#pragma GCC unroll 16
    for (int v = 0; v < kVectors - 1; ++v) {
      chain_sums[v] = _mm512_fmadd_ps(_mm512_loadu_ps(column + 16 * v), xk, chain_sums[v]);
    }
    chain_sums[kVectors - 1] = _mm512_fmadd_ps(_mm512_maskz_loadu_ps(last_mask, column + 16 * (kVectors - 1)), xk,
                                               chain_sums[kVectors - 1]);
  };
  Index k = 0;
  for (; k + kChains <= depth; k += kChains) {
#pragma GCC unroll 4
    for (int chain = 0; chain < kChains; ++chain) step(k + chain, sums[chain]);
  }
  for (int chain = 0; k < depth; ++k, ++chain) step(k, sums[chain]);
  for (int v = 0; v < kVectors; ++v) {
    __m512 value = sums[0][v];
    if constexpr (kChains == 2) value = _mm512_add_ps(value, sums[1][v]);
    if constexpr (kChains == 4) {
      value = _mm512_add_ps(_mm512_add_ps(value, sums[1][v]), _mm512_add_ps(sums[2][v], sums[3][v]));
    }
    const __mmask16 mask = v == kVectors - 1 ? last_mask : __mmask16(0xFFFF);
    if (accumulate) value = _mm512_add_ps(_mm512_maskz_loadu_ps(mask, y + 16 * v), value);
    _mm512_mask_storeu_ps(y + 16 * v, mask, value);
  }
}

using MatrixVectorFn = void (*)(const float*, Index, Index, const float*, float*, __mmask16, bool);

template <int... kCounts>
constexpr auto MatrixVectorTable(std::integer_sequence<int, kCounts...>) {
  return std::array<MatrixVectorFn, sizeof...(kCounts)>{&MatrixVectorRows<kCounts + 1>...};
}

constexpr Index kMatrixVectorMaxVectors = 16;
constexpr auto kMatrixVectorKernels = MatrixVectorTable(std::make_integer_sequence<int, kMatrixVectorMaxVectors>());

// y [m] (+)= A [m, depth] x for more rows than registers hold: one pass
// down the columns of A, which the prefetcher streams, with the sums in an L1
// buffer instead of registers. Chunks of 16 vectors instead read A in short
// runs at a stride, and a 700-wide actor's batch-1 step took 28.0 us that way
// against 25.0 us streamed (median of 5 alternating runs), since its 2 MB of
// weights come from L3 at every rollout step.
void MatrixVectorStreaming(const float* a, Index lda, Index m, Index depth, const float* x, float* y,
                           bool accumulate) {
  thread_local std::vector<float, Eigen::aligned_allocator<float>> sums;
  const Index vectors = (m + 15) / 16;
  if (static_cast<Index>(sums.size()) < 16 * vectors) sums.resize(16 * vectors);
  float* s = sums.data();
  std::fill(s, s + 16 * vectors, 0.0f);
  const __mmask16 last_mask = RowMask(m - 16 * (vectors - 1));
  for (Index k = 0; k < depth; ++k) {
    const float* column = a + k * lda;
    const __m512 xk = _mm512_set1_ps(x[k]);
    for (Index v = 0; v + 1 < vectors; ++v) {
      _mm512_store_ps(s + 16 * v, _mm512_fmadd_ps(_mm512_loadu_ps(column + 16 * v), xk, _mm512_load_ps(s + 16 * v)));
    }
    const Index v = vectors - 1;
    _mm512_store_ps(s + 16 * v,
                    _mm512_fmadd_ps(_mm512_maskz_loadu_ps(last_mask, column + 16 * v), xk, _mm512_load_ps(s + 16 * v)));
  }
  for (Index v = 0; v < vectors; ++v) {
    const __mmask16 mask = v == vectors - 1 ? last_mask : __mmask16(0xFFFF);
    __m512 value = _mm512_load_ps(s + 16 * v);
    if (accumulate) value = _mm512_add_ps(_mm512_maskz_loadu_ps(mask, y + 16 * v), value);
    _mm512_mask_storeu_ps(y + 16 * v, mask, value);
  }
}

// y [m] (+)= A [m, depth] x: in registers up to 16 vectors (256 rows),
// streamed above.
void MatrixVector(const float* a, Index lda, Index m, Index depth, const float* x, float* y, bool accumulate) {
  const Index vectors = (m + 15) / 16;
  if (vectors > kMatrixVectorMaxVectors) {
    MatrixVectorStreaming(a, lda, m, depth, x, y, accumulate);
    return;
  }
  const __mmask16 last_mask = RowMask(m - 16 * (vectors - 1));
  kMatrixVectorKernels[vectors - 1](a, lda, depth, x, y, last_mask, accumulate);
}

}  // namespace

void BlockedMatmul(const MatmulOperand& a, const MatmulOperand& b, float* c, Index ldc, bool accumulate,
                   const Epilogue& epilogue) {
  if (simd::ProductWithoutDepth("BlockedMatmul", a, b, c, ldc, accumulate, epilogue)) return;
  const Index m = a.op_rows();
  const Index n = b.op_cols();
  const Index depth = a.op_cols();
  if (n == 1 && !a.transposed && !b.transposed) {
    MatrixVector(a.data, a.outer_stride, m, depth, b.data, c, accumulate);
    if (!epilogue.empty()) ApplyEpilogue(epilogue, c, ldc, m, 1);
    return;
  }
  PackBuffers& buffers = ThreadPackBuffers();
  const Index depth_block = std::min(kDepthBlock, depth);
  const Index lhs_size = RoundUp(std::min(kRowBlock, m), kTileRows) * depth_block;
  const Index rhs_size = kTileCols * depth_block;
  if (static_cast<Index>(buffers.lhs.size()) < lhs_size) buffers.lhs.resize(lhs_size);
  if (static_cast<Index>(buffers.rhs.size()) < rhs_size) buffers.rhs.resize(rhs_size);
  float* packed_lhs = buffers.lhs.data();
  float* packed_rhs = buffers.rhs.data();
  // Full 12-column panels of B are read in place; a last, narrower one is
  // packed with zero padding so that the kernel never reads past B.
  const Index full_cols = n / kTileCols * kTileCols;

  // Every element of C sums its depth blocks in order, each block from zero:
  // the same order whatever the thread, so results repeat bit for bit.
  for (Index k0 = 0; k0 < depth; k0 += depth_block) {
    const Index steps = std::min(depth_block, depth - k0);
    if (full_cols < n) PackRhs(b, k0, steps, full_cols, n - full_cols, packed_rhs);
    const bool add = accumulate || k0 > 0;
    // The epilogue finishes each entry as its last depth block is stored.
    const bool finish = !epilogue.empty() && k0 + depth_block >= depth;
    for (Index row0 = 0; row0 < m; row0 += kRowBlock) {
      const Index rows = std::min(kRowBlock, m - row0);
      PackLhs(a, row0, rows, k0, steps, packed_lhs);
      for (Index jp = 0; jp < n; jp += kTileCols) {
        const Index tile_cols = std::min(kTileCols, n - jp);
        for (Index ip = 0; ip < rows; ip += kTileRows) {
          const Index tile_rows = std::min(kTileRows, rows - ip);
          const float* lhs = packed_lhs + ip * steps;
          float* tile = c + (row0 + ip) + jp * ldc;
          const Epilogue tile_epilogue = simd::TileEpilogue(epilogue, row0 + ip, jp);
          const Epilogue* ends = finish ? &tile_epilogue : nullptr;
          if (jp >= full_cols) {
            PackedPanelTileFor(add, tile_rows, tile_cols)(steps, lhs, packed_rhs, kTileCols, tile, ldc, tile_rows,
                                                          tile_cols, ends);
          } else if (b.transposed) {
            TileFor<false>(add, tile_rows)(steps, lhs, b.data + jp + k0 * b.outer_stride, b.outer_stride, tile, ldc,
                                           tile_rows, tile_cols, ends);
          } else {
            TileFor<true>(add, tile_rows)(steps, lhs, b.data + k0 + jp * b.outer_stride, b.outer_stride, tile, ldc,
                                          tile_rows, tile_cols, ends);
          }
        }
      }
    }
  }
}

#else

void BlockedMatmul(const MatmulOperand&, const MatmulOperand&, float*, Eigen::Index, bool, const Epilogue&) {
  throw std::invalid_argument("the blocked matrix kernel needs a build for a CPU with AVX-512 (IMBUE_NATIVE=ON)");
}

#endif

}  // namespace imbue::nn
