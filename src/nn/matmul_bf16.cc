// The bf16 matrix kernel: op(A) and op(B) rounded to bfloat16 as they are
// packed, products summed in fp32 by AVX512-BF16's vdpbf16ps, which takes two
// depth steps per instruction where an fp32 FMA takes one.
//
// Its layout follows the fp32 blocked kernel (matmul.cc): 32 x 12 tiles of C
// in 24 zmm registers, op(A) packed into 32-row panels, op(B) into 12-column
// panels. What differs is that a panel's unit is a pair of depth steps: a
// 32-bit word holding the bf16 of step 2q in its low half and of step 2q + 1
// in its high half, which is what vdpbf16ps multiplies lane by lane. B is
// always packed (the fp32 kernel reads it in place), since it must be
// converted; all of a depth block's columns are packed once, before the row
// blocks walk over them.

#include <algorithm>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "imbue/nn/matmul.h"

#if defined(__AVX512BF16__)
#include <immintrin.h>

#include "simd_blocks.h"
#endif

namespace imbue::nn {

// A stored column's pack is written by the pair of depth steps (2 columns) of
// a plain operand, and by the 16-row half panel of a transposed one. Builds
// without bf16 answer it too, so that a caller can size its steps alike.
Eigen::Index Bf16LhsColumnUnit(bool transposed) { return transposed ? 16 : 2; }

#if defined(__AVX512BF16__)
namespace {

using Index = Eigen::Index;
using simd::RowMask;
using simd::Transpose16x16;

constexpr Index kTileRows = 32;
constexpr Index kTileCols = 12;
// In depth steps: 256 pairs. A packed 128-row block of A is then 128 KB, as
// the fp32 kernel's 128 x 256 floats, and a 12-column panel of B 12 KB.
constexpr Index kDepthBlock = 512;
constexpr Index kRowBlock = 128;

Index RoundUp(Index value, Index multiple) { return (value + multiple - 1) / multiple * multiple; }
Index Pairs(Index depth) { return (depth + 1) / 2; }

// 16 lanes of two depth steps as 16 words: bf16(even) low, bf16(odd) high.
// The conversion rounds to nearest even (vcvtneps2bf16).
inline __m512i PairWords(__m512 even, __m512 odd) {
  const __m512i low = _mm512_cvtepu16_epi32(reinterpret_cast<__m256i>(_mm512_cvtneps_pbh(even)));
  const __m512i high = _mm512_cvtepu16_epi32(reinterpret_cast<__m256i>(_mm512_cvtneps_pbh(odd)));
  return _mm512_or_si512(low, _mm512_slli_epi32(high, 16));
}

// Up to 32 contiguous depth steps (masked past `steps`, zero there) as 16
// words in depth order: word w holds steps 2w and 2w + 1.
inline __m512 ContiguousPairs(const float* source, Index steps) {
  const __m512 first = _mm512_maskz_loadu_ps(RowMask(steps), source);
  const __m512 second = _mm512_maskz_loadu_ps(RowMask(steps - 16), source + 16);
  // vcvtne2ps2bf16 puts its second operand's 16 values first.
  return reinterpret_cast<__m512>(_mm512_cvtne2ps_pbh(second, first));
}

// Writes `count` (<= 16) stored vectors of `depth` contiguous floats
// (source(v) + k) as pair rows: target[q * stride + v] holds steps 2q and
// 2q + 1 of vector v, for v < width (zero for count <= v < width).
// kStream writes with streaming stores; it needs a width of 16 and aligned rows.
template <bool kStream = false, class Source>
void PairTransposeInto(Source source, Index count, Index depth, uint32_t* target, Index stride, Index width) {
  // A streaming store writes a whole line: narrower rows would overwrite their neighbours.
  if (kStream && width != 16) throw std::logic_error("PairTransposeInto: streaming stores need rows 16 words wide");
  const __mmask16 width_mask = RowMask(width);
  for (Index k0 = 0; k0 < depth; k0 += 32) {
    const Index steps = std::min<Index>(32, depth - k0);
    __m512 block[16];
    for (Index v = 0; v < 16; ++v) block[v] = v < count ? ContiguousPairs(source(v) + k0, steps) : _mm512_setzero_ps();
    Transpose16x16(block);
    for (Index w = 0; w < Pairs(steps); ++w) {
      float* line = reinterpret_cast<float*>(target + (k0 / 2 + w) * stride);
      if constexpr (kStream) {
        _mm512_stream_ps(line, block[w]);
      } else {
        _mm512_mask_storeu_ps(line, width_mask, block[w]);
      }
    }
  }
}

// Which stored columns of A a pack reads, [first, last): all of them for a
// product; those an update step has just finished for PackBf16LhsColumns.
// Each end is a multiple of Bf16LhsColumnUnit or at or past A's last column.
struct ColumnRange {
  Index first = 0;
  Index last = std::numeric_limits<Index>::max();
};

// Rows [row0, row0 + rows) x depth [k0, k0 + depth) of op(A) as 32-row
// panels of pair words: panel p holds Pairs(depth) x 32 words, zero past the
// last row and, for an odd depth, in the last pair's high halves. Only the
// words that come from stored columns in `part` are written; with streaming
// stores where kStream (PackLhsPart says when).
template <bool kStream = false>
__attribute__((always_inline)) inline void PackLhs(const MatmulOperand& a, Index row0, Index rows, Index k0,
                                                   Index depth, uint32_t* out, ColumnRange part = {}) {
  const Index pairs = Pairs(depth);
  if (!a.transposed) {
    // Depth step k is stored column k: a contiguous run of it. Two columns'
    // runs, read whole, are paired and dealt to the panels 16 rows at a time
    // (as the fp32 kernel's PackLhs, for the prefetcher's sake).
    const Index q_begin = std::clamp<Index>((part.first - k0) / 2, 0, pairs);
    const Index q_end = std::clamp<Index>((std::min(part.last, k0 + depth) - k0 + 1) / 2, 0, pairs);
    for (Index q = q_begin; q < q_end; ++q) {
      const float* even_column = a.data + row0 + (k0 + 2 * q) * a.outer_stride;
      const bool has_odd = 2 * q + 1 < depth;
      for (Index r = 0; r < RoundUp(rows, kTileRows); r += 16) {
        const __mmask16 mask = RowMask(rows - r);
        const __m512 even = _mm512_maskz_loadu_ps(mask, even_column + r);
        const __m512 odd =
            has_odd ? _mm512_maskz_loadu_ps(mask, even_column + a.outer_stride + r) : _mm512_setzero_ps();
        uint32_t* panel = out + (r / kTileRows) * kTileRows * pairs;
        if constexpr (kStream) {
          _mm512_stream_si512(reinterpret_cast<__m512i*>(panel + q * kTileRows + r % kTileRows), PairWords(even, odd));
        } else {
          _mm512_storeu_si512(panel + q * kTileRows + r % kTileRows, PairWords(even, odd));
        }
      }
    }
    return;
  }
  for (Index p = 0; p < rows; p += kTileRows) {
    const Index valid = std::min(kTileRows, rows - p);
    uint32_t* panel = out + p * pairs;
    for (Index half = 0; half < kTileRows; half += 16) {
      // Row r of op(A) is stored column r: contiguous in depth. Rows past
      // the last (zero) belong to the part that ends the matrix.
      const Index first_row = row0 + p + half;
      if (first_row < part.first || (first_row >= part.last && part.last < a.cols)) continue;
      const auto row = [&](Index v) { return a.data + k0 + (first_row + v) * a.outer_stride; };
      PairTransposeInto<kStream>(row, std::clamp<Index>(valid - half, 0, 16), depth, panel + half, kTileRows, 16);
    }
  }
}

// Depth [k0, k0 + depth) x every column of op(B) as 12-column panels of pair
// words: panel p holds Pairs(depth) x 12 words, zero past the last column.
void PackRhs(const MatmulOperand& b, Index k0, Index depth, Index cols, uint32_t* out) {
  const Index pairs = Pairs(depth);
  for (Index p = 0; p < cols; p += kTileCols) {
    const Index valid = std::min(kTileCols, cols - p);
    uint32_t* panel = out + p * pairs;
    if (b.transposed) {
      // Column j of op(B) is row j of the stored matrix: a depth step's columns are contiguous.
      const __mmask16 mask = RowMask(valid);
      const float* step = b.data + p + k0 * b.outer_stride;
      for (Index q = 0; q < pairs; ++q) {
        const __m512 even = _mm512_maskz_loadu_ps(mask, step + 2 * q * b.outer_stride);
        const __m512 odd = 2 * q + 1 < depth ? _mm512_maskz_loadu_ps(mask, step + (2 * q + 1) * b.outer_stride)
                                             : _mm512_setzero_ps();
        _mm512_mask_storeu_epi32(panel + q * kTileCols, RowMask(kTileCols), PairWords(even, odd));
      }
    } else {
      const auto column = [&](Index v) { return b.data + k0 + (p + v) * b.outer_stride; };
      PairTransposeInto(column, valid, depth, panel, kTileCols, kTileCols);
    }
  }
}

// C[rows, cols] (+)= packed A panel [32, pairs] x packed B panel [pairs, 12]:
// per pair, two loads of A, kCols broadcasts of B, 2 kCols vdpbf16ps.
// kLowerHalf off computes only the first 16 rows, as in the fp32 kernel;
// kCols < 12 serves a product's last, narrower column panel (paper-dual's
// batch of 256 leaves 4 of 12), which would otherwise compute zeros. A column's
// sums do not depend on its neighbours', so the bits are the same.
template <bool kAccumulate, bool kLowerHalf, int kCols>
void Tile(Index pairs, const uint32_t* __restrict lhs, const uint32_t* __restrict rhs, float* c, Index ldc,
          Index rows, Index cols, const Epilogue* epilogue) {
  __m512 upper[kCols];
  __m512 lower[kCols];
#pragma GCC unroll 12
  for (Index j = 0; j < kCols; ++j) {
    upper[j] = _mm512_setzero_ps();
    lower[j] = _mm512_setzero_ps();
  }
  for (Index q = 0; q < pairs; ++q) {
    const __m512bh a_upper = reinterpret_cast<__m512bh>(_mm512_loadu_si512(lhs + q * kTileRows));
    const __m512bh a_lower = reinterpret_cast<__m512bh>(
        kLowerHalf ? _mm512_loadu_si512(lhs + q * kTileRows + 16) : _mm512_setzero_si512());
#pragma GCC unroll 12
    for (Index j = 0; j < kCols; ++j) {
      const __m512bh b = reinterpret_cast<__m512bh>(_mm512_set1_epi32(static_cast<int>(rhs[q * kTileCols + j])));
      upper[j] = _mm512_dpbf16_ps(upper[j], a_upper, b);
      if constexpr (kLowerHalf) lower[j] = _mm512_dpbf16_ps(lower[j], a_lower, b);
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
    if constexpr (kAccumulate) upper[j] = _mm512_add_ps(_mm512_maskz_loadu_ps(upper_mask, column), upper[j]);
    if (epilogue != nullptr) upper[j] = simd::FinishEntries(*epilogue, upper[j], upper_mask, 0, j);
    _mm512_mask_storeu_ps(column, upper_mask, upper[j]);
    if constexpr (kLowerHalf) {
      if constexpr (kAccumulate) lower[j] = _mm512_add_ps(_mm512_maskz_loadu_ps(lower_mask, column + 16), lower[j]);
      if (epilogue != nullptr) lower[j] = simd::FinishEntries(*epilogue, lower[j], lower_mask, 16, j);
      _mm512_mask_storeu_ps(column + 16, lower_mask, lower[j]);
    }
  }
}

using TileFn = void (*)(Index, const uint32_t*, const uint32_t*, float*, Index, Index, Index, const Epilogue*);

template <int kCols>
TileFn TileWithColumns(bool accumulate, Index rows) {
  if (rows > 16) return accumulate ? &Tile<true, true, kCols> : &Tile<false, true, kCols>;
  return accumulate ? &Tile<true, false, kCols> : &Tile<false, false, kCols>;
}

// The narrowest of 4, 8 and 12 columns that holds `cols`.
TileFn TileFor(bool accumulate, Index rows, Index cols) {
  if (cols <= 4) return TileWithColumns<4>(accumulate, rows);
  if (cols <= 8) return TileWithColumns<8>(accumulate, rows);
  return TileWithColumns<kTileCols>(accumulate, rows);
}

// Per thread, 64-byte aligned, grown to the largest shape seen and reused.
struct PackBuffers {
  std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> lhs;
  std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> rhs;
};

PackBuffers& ThreadPackBuffers() {
  thread_local PackBuffers buffers;
  return buffers;
}


// A packed matrix-vector product's panels come in groups of up to 8 (128
// rows): 8 accumulators hide vdpbf16ps's latency, and within a group the
// words of one pair step are adjacent, so the product reads A sequentially.
constexpr Index kVectorGroup = 8;

// The 16-row panels [panel0, panel0 + group) of A, depth pairs: word
// (q * group + g) * 16 + r holds rows panel0 + g's row r at steps 2q, 2q + 1.
void PackVectorGroup(const MatmulOperand& a, Index panel0, Index group, uint32_t* out) {
  const Index pairs = Pairs(a.cols);
  for (Index q = 0; q < pairs; ++q) {
    const float* even_column = a.data + 2 * q * a.outer_stride;
    const bool has_odd = 2 * q + 1 < a.cols;
    for (Index g = 0; g < group; ++g) {
      const Index row0 = (panel0 + g) * 16;
      const __mmask16 mask = RowMask(a.rows - row0);
      const __m512 even = _mm512_maskz_loadu_ps(mask, even_column + row0);
      const __m512 odd =
          has_odd ? _mm512_maskz_loadu_ps(mask, even_column + a.outer_stride + row0) : _mm512_setzero_ps();
      _mm512_storeu_si512(out + (q * group + g) * 16, PairWords(even, odd));
    }
  }
}

// sums[g] = the group's panel g times x, from x's pair words. Few panels
// would wait on the latency of one accumulator each, so kChains accumulators
// take alternate pairs and are summed at the end, always in the same order.
template <int kGroup>
void MatrixVectorGroup(const uint32_t* __restrict words, Index pairs, const uint32_t* __restrict x_words,
                       __m512* sums) {
  constexpr int kChains = kGroup >= 6 ? 1 : kGroup >= 3 ? 2 : 4;
  __m512 acc[kChains][kGroup];
  for (int c = 0; c < kChains; ++c) {
    for (int g = 0; g < kGroup; ++g) acc[c][g] = _mm512_setzero_ps();
  }
  const auto step = [&](Index q, __m512* chain) {
    const __m512bh xq = reinterpret_cast<__m512bh>(_mm512_set1_epi32(static_cast<int>(x_words[q])));
#pragma GCC unroll 8
    for (int g = 0; g < kGroup; ++g) {
      const __m512bh w = reinterpret_cast<__m512bh>(_mm512_loadu_si512(words + (q * kGroup + g) * 16));
      chain[g] = _mm512_dpbf16_ps(chain[g], w, xq);
    }
  };
  Index q = 0;
  for (; q + kChains <= pairs; q += kChains) {
#pragma GCC unroll 4
    for (int c = 0; c < kChains; ++c) step(q + c, acc[c]);
  }
  for (int c = 0; q < pairs; ++q, ++c) step(q, acc[c]);
  for (int g = 0; g < kGroup; ++g) {
    __m512 value = acc[0][g];
    for (int c = 1; c < kChains; ++c) value = _mm512_add_ps(value, acc[c][g]);
    sums[g] = value;
  }
}

using MatrixVectorGroupFn = void (*)(const uint32_t*, Index, const uint32_t*, __m512*);
constexpr MatrixVectorGroupFn kMatrixVectorGroups[kVectorGroup] = {
    &MatrixVectorGroup<1>, &MatrixVectorGroup<2>, &MatrixVectorGroup<3>, &MatrixVectorGroup<4>,
    &MatrixVectorGroup<5>, &MatrixVectorGroup<6>, &MatrixVectorGroup<7>, &MatrixVectorGroup<8>};

}  // namespace

bool Bf16MatmulAvailable() { return true; }

void PackBf16Matrix(const MatmulOperand& a, Bf16PackedMatrix* packed) {
  if (a.transposed || a.outer_stride < a.rows) throw std::invalid_argument("PackBf16Matrix: a plain matrix only");
  const Index panels = (a.rows + 15) / 16;
  packed->rows = a.rows;
  packed->depth = a.cols;
  packed->words.resize(panels * 16 * Pairs(a.cols));
  for (Index panel0 = 0; panel0 < panels; panel0 += kVectorGroup) {
    const Index group = std::min(kVectorGroup, panels - panel0);
    PackVectorGroup(a, panel0, group, packed->words.data() + panel0 * 16 * Pairs(a.cols));
  }
}

void Bf16MatrixVector(const Bf16PackedMatrix& a, const float* x, float* y, const Epilogue& epilogue) {
  const Index pairs = Pairs(a.depth);
  if (a.rows == 0) return;
  // x's pair words, 16 per 32 steps (zero past the depth).
  thread_local std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> x_words;
  if (static_cast<Index>(x_words.size()) < RoundUp(pairs, 16)) x_words.resize(RoundUp(pairs, 16));
  for (Index k0 = 0; k0 < a.depth; k0 += 32) {
    _mm512_storeu_ps(reinterpret_cast<float*>(x_words.data() + k0 / 2), ContiguousPairs(x + k0, a.depth - k0));
  }
  const Index panels = (a.rows + 15) / 16;
  __m512 sums[kVectorGroup];
  for (Index panel0 = 0; panel0 < panels; panel0 += kVectorGroup) {
    const Index group = std::min(kVectorGroup, panels - panel0);
    kMatrixVectorGroups[group - 1](a.words.data() + panel0 * 16 * pairs, pairs, x_words.data(), sums);
    for (Index g = 0; g < group; ++g) {
      const Index row0 = (panel0 + g) * 16;
      const __mmask16 mask = RowMask(a.rows - row0);
      __m512 value = sums[g];
      if (!epilogue.empty()) value = simd::FinishEntries(simd::TileEpilogue(epilogue, row0, 0), value, mask, 0, 0);
      _mm512_mask_storeu_ps(y + row0, mask, value);
    }
  }
}

namespace {

// Where PackBf16Lhs puts the panels of depth block k0 (of `pairs` pairs) and
// row block row0: the depth blocks in order, each RoundUp(m, 32) rows of
// panels, its row blocks in order within it.
Index PackedLhsOffset(Index m, Index k0, Index row0, Index pairs) {
  return RoundUp(m, kTileRows) * (k0 / 2) + row0 * pairs;
}

// C = op(A) op(B) (+ C where accumulate), op(A) m x depth: lhs_panels(row0,
// rows, k0, steps) gives the packed panels of that block of op(A), packed
// as the product goes or ahead of it; either way the same words, so the same
// bits.
template <class LhsPanels>
void Bf16Product(Index m, Index depth, const MatmulOperand& b, float* c, Index ldc, bool accumulate,
                 const Epilogue& epilogue, const LhsPanels& lhs_panels) {
  const Index n = b.op_cols();
  PackBuffers& buffers = ThreadPackBuffers();
  const Index rhs_size = RoundUp(n, kTileCols) * Pairs(std::min(kDepthBlock, depth));
  if (static_cast<Index>(buffers.rhs.size()) < rhs_size) buffers.rhs.resize(rhs_size);
  uint32_t* packed_rhs = buffers.rhs.data();

  // Every element of C sums its depth blocks in order, each from zero: the
  // same order on any thread, so results repeat bit for bit.
  for (Index k0 = 0; k0 < depth; k0 += kDepthBlock) {
    const Index steps = std::min(kDepthBlock, depth - k0);
    const Index pairs = Pairs(steps);
    PackRhs(b, k0, steps, n, packed_rhs);
    const bool add = accumulate || k0 > 0;
    const bool finish = !epilogue.empty() && k0 + kDepthBlock >= depth;
    for (Index row0 = 0; row0 < m; row0 += kRowBlock) {
      const Index rows = std::min(kRowBlock, m - row0);
      const uint32_t* packed_lhs = lhs_panels(row0, rows, k0, steps);
      for (Index jp = 0; jp < n; jp += kTileCols) {
        const Index tile_cols = std::min(kTileCols, n - jp);
        for (Index ip = 0; ip < rows; ip += kTileRows) {
          const Index tile_rows = std::min(kTileRows, rows - ip);
          const Epilogue tile_epilogue = simd::TileEpilogue(epilogue, row0 + ip, jp);
          TileFor(add, tile_rows, tile_cols)(pairs, packed_lhs + ip * pairs, packed_rhs + jp * pairs,
                                             c + (row0 + ip) + jp * ldc, ldc, tile_rows, tile_cols,
                                             finish ? &tile_epilogue : nullptr);
        }
      }
    }
  }
}

}  // namespace

void Bf16Matmul(const MatmulOperand& a, const MatmulOperand& b, float* c, Index ldc, bool accumulate,
                const Epilogue& epilogue) {
  if (simd::ProductWithoutDepth("Bf16Matmul", a, b, c, ldc, accumulate, epilogue)) return;
  const Index m = a.op_rows();
  PackBuffers& buffers = ThreadPackBuffers();
  const Index lhs_size = RoundUp(std::min(kRowBlock, m), kTileRows) * Pairs(std::min(kDepthBlock, a.op_cols()));
  if (static_cast<Index>(buffers.lhs.size()) < lhs_size) buffers.lhs.resize(lhs_size);
  uint32_t* packed_lhs = buffers.lhs.data();
  Bf16Product(m, a.op_cols(), b, c, ldc, accumulate, epilogue, [&](Index row0, Index rows, Index k0, Index steps) {
    PackLhs(a, row0, rows, k0, steps, packed_lhs);
    return static_cast<const uint32_t*>(packed_lhs);
  });
}

namespace {

// A pack this large is written with streaming stores, which skip the read
// of each line a store would make and keep the pack out of the caches: the
// rest of an update step (a network's parameters, moments and gradients, 2 MB
// each for paper-dual's 700-wide layers) passes through them before a
// product reads the pack, so it would be evicted unread anyway. Measured on
// paper-dual, the update is 3% faster for it. A smaller pack stays cached.
constexpr Index kStreamedPackWords = Index{1} << 17;  // 512 KB
// Streaming stores need whole, aligned 64-byte lines: every panel and half
// panel a pack holds starts at a multiple of 16 words from an aligned start.
static_assert(EIGEN_MAX_ALIGN_BYTES >= 64, "the packs' streaming stores need 64-byte aligned words");

template <bool kStream>
void PackLhsBlocks(const MatmulOperand& a, ColumnRange part, Bf16PackedLhs* packed) {
  const Index m = a.op_rows();
  const Index depth = a.op_cols();
  for (Index k0 = 0; k0 < depth; k0 += kDepthBlock) {
    const Index steps = std::min(kDepthBlock, depth - k0);
    if (!a.transposed && (part.last <= k0 || part.first >= k0 + steps)) continue;
    for (Index row0 = 0; row0 < m; row0 += kRowBlock) {
      if (a.transposed && (part.first >= row0 + kRowBlock || (part.last <= row0 && part.last < a.cols))) continue;
      PackLhs<kStream>(a, row0, std::min(kRowBlock, m - row0), k0, steps,
                       packed->words.data() + PackedLhsOffset(m, k0, row0, Pairs(steps)), part);
    }
  }
}

void PackLhsPart(const MatmulOperand& a, ColumnRange part, Bf16PackedLhs* packed) {
  if (static_cast<Index>(packed->words.size()) < kStreamedPackWords) {
    PackLhsBlocks<false>(a, part, packed);
    return;
  }
  PackLhsBlocks<true>(a, part, packed);
  // Streaming stores are ordered by nothing else: fence them before another
  // thread, or a product on this one, may read the pack.
  _mm_sfence();
}

}  // namespace

void PackBf16Lhs(const MatmulOperand& a, Bf16PackedLhs* packed) {
  PrepareBf16Lhs(a, packed);
  PackLhsPart(a, {}, packed);
}

void PrepareBf16Lhs(const MatmulOperand& a, Bf16PackedLhs* packed) {
  packed->rows = a.op_rows();
  packed->depth = a.op_cols();
  packed->transposed = a.transposed;
  packed->words.resize(RoundUp(a.op_rows(), kTileRows) * Pairs(a.op_cols()));
}

void PackBf16LhsColumns(const MatmulOperand& a, Index first, Index last, Bf16PackedLhs* packed) {
  const Index unit = Bf16LhsColumnUnit(a.transposed);
  if (packed->rows != a.op_rows() || packed->depth != a.op_cols() || packed->transposed != a.transposed ||
      first < 0 || first > last || (first % unit != 0 && first < a.cols) || (last % unit != 0 && last < a.cols)) {
    throw std::invalid_argument("PackBf16LhsColumns: columns [" + std::to_string(first) + ", " +
                                std::to_string(last) + ") of an operand its pack was not prepared for");
  }
  if (first < last) PackLhsPart(a, {first, last}, packed);
}

void Bf16MatmulPackedLhs(const Bf16PackedLhs& a, const MatmulOperand& b, float* c, Index ldc, bool accumulate,
                         const Epilogue& epilogue) {
  if (a.depth != b.op_rows() || a.depth == 0 || a.rows == 0 || ldc < a.rows) {
    throw std::invalid_argument("Bf16MatmulPackedLhs: a packed [" + std::to_string(a.rows) + ", " +
                                std::to_string(a.depth) + "] operand times " + std::to_string(b.op_rows()) +
                                " rows");
  }
  Bf16Product(a.rows, a.depth, b, c, ldc, accumulate, epilogue, [&](Index row0, Index, Index k0, Index steps) {
    return a.words.data() + PackedLhsOffset(a.rows, k0, row0, Pairs(steps));
  });
}

#else

namespace {

// Every bf16 entry point of a build without AVX512-BF16 refuses alike.
[[noreturn]] void RefuseWithoutBf16(const char* what) {
  throw std::invalid_argument(std::string(what) +
                              " needs a build for a CPU with AVX512-BF16 (IMBUE_NATIVE=ON on such a machine)");
}

}  // namespace

bool Bf16MatmulAvailable() { return false; }

void PackBf16Matrix(const MatmulOperand&, Bf16PackedMatrix*) { RefuseWithoutBf16("bf16 packing"); }

void Bf16MatrixVector(const Bf16PackedMatrix&, const float*, float*, const Epilogue&) {
  RefuseWithoutBf16("the bf16 matrix-vector product");
}

void Bf16Matmul(const MatmulOperand&, const MatmulOperand&, float*, Eigen::Index, bool, const Epilogue&) {
  RefuseWithoutBf16("the bf16 matrix kernel");
}

void PackBf16Lhs(const MatmulOperand&, Bf16PackedLhs*) { RefuseWithoutBf16("bf16 packing"); }

void PrepareBf16Lhs(const MatmulOperand&, Bf16PackedLhs*) { RefuseWithoutBf16("bf16 packing"); }

void PackBf16LhsColumns(const MatmulOperand&, Eigen::Index, Eigen::Index, Bf16PackedLhs*) {
  RefuseWithoutBf16("bf16 packing");
}

void Bf16MatmulPackedLhs(const Bf16PackedLhs&, const MatmulOperand&, float*, Eigen::Index, bool, const Epilogue&) {
  RefuseWithoutBf16("the bf16 matrix kernel");
}

#endif

}  // namespace imbue::nn
