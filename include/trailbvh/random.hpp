#pragma once
// A small deterministic random sequence (SplitMix64), the same on every platform and compiler,
// for procedural scenes, tests and per-pixel/per-photon sampling.
#include <cstdint>

namespace trailbvh {

/// A SplitMix64 random sequence: deterministic, and the same on every platform and compiler.
class Rng {
 public:
  /// The sequence that starts from seed.
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  /// The next 64 random bits.
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  /// Uniform in [0, 1), 24 random bits.
  float uniform() { return static_cast<float>(next() >> 40) * 0x1.0p-24f; }
  /// Uniform in [lo, hi) (up to rounding): lo + (hi - lo) * uniform().
  float uniform(float lo, float hi) { return lo + (hi - lo) * uniform(); }
  /// Uniform integer in [0, n).
  std::uint64_t below(std::uint64_t n) { return n ? next() % n : 0; }

 private:
  std::uint64_t state_;
};

}  // namespace trailbvh
