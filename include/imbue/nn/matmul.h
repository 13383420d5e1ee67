#pragma once
// The networks' matrix products: C = op(A) op(B) or C += op(A) op(B), on
// column-major float storage, with op a transpose or not.
//
// Two kernels compute them. Eigen's general product reaches 115-138 GFLOP/s
// per core on the update's 700 x 700 x 256 products on this project's Zen 5
// machine. The blocked kernel (matmul.cc) packs op(A) into 32-row panels and
// op(B) into 12-column panels and keeps a 32 x 12 tile of C in 24 AVX-512
// registers; it reaches 150-170 GFLOP/s on the same products. It exists only
// in builds for a CPU with AVX-512 (IMBUE_NATIVE on such a machine).
//
// The bf16 kernel (matmul_bf16.cc) has the blocked kernel's tiling but rounds
// both operands to bfloat16 as it packs them and sums their products in fp32
// with AVX512-BF16's vdpbf16ps, two depth steps per instruction. It exists in
// builds for a CPU with AVX512-BF16. It computes only the products whose role
// (forward, input gradient, weight gradient) the calling thread's settings
// name; the rest take the blocked fp32 kernel. One-column products (an actor
// choosing one action) take the fp32 matrix-vector path, except where the
// "act" role is named: then an actor reads a bf16 copy of its weights, packed
// once each time they change (Bf16PackedMatrix below, nn/mlp.h's
// Bf16Weights), since a rollout's steps read the same weights hundreds of
// times. Master weights, gradients and Adam's moments stay fp32 throughout.
//
// The two round differently, so a run's numbers depend on the kernel; each is
// deterministic for a given build. The kernel, and the number of threads
// Eigen's products use, are settings of the calling thread: a trainer applies
// its own (ComputeSettings, from train.matmul and train.threads) around
// everything it runs, so two trainers in one process never change each
// other's numbers.

#include <cstdint>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

namespace imbue::nn {

enum class MatmulKernel { kEigen, kBlocked, kBf16 };
// Every kernel, in the order messages list them.
inline constexpr MatmulKernel kMatmulKernels[] = {MatmulKernel::kEigen, MatmulKernel::kBlocked, MatmulKernel::kBf16};
// "eigen", "blocked", "bf16": as train.matmul names them.
const char* MatmulKernelName(MatmulKernel kernel);
// Whether `name` is one of those names.
bool IsMatmulKernelName(const std::string& name);

// What a product computes in a network's step (layers.h): y = W x, the
// input gradient W^T dy, or the weight gradient dy x^T; or an actor's
// one-column y = W x when agents act (rollout, test and evaluation steps).
enum class ProductRole : unsigned { kForward = 1, kInputGradient = 2, kWeightGradient = 4, kAct = 8 };
inline constexpr ProductRole kProductRoles[] = {ProductRole::kForward, ProductRole::kInputGradient,
                                                ProductRole::kWeightGradient, ProductRole::kAct};
// A set of roles, as a bit mask of ProductRole values.
using ProductRoles = unsigned;
inline constexpr ProductRoles kAllProductRoles = 15;
constexpr bool Includes(ProductRoles roles, ProductRole role) { return (roles & static_cast<unsigned>(role)) != 0; }
// "forward", "input_gradient", "weight_gradient", "act".
const char* ProductRoleName(ProductRole role);
bool ParseProductRole(const std::string& name, ProductRole* role);

// True in builds that contain the blocked kernel, the bf16 kernel.
bool BlockedMatmulAvailable();
bool Bf16MatmulAvailable();

// The blocked kernel where the build has it, else Eigen's.
MatmulKernel DefaultMatmulKernel();

// The kernel the products below use from now on in the calling thread (a new
// thread starts on DefaultMatmulKernel()). kBlocked where it is not available
// is std::invalid_argument, and so is kBf16 where it is not.
void SetMatmulKernel(MatmulKernel kernel);
MatmulKernel CurrentMatmulKernel();

// The products the bf16 kernel computes from now on in the calling thread
// (default: kDefaultBf16Roles). Only read while the kernel is kBf16.
void SetBf16Roles(ProductRoles roles);
ProductRoles CurrentBf16Roles();
// Measured (docs/performance.md): every role, bf16.
inline constexpr ProductRoles kDefaultBf16Roles = kAllProductRoles;

// Whether the calling thread's actors act from bf16 copies of their weights:
// the bf16 kernel with the "act" role.
inline bool ActsInBf16() {
  return CurrentMatmulKernel() == MatmulKernel::kBf16 && Includes(CurrentBf16Roles(), ProductRole::kAct);
}

// How a trainer or a loaded model computes: the kernel, and the threads that
// Eigen's products may split over (OpenMP's per-thread setting, which Eigen
// reads when nothing called Eigen::setNbThreads).
struct ComputeSettings {
  MatmulKernel kernel = DefaultMatmulKernel();
  int threads = 1;
  ProductRoles bf16_roles = kDefaultBf16Roles;  // Where kernel is kBf16.
};

// Applies settings to the calling thread for its lifetime, then restores
// what was there. Allocates nothing after a thread's first use.
class ScopedCompute {
 public:
  explicit ScopedCompute(const ComputeSettings& settings);
  ~ScopedCompute();
  ScopedCompute(const ScopedCompute&) = delete;
  ScopedCompute& operator=(const ScopedCompute&) = delete;

 private:
  ComputeSettings previous_;
};

// What a product's store does before it writes C = op(A) op(B), for a
// layer's forward pass (add the bias per row, then ReLU) or a ReLU layer's
// input gradient (keep an entry only where the layer's output was positive).
// The blocked kernels apply it to the tile in registers, sparing the passes
// over C that would follow; the other paths apply it after the product. The
// operations and their order are those of the separate passes (layers.h), so
// the result is the same bit for bit. Only for products that assign C.
struct Epilogue {
  const float* bias = nullptr;          // [rows of C], added to every column.
  bool relu = false;                    // Then max(0, .), NaN kept.
  const float* positive = nullptr;      // [rows, cols of C] at stride positive_stride:
  Eigen::Index positive_stride = 0;     // C(i, j) kept where positive(i, j) > 0, else 0.

  bool empty() const { return bias == nullptr && !relu && positive == nullptr; }
};

// The epilogue on C [rows, cols] at stride ldc, as a pass of its own.
void ApplyEpilogue(const Epilogue& epilogue, float* c, Eigen::Index ldc, Eigen::Index rows, Eigen::Index cols);

// A column-major float matrix with unit inner stride, used as op(M): its
// transpose when transposed is set.
struct MatmulOperand {
  const float* data = nullptr;
  Eigen::Index rows = 0;  // of the stored matrix, before op
  Eigen::Index cols = 0;
  Eigen::Index outer_stride = 0;
  bool transposed = false;

  Eigen::Index op_rows() const { return transposed ? cols : rows; }
  Eigen::Index op_cols() const { return transposed ? rows : cols; }
};

// C [op(A).rows, op(B).cols] with column stride ldc: C = op(A) op(B), or
// C += op(A) op(B) when accumulate. Uses the blocked kernel; callers check
// BlockedMatmulAvailable(). One plain column of B takes a matrix-vector path
// that packs nothing. Each thread packs into its own buffers, which grow
// on first use and are then reused, so repeated shapes allocate nothing.
void BlockedMatmul(const MatmulOperand& a, const MatmulOperand& b, float* c, Eigen::Index ldc, bool accumulate,
                   const Epilogue& epilogue = {});

// The same product on the bf16 kernel: op(A) and op(B) rounded to bf16 (to
// nearest even; subnormal inputs flush to zero), products summed in fp32.
// Each entry is within about 2^-8 sum_k |a_ik b_kj| of the exact product.
// Callers check Bf16MatmulAvailable(). Its buffers, per thread, grow on
// first use and are then reused.
void Bf16Matmul(const MatmulOperand& a, const MatmulOperand& b, float* c, Eigen::Index ldc, bool accumulate,
                const Epilogue& epilogue = {});

// A plain matrix A [rows, depth] rounded to bf16 and packed for
// Bf16MatrixVector: 16-row panels of pair words (the bf16 of depth steps 2q
// and 2q + 1 in one 32-bit word), interleaved in groups of up to 8 panels so
// that a product reads the words in one sequential pass. Packing again into
// the same value reuses its storage.
struct Bf16PackedMatrix {
  std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> words;
  Eigen::Index rows = 0;
  Eigen::Index depth = 0;
};
void PackBf16Matrix(const MatmulOperand& a, Bf16PackedMatrix* packed);

// y [rows] = A x for a packed A and x [depth] (rounded to bf16 as it is
// read), products summed in fp32, then the epilogue. Within the same bound as
// Bf16Matmul. Callers check Bf16MatmulAvailable(). Allocates nothing after a
// thread's first use at a given depth.
void Bf16MatrixVector(const Bf16PackedMatrix& a, const float* x, float* y, const Epilogue& epilogue = {});

// op(A) of bf16 products packed once for all of them: the panels Bf16Matmul
// packs as it goes, every one, in the order it reads them. A network's
// weights change once per update step and are read by up to three products
// before the next (nn::BasicMlp::PackBf16Products): packed right after the
// step, while they are in cache, the products skip a pass that would read
// them from memory. Packing again into the same value reuses its storage.
struct Bf16PackedLhs {
  std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> words;
  Eigen::Index rows = 0;   // of op(A); 0: nothing packed
  Eigen::Index depth = 0;  // op(A)'s columns
  bool transposed = false;  // of the operand it was packed from
};
void PackBf16Lhs(const MatmulOperand& a, Bf16PackedLhs* packed);

// The same pack in pieces, as an update step finishes a's stored columns in
// order: PrepareBf16Lhs sizes it for a, then each PackBf16LhsColumns writes
// the words that come from stored columns [first, last), each a multiple of
// Bf16LhsColumnUnit(a.transposed) or the matrix's end. Once
// every column is written the words are PackBf16Lhs(a)'s.
void PrepareBf16Lhs(const MatmulOperand& a, Bf16PackedLhs* packed);
Eigen::Index Bf16LhsColumnUnit(bool transposed);
void PackBf16LhsColumns(const MatmulOperand& a, Eigen::Index first, Eigen::Index last, Bf16PackedLhs* packed);

// Bf16Matmul with op(A) from its pack: the same words, so the same bits.
void Bf16MatmulPackedLhs(const Bf16PackedLhs& a, const MatmulOperand& b, float* c, Eigen::Index ldc, bool accumulate,
                         const Epilogue& epilogue = {});

// Below these sizes the blocked kernel's padding to 32 x 12 tiles costs more
// than it saves (an output layer has 1-3 rows, an input layer a few columns).
// A single plain column is the exception, whatever its rows: it has its own
// matrix-vector path.
inline constexpr Eigen::Index kBlockedMinRows = 16;
inline constexpr Eigen::Index kBlockedMinCols = 4;
inline constexpr Eigen::Index kBlockedMinDepth = 4;

namespace detail {

// Eigen expressions whose storage BlockedMatmul can read: floats, column-major,
// directly addressable with unit inner stride (matrices, maps, column blocks).
template <class T>
constexpr bool kPlainFloatStorage =
    std::is_same_v<typename T::Scalar, float> && (int(T::Flags) & Eigen::DirectAccessBit) != 0 &&
    (int(T::Flags) & Eigen::RowMajorBit) == 0 && int(T::InnerStrideAtCompileTime) == 1;

template <class T>
MatmulOperand Operand(const T& m, bool transposed) {
  return {m.data(), m.rows(), m.cols(), m.outerStride(), transposed};
}

}  // namespace detail

enum class Op { kPlain, kTransposed };

// c = op(a) op(b), or c += op(a) op(b) when accumulate, on the current kernel;
// role says which product of a network step it is, for the bf16 kernel;
// epilogue, where not empty (and c is assigned), finishes each entry.
// c must not alias a or b. Expressions the blocked kernels cannot read, shapes
// below their minimum sizes, and scalar types other than float take Eigen's path.
// packed_a, where given, is op(a) packed by PackBf16Lhs from a's present
// values: a product that the bf16 kernel takes reads it instead of packing
// op(a); every other path ignores it, so the result is the same either way.
template <class A, class B, class C>
void Multiply(const A& a, Op op_a, const B& b, Op op_b, C&& c, bool accumulate,
              ProductRole role = ProductRole::kForward, const Epilogue& epilogue = {},
              const Bf16PackedLhs* packed_a = nullptr) {
  using CT = std::remove_reference_t<C>;
  if constexpr (detail::kPlainFloatStorage<A> && detail::kPlainFloatStorage<B> && detail::kPlainFloatStorage<CT>) {
    const MatmulKernel kernel = CurrentMatmulKernel();
    const MatmulOperand lhs = detail::Operand(a, op_a == Op::kTransposed);
    const MatmulOperand rhs = detail::Operand(b, op_b == Op::kTransposed);
    // One plain column (a rollout's step) takes the fp32 kernel's matrix-vector path.
    const bool matrix_vector = rhs.op_cols() == 1 && !lhs.transposed && !rhs.transposed;
    const bool tiles_pay = lhs.op_rows() >= kBlockedMinRows && rhs.op_cols() >= kBlockedMinCols;
    if (kernel != MatmulKernel::kEigen && lhs.op_cols() >= kBlockedMinDepth && (matrix_vector || tiles_pay)) {
      if (!accumulate) c.resize(lhs.op_rows(), rhs.op_cols());
      if (kernel == MatmulKernel::kBf16 && !matrix_vector && Includes(CurrentBf16Roles(), role)) {
        if (packed_a != nullptr) {
          if (packed_a->rows != lhs.op_rows() || packed_a->depth != lhs.op_cols() ||
              packed_a->transposed != lhs.transposed) {
            throw std::invalid_argument("Multiply: packed_a is not op(a)'s pack");
          }
          Bf16MatmulPackedLhs(*packed_a, rhs, c.data(), c.outerStride(), accumulate, epilogue);
        } else {
          Bf16Matmul(lhs, rhs, c.data(), c.outerStride(), accumulate, epilogue);
        }
      } else {
        BlockedMatmul(lhs, rhs, c.data(), c.outerStride(), accumulate, epilogue);
      }
      return;
    }
  }
  if constexpr (!detail::kPlainFloatStorage<CT>) {
    if (!epilogue.empty()) throw std::invalid_argument("Multiply: an epilogue needs a result in plain float storage");
  }
  const auto product = [&](const auto& lhs, const auto& rhs) {
    if (accumulate) {
      c.noalias() += lhs * rhs;
    } else {
      c.noalias() = lhs * rhs;
    }
  };
  if (op_a == Op::kPlain && op_b == Op::kPlain) {
    product(a, b);
  } else if (op_a == Op::kPlain) {
    product(a, b.transpose());
  } else if (op_b == Op::kPlain) {
    product(a.transpose(), b);
  } else {
    product(a.transpose(), b.transpose());
  }
  // Eigen's product, then the epilogue's pass: the same operations as the
  // separate passes.
  if constexpr (detail::kPlainFloatStorage<CT>) {
    if (!epilogue.empty()) ApplyEpilogue(epilogue, c.data(), c.outerStride(), c.rows(), c.cols());
  }
}

}  // namespace imbue::nn
