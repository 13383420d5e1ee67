#pragma once
// Deterministic random numbers that do not depend on the standard library's
// distribution implementations, so one seed gives one stream on every platform.

#include <cmath>
#include <cstdint>

namespace imbue {

// Everything that determines an Rng's future output, as a plain value a
// checkpoint stores and restores verbatim.
struct RngState {
  uint64_t words[4] = {0, 0, 0, 0};
  double spare_normal = 0.0;  // The second Box-Muller value, pending when has_spare_normal.
  bool has_spare_normal = false;
  friend bool operator==(const RngState&, const RngState&) = default;
};

// xoshiro256** seeded through splitmix64. Small, fast, and its whole state is
// four words, which a checkpoint can store verbatim.
class Rng {
 public:
  explicit Rng(uint64_t seed = 0) { Seed(seed); }

  void Seed(uint64_t seed) {
    for (auto& word : state_) word = SplitMix64(seed);
    has_spare_normal_ = false;
  }

  uint64_t Next() {
    const uint64_t result = RotateLeft(state_[1] * 5, 7) * 9;
    const uint64_t t = state_[1] << 17;
    state_[2] ^= state_[0];
    state_[3] ^= state_[1];
    state_[1] ^= state_[2];
    state_[0] ^= state_[3];
    state_[2] ^= t;
    state_[3] = RotateLeft(state_[3], 45);
    return result;
  }

  // Uniform integer in [0, n) by rejection, free of modulo bias.
  uint64_t UniformInt(uint64_t n) {
    const uint64_t limit = UINT64_MAX - UINT64_MAX % n;
    uint64_t x;
    do x = Next(); while (x >= limit);
    return x % n;
  }

  // Uniform double in [0, 1) with 53 random bits.
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }

  // Standard normal by the Box-Muller transform (both values used).
  double Normal() {
    if (has_spare_normal_) {
      has_spare_normal_ = false;
      return spare_normal_;
    }
    double u1;
    do u1 = Uniform(); while (u1 <= 0.0);
    const double u2 = Uniform();
    const double radius = std::sqrt(-2.0 * std::log(u1));
    const double angle = 6.283185307179586 * u2;
    spare_normal_ = radius * std::sin(angle);
    has_spare_normal_ = true;
    return radius * std::cos(angle);
  }

  // A standard Gumbel sample: -log(-log(U)).
  double Gumbel() {
    double u;
    do u = Uniform(); while (u <= 0.0);
    return -std::log(-std::log(u));
  }

  RngState state() const {
    RngState s;
    for (int k = 0; k < 4; ++k) s.words[k] = state_[k];
    s.spare_normal = spare_normal_;
    s.has_spare_normal = has_spare_normal_;
    return s;
  }
  // xoshiro's all-zero state is a fixed point (it would emit zeros forever) and
  // a pending normal is finite: a checkpoint never holds anything else, so
  // anything else is refused.
  bool set_state(const RngState& s) {
    if ((s.words[0] | s.words[1] | s.words[2] | s.words[3]) == 0) return false;
    if (s.has_spare_normal && !std::isfinite(s.spare_normal)) return false;
    for (int k = 0; k < 4; ++k) state_[k] = s.words[k];
    spare_normal_ = s.spare_normal;
    has_spare_normal_ = s.has_spare_normal;
    return true;
  }

  // A seed for an independent child stream (environment, sampler, noise, ...).
  uint64_t Fork() { return Next() ^ 0x9E3779B97F4A7C15ull; }

 private:
  static uint64_t RotateLeft(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  static uint64_t SplitMix64(uint64_t& x) {
    uint64_t z = (x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }

  uint64_t state_[4];
  double spare_normal_ = 0.0;
  bool has_spare_normal_ = false;
};

}  // namespace imbue
