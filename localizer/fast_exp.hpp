// Single-precision e^x over arrays, four lanes at a time, without a libm
// call or a branch: the NDT cost's exp (Magnusson 2009, eq. 6.9) is
// evaluated for every (point, cell) pair of every evaluation.
//
// Method (Cephes expf, S. Moshier): x = n ln2 + r with n the nearest
// integer to x log2(e) and |r| <= ln2/2, ln2 split in two parts so r is
// exact; e^r by its degree-7 Taylor-like minimax polynomial; 2^n built in
// the float's exponent bits. Relative error within a few ulp of float
// (tests/localizer/fast_exp_test.cpp bounds it against std::exp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace fleetmap {

// Below this argument the result is returned as exactly 0 (e^-87 is about
// 1.6e-38, the smallest normal float); above kFastExpMaxArg it saturates.
inline constexpr float kFastExpMinArg = -87.0f;
inline constexpr float kFastExpMaxArg = 88.0f;

namespace fast_exp_detail {

// Four lanes in GCC/Clang vector extensions: SSE2 on any x86-64, NEON on
// arm64, without relying on the auto-vectoriser (which keeps the clamps'
// float compares as branches under the default -ftrapping-math).
typedef float Floats __attribute__((vector_size(16)));
typedef std::int32_t Ints __attribute__((vector_size(16)));

inline Floats exp4(Floats v) {
  const Floats lo = {kFastExpMinArg, kFastExpMinArg, kFastExpMinArg, kFastExpMinArg};
  const Floats hi = {kFastExpMaxArg, kFastExpMaxArg, kFastExpMaxArg, kFastExpMaxArg};
  const Ints in_range = v >= lo;  // false for NaN and below the range
  Floats x = v > hi ? hi : v;
  x = in_range ? x : lo;
  // Round x log2(e) to the nearest integer with the 1.5 * 2^23 trick
  // (exact for |values| < 2^22; no call to nearbyint).
  const Floats n_f = (x * 1.44269504088896341f + 12582912.0f) - 12582912.0f;
  const Floats r = (x - n_f * 0.693359375f) - n_f * -2.12194440e-4f;
  Floats q = r * 1.9875691500e-4f + 1.3981999507e-3f;
  q = q * r + 8.3334519073e-3f;
  q = q * r + 4.1665795894e-2f;
  q = q * r + 1.6666665459e-1f;
  q = q * r + 5.0000001201e-1f;
  const Floats p = q * r * r + r + 1.0f;
  const Ints bits = (__builtin_convertvector(n_f, Ints) + 127) << 23;
  Floats scale;
  std::memcpy(&scale, &bits, sizeof scale);
  const Floats result = p * scale;
  Ints result_bits;
  std::memcpy(&result_bits, &result, sizeof result_bits);
  result_bits &= in_range;  // 0.0f where out of range or NaN
  Floats out;
  std::memcpy(&out, &result_bits, sizeof out);
  return out;
}

}  // namespace fast_exp_detail

// out[i] = e^in[i] for i < n; 0 for in[i] < kFastExpMinArg and for NaN.
// in and out may be the same array.
inline void fast_exp(const float* in, float* out, std::size_t n) {
  using fast_exp_detail::Floats;
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    Floats v;
    std::memcpy(&v, in + i, sizeof v);
    v = fast_exp_detail::exp4(v);
    std::memcpy(out + i, &v, sizeof v);
  }
  if (i < n) {
    Floats v = {0.0f, 0.0f, 0.0f, 0.0f};
    std::memcpy(&v, in + i, (n - i) * sizeof(float));
    v = fast_exp_detail::exp4(v);
    std::memcpy(out + i, &v, (n - i) * sizeof(float));
  }
}

}  // namespace fleetmap
