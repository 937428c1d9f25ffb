// Deterministic random numbers for phantoms: a counter-based hash (SplitMix64 finaliser) of
// (seed, stream, counter), so any voxel or particle can draw its numbers independently of thread
// count and order, and a small sequential generator on top of it. Portable: no std distributions.
#pragma once

#include <cmath>
#include <cstdint>

#include "core/units.h"

namespace tomosinter::phantom {

inline std::uint64_t Mix64(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// Hash of (seed, stream, counter) -> 64 random bits.
inline std::uint64_t HashBits(std::uint64_t seed, std::uint64_t stream, std::uint64_t counter) {
  return Mix64(Mix64(Mix64(seed) ^ stream) ^ counter);
}

// Uniform in (0, 1) (never 0 or 1) from 64 bits.
inline double BitsToUnit(std::uint64_t bits) {
  return (static_cast<double>(bits >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

// Standard normal from two hashes (Box-Muller).
inline double HashNormal(std::uint64_t seed, std::uint64_t stream, std::uint64_t counter) {
  const double u1 = BitsToUnit(HashBits(seed, stream, 2 * counter));
  const double u2 = BitsToUnit(HashBits(seed, stream, 2 * counter + 1));
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

// Sequential generator: the i-th draw is HashBits(seed, stream, i).
class Rng {
 public:
  explicit Rng(std::uint64_t seed, std::uint64_t stream = 0) : seed_(seed), stream_(stream) {}
  std::uint64_t Bits() { return HashBits(seed_, stream_, counter_++); }
  double Uniform() { return BitsToUnit(Bits()); }                      // (0, 1)
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  double Normal() {
    const double u1 = Uniform(), u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }
  // Index in [0, n).
  std::uint64_t Below(std::uint64_t n) { return static_cast<std::uint64_t>(Uniform() * n) % n; }

 private:
  std::uint64_t seed_, stream_;
  std::uint64_t counter_ = 0;
};

}  // namespace tomosinter::phantom
