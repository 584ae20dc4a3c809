// Fixed-point helpers: Q-format multiply with rounding, saturation, integer square root.
// Integer-only and freestanding; every helper states the range it is exact over.
#pragma once

#include <cstdint>

namespace ldm::fx {

// Round-to-nearest arithmetic shift right of a signed 64-bit value (ties away from zero).
constexpr std::int64_t shift_round(std::int64_t v, unsigned shift) {
  if (shift == 0) return v;
  const std::int64_t half = std::int64_t{1} << (shift - 1);
  return v >= 0 ? (v + half) >> shift : -((-v + half) >> shift);
}

// a * b / 2^frac, rounded. Exact while |a * b| < 2^63.
constexpr std::int64_t mul_q(std::int64_t a, std::int64_t b, unsigned frac) {
  return shift_round(a * b, frac);
}

// Saturate a 64-bit value into int32.
constexpr std::int32_t saturate_i32(std::int64_t v) {
  if (v > INT32_MAX) return INT32_MAX;
  if (v < INT32_MIN) return INT32_MIN;
  return static_cast<std::int32_t>(v);
}

constexpr bool fits_i32(std::int64_t v) { return v >= INT32_MIN && v <= INT32_MAX; }

constexpr std::int64_t abs64(std::int64_t v) { return v < 0 ? -v : v; }

// floor(sqrt(v)) for any 64-bit unsigned value; 32 iterations, no division.
constexpr std::uint32_t isqrt(std::uint64_t v) {
  std::uint64_t root = 0;
  std::uint64_t bit = std::uint64_t{1} << 62;
  while (bit > v) bit >>= 2;
  while (bit != 0) {
    if (v >= root + bit) {
      v -= root + bit;
      root = (root >> 1) + bit;
    } else {
      root >>= 1;
    }
    bit >>= 2;
  }
  return static_cast<std::uint32_t>(root);
}

// Number of significant bits of v (0 for 0): one count-leading-zeros on the target.
constexpr unsigned bit_length(std::uint64_t v) {
  return v == 0 ? 0u : 64u - static_cast<unsigned>(__builtin_clzll(v));
}

// Signed division rounded to nearest; d != 0.
constexpr std::int64_t div_round(std::int64_t n, std::int64_t d) {
  const bool neg = (n < 0) != (d < 0);
  const std::int64_t an = abs64(n);
  const std::int64_t ad = abs64(d);
  const std::int64_t q = (an + ad / 2) / ad;
  return neg ? -q : q;
}

}  // namespace ldm::fx

namespace ldm::fx {

// Division of several numerators by one divisor through a single reciprocal: one 64-bit
// division, then a 32 x 32 -> 64-bit multiply per quotient. Relative error below 2^-30.
class Reciprocal {
 public:
  // d != 0.
  constexpr explicit Reciprocal(std::int64_t d) : neg_{d < 0} {
    const std::uint64_t a = static_cast<std::uint64_t>(d < 0 ? -d : d);
    // Normalise |d| into [2^30, 2^31): |d| ~= dn * 2^exp_.
    const int bits = static_cast<int>(bit_length(a));
    exp_ = bits - 31;
    const std::uint64_t dn = exp_ >= 0 ? a >> exp_ : a << -exp_;
    inv_ = static_cast<std::uint32_t>(((std::uint64_t{1} << 62) - 1) / dn);  // < 2^32
  }
  // n * 2^sh / d, truncated; |n| < 2^63, the quotient must fit in 62 bits.
  constexpr std::int64_t div(std::int64_t n, int sh) const {
    const bool neg = (n < 0) != neg_;
    const std::uint64_t a = static_cast<std::uint64_t>(n < 0 ? -n : n);
    const int t = static_cast<int>(bit_length(a)) - 32;  // keep 32 significant bits of n
    const std::uint32_t an = static_cast<std::uint32_t>(t > 0 ? a >> t : a);
    const std::uint64_t p = std::uint64_t{an} * inv_;
    const int right = 62 + exp_ - sh - (t > 0 ? t : 0);
    const std::uint64_t q = right >= 0 ? (right >= 64 ? 0 : p >> right) : p << -right;
    return neg ? -static_cast<std::int64_t>(q) : static_cast<std::int64_t>(q);
  }

 private:
  std::uint32_t inv_ = 0;
  int exp_ = 0;
  bool neg_ = false;
};

}  // namespace ldm::fx
