// Deterministic random numbers for the simulator.
//
// The simulator must produce the same bytes for the same seeds on every run,
// whatever the thread count or scheduling. Two tools make that possible:
//  - `Rng`: a small sequential generator (xoshiro256**, Blackman & Vigna 2018)
//    for things drawn in a fixed order (world generation, scenario choices);
//  - counter-based draws (`hash_uniform01`, `hash_gaussian`): a pure function
//    of (seed, counter), so a ray or a point gets its noise from its own index
//    rather than from whichever thread happened to draw before it.
// The standard <random> distributions are avoided on purpose: their output is
// not specified across standard libraries.
#pragma once

#include <cmath>
#include <cstdint>

namespace fleetmap::sim {

// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mixer.
inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// A seed for a sub-stream: derive_seed(run_seed, sweep_index), derive_seed(s, "imu"_tag)...
inline std::uint64_t derive_seed(std::uint64_t seed, std::uint64_t stream) {
  return mix64(seed ^ mix64(stream + 0x632be59bd9b4e019ULL));
}

// Uniform in [0, 1) from 53 random bits.
inline double bits_to_unit(std::uint64_t bits) {
  return static_cast<double>(bits >> 11) * (1.0 / 9007199254740992.0);
}

// Counter-based uniform in [0, 1): same (seed, counter) -> same value.
inline double hash_uniform01(std::uint64_t seed, std::uint64_t counter) {
  return bits_to_unit(mix64(seed ^ mix64(counter)));
}

// Counter-based standard normal (Box-Muller on two derived uniforms).
inline double hash_gaussian(std::uint64_t seed, std::uint64_t counter) {
  const std::uint64_t a = mix64(seed ^ mix64(2 * counter));
  const std::uint64_t b = mix64(seed ^ mix64(2 * counter + 1));
  const double u1 = 1.0 - bits_to_unit(a);  // (0, 1]: log is finite
  const double u2 = bits_to_unit(b);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

// Sequential generator: xoshiro256** seeded through SplitMix64.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) {
    std::uint64_t s = seed;
    for (auto& word : state_) {
      s += 0x9e3779b97f4a7c15ULL;
      word = mix64(s);
    }
  }

  std::uint64_t next_u64() {
    const std::uint64_t result = rotl(state_[1] * 5, 7) * 9;
    const std::uint64_t t = state_[1] << 17;
    state_[2] ^= state_[0];
    state_[3] ^= state_[1];
    state_[1] ^= state_[2];
    state_[0] ^= state_[3];
    state_[2] ^= t;
    state_[3] = rotl(state_[3], 45);
    return result;
  }

  double uniform() { return bits_to_unit(next_u64()); }                       // [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }  // [lo, hi)
  // Integer in [0, n), n > 0 (multiply-shift, bias below 2^-32 for small n).
  std::uint64_t uniform_int(std::uint64_t n) {
    return static_cast<std::uint64_t>(uniform() * static_cast<double>(n)) % n;
  }
  bool bernoulli(double p) { return uniform() < p; }
  double gaussian() {
    const double u1 = 1.0 - uniform();
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t state_[4];
};

}  // namespace fleetmap::sim
