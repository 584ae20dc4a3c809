// Fixed-point helpers: Q-format multiply with rounding, saturation, integer square root.
// Integer-only and freestanding. Every helper states the range it is exact over; outside it,
// the helpers that say so saturate, and none has undefined behaviour for any argument.
#pragma once

#include <cstdint>

namespace ldm::fx {

// |v| as an unsigned value: exact for every int64, INT64_MIN included (2^63).
constexpr std::uint64_t magnitude(std::int64_t v) {
  return v < 0 ? std::uint64_t{0} - static_cast<std::uint64_t>(v) : static_cast<std::uint64_t>(v);
}

// A magnitude with a sign, back to int64; saturates to INT64_MAX / INT64_MIN beyond them.
constexpr std::int64_t signed_of(std::uint64_t mag, bool negative) {
  constexpr std::uint64_t kMax = static_cast<std::uint64_t>(INT64_MAX);
  if (!negative) return mag > kMax ? INT64_MAX : static_cast<std::int64_t>(mag);
  return mag > kMax ? INT64_MIN : -static_cast<std::int64_t>(mag);
}

// |v|, saturating: abs64(INT64_MIN) is INT64_MAX (the only value whose magnitude has no int64).
constexpr std::int64_t abs64(std::int64_t v) { return signed_of(magnitude(v), false); }

// v / 2^shift rounded to nearest, ties away from zero: exact for every int64 and shift < 64
// (no intermediate overflows); shift >= 64 gives 0.
constexpr std::int64_t shift_round(std::int64_t v, unsigned shift) {
  if (shift == 0) return v;
  if (shift >= 64) return 0;
  const std::uint64_t a = magnitude(v);
  const std::uint64_t q = (a >> shift) + ((a >> (shift - 1)) & 1u);  // <= 2^62 + 1 for shift >= 1
  return v < 0 ? -static_cast<std::int64_t>(q) : static_cast<std::int64_t>(q);
}

// a * b / 2^frac, rounded. Requires |a * b| < 2^63 (the product is formed in int64); the
// planner's and model's uses are far inside it (see the callers).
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

// 64-bit shifts by a variable count (0 from 64 on), out of line: each is eight instructions on a
// Cortex-M3, for code where the count varies and a call costs less flash than the shift.
[[gnu::noinline]] constexpr std::uint64_t shr64(std::uint64_t v, unsigned n) { return n >= 64 ? 0 : v >> n; }
[[gnu::noinline]] constexpr std::uint64_t shl64(std::uint64_t v, unsigned n) { return n >= 64 ? 0 : v << n; }

// The leading `bits` (1..32) bits of v: v >> s, with s the bits dropped (0 when v has no more than
// `bits` significant bits).
[[gnu::noinline]] constexpr std::uint32_t top_bits(std::uint64_t v, unsigned bits, int& s) {
  const unsigned b = bit_length(v);
  s = b > bits ? static_cast<int>(b - bits) : 0;
  return static_cast<std::uint32_t>(shr64(v, static_cast<unsigned>(s)));
}

// a / d truncated, and the remainder in *rem (when given), for every a and d != 0 (d == 0
// gives 0 and a). No 64-bit division instruction or library call (libgcc's __udivmoddi4 alone
// is 700 bytes of flash on a Cortex-M3): a divisor below 2^16 takes three 32-bit divisions (the
// high word, then the low word's two 16-bit digits, each partial dividend below d * 2^16), a
// larger one shifting and subtracting, one step per bit of the quotient.
[[gnu::noinline]] constexpr std::uint64_t udiv64(std::uint64_t a, std::uint64_t d,
                                                 std::uint64_t* rem = nullptr) {
  std::uint64_t q = 0;
  if (d >> 16 == 0) {
    if (d != 0) {
      const auto d32 = static_cast<std::uint32_t>(d);
      const auto hi = static_cast<std::uint32_t>(a >> 32), lo = static_cast<std::uint32_t>(a);
      const std::uint32_t q_hi = hi / d32;
      const std::uint32_t p_mid = ((hi - q_hi * d32) << 16) | (lo >> 16);
      const std::uint32_t q_mid = p_mid / d32;
      const std::uint32_t p_lo = ((p_mid - q_mid * d32) << 16) | (lo & 0xFFFFu);
      const std::uint32_t q_lo = p_lo / d32;
      q = (std::uint64_t{q_hi} << 32) | (q_mid << 16 | q_lo);
      a = p_lo - q_lo * d32;
    }
  } else if (a >= d) {
    // d * 2^s has the bit length of a: it cannot wrap.
    unsigned s = bit_length(a) - bit_length(d);
    d = shl64(d, s);
    for (++s; s > 0; --s, d >>= 1) {
      q <<= 1;
      if (a >= d) {
        a -= d;
        q |= 1;
      }
    }
  }
  if (rem != nullptr) *rem = a;
  return q;
}

// n / d rounded to nearest, ties away from zero: exact for every n and d != 0, except
// INT64_MIN / -1 (2^63), which saturates to INT64_MAX. d == 0 saturates by the sign of n
// (0 for n == 0).
constexpr std::int64_t div_round(std::int64_t n, std::int64_t d) {
  const bool neg = (n < 0) != (d < 0);
  const std::uint64_t an = magnitude(n);
  if (d == 0) return an == 0 ? 0 : (n < 0 ? INT64_MIN : INT64_MAX);
  const std::uint64_t ad = magnitude(d);
  // an + ad / 2 <= 2^63 + 2^62: no wrap in 64 unsigned bits.
  return signed_of(udiv64(an + ad / 2, ad), neg);
}

}  // namespace ldm::fx

namespace ldm::fx {

// Division of several numerators by one divisor through a single reciprocal: a 31-bit inverse
// of the divisor (one 32-bit division and a Newton step, no 64-bit division), then one
// 32 x 32 -> 64-bit multiply per quotient.
class Reciprocal {
 public:
  // Any d != 0 (d == 0 is treated as 1).
  constexpr explicit Reciprocal(std::int64_t d) : neg_{d < 0} {
    std::uint64_t a = magnitude(d);
    if (a == 0) a = 1;
    // Normalise |d| into [2^30, 2^31): |d| ~= dn * 2^exp_, dn rounded when bits are dropped.
    exp_ = static_cast<int>(bit_length(a)) - 31;
    std::uint32_t dn;
    if (exp_ > 0) {
      const auto e = static_cast<unsigned>(exp_);
      const std::uint64_t r = shr64(a + shl64(1, e - 1), e);
      if (r >> 31 != 0) {  // rounding carried into bit 31
        dn = 1u << 30;
        ++exp_;
      } else {
        dn = static_cast<std::uint32_t>(r);
      }
    } else {
      dn = static_cast<std::uint32_t>(shl64(a, static_cast<unsigned>(-exp_)));
    }
    inv_ = inverse(dn);
  }
  // n * 2^sh / d rounded to nearest, within 1/2 + |n * 2^sh / d| * 2^-29 of the exact value, so
  // exact for the integer quotients below 2^28. Any int64 n and |sh| < 64; a result beyond
  // int64 saturates.
  constexpr std::int64_t div(std::int64_t n, int sh) const {
    const std::uint64_t a = magnitude(n);
    const auto hi = static_cast<std::uint32_t>(a >> 32);
    // The top 32 bits of |n| (truncated, relative error below 2^-31): |n| ~= an * 2^dropped.
    std::uint32_t an;
    int dropped;
    if (hi != 0) {
      const int lead = static_cast<int>(bit_length(hi));  // 1..32
      dropped = lead;
      an = static_cast<std::uint32_t>(a >> lead);
    } else {
      an = static_cast<std::uint32_t>(a);
      dropped = 0;
    }
    const std::uint64_t p = std::uint64_t{an} * inv_;  // < 2^63: q = p * 2^(sh + dropped - exp_ - 61)
    const int right = 61 + exp_ - sh - dropped;
    std::uint64_t q;
    if (right > 0) {
      q = right >= 64 ? 0 : ((p >> (right - 1)) + 1) >> 1;
    } else {
      q = right <= -63 || (p >> (63 + right)) != 0 ? (p == 0 ? 0 : ~std::uint64_t{0}) : p << -right;
    }
    return signed_of(q, neg_ != (n < 0));
  }

  // round(2^61 / dn) for dn in [2^30, 2^31): a 16-bit estimate by one 32-bit division, one
  // Newton step to 30 bits, then the exact correction by the remainder.
  static constexpr std::uint32_t inverse(std::uint32_t dn) {
    const std::uint32_t x0 = 0xFFFF'FFFFu / (dn >> 15);  // ~ 2^47 / dn, 16 bits, <= 2^17
    std::uint64_t x = std::uint64_t{x0} << 14;           // ~ 2^61 / dn, within 2^-14 relative
    // x += x (2^61 - dn x) / 2^61, with the error term kept in 64 bits (|e| < 2^48).
    const auto e = static_cast<std::int64_t>((std::uint64_t{1} << 61) - std::uint64_t{dn} * x);
    const std::int64_t corr = static_cast<std::int64_t>(x) * (e >> 16) >> 45;  // |x (e >> 16)| < 2^63
    x = static_cast<std::uint64_t>(static_cast<std::int64_t>(x) + corr);
    // Now within a few units: settle on round(2^61 / dn) by the remainder r = 2^61 - dn x.
    // round: -dn / 2 <= r < dn / 2 (ties up).
    std::int64_t r = static_cast<std::int64_t>((std::uint64_t{1} << 61) - std::uint64_t{dn} * x);
    const std::int64_t d = dn;
    while (2 * r >= d) {
      ++x;
      r -= d;
    }
    while (2 * r < -d) {
      --x;
      r += d;
    }
    return static_cast<std::uint32_t>(x);
  }

 private:
  std::uint32_t inv_ = 0;
  int exp_ = 0;
  bool neg_ = false;
};

}  // namespace ldm::fx
