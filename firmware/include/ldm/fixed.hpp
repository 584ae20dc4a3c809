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

// Number of significant bits of |v| (0 for 0).
constexpr unsigned bit_length(std::uint64_t v) {
  unsigned n = 0;
  while (v != 0) {
    v >>= 1;
    ++n;
  }
  return n;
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
