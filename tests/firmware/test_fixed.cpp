// Fixed-point helpers and strong unit types: exactness at the edges of their documented ranges.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>

#include "ldm/fixed.hpp"
#include "ldm/units.hpp"

namespace {

using namespace ldm;

static_assert(fx::shift_round(3, 1) == 2 && fx::shift_round(-3, 1) == -2 && fx::shift_round(1, 1) == 1);
static_assert(fx::isqrt(0) == 0 && fx::isqrt(15) == 3 && fx::isqrt(16) == 4);
static_assert(fx::isqrt(UINT64_MAX) == 0xFFFFFFFFu);
static_assert(fx::div_round(7, 2) == 4 && fx::div_round(-7, 2) == -4 && fx::div_round(7, -2) == -4);
static_assert(Duty::from_centi_pct(10000).q16() == Duty::kOne);
static_assert(Duty::from_centi_pct(-1500).q16() == -9830);
static_assert(Duty::from_q16(70000).clamped(Duty::full()) == Duty::full());
static_assert(Duty::from_q16(-70000).clamped(Duty::from_q16(100)).q16() == -100);
static_assert(TickStamp{5}.since(TickStamp{0xFFFFFFFEu}) == 7);  // wraps
static_assert(TickStamp{0xFFFFFFFEu}.before(TickStamp{5}));

TEST(Fixed, IsqrtMatchesFloorSqrtAcrossMagnitudes) {
  for (std::uint64_t v = 1; v < (std::uint64_t{1} << 62); v = v * 3 + 1) {
    const std::uint64_t r = fx::isqrt(v);
    EXPECT_LE(r * r, v) << v;
    EXPECT_GT((r + 1) * (r + 1), v) << v;
  }
}

TEST(Fixed, MulQRoundsToNearest) {
  // 0.75 * 0.5 in Q30, and a product that only fits because the intermediate is 64-bit.
  EXPECT_EQ(fx::mul_q(3 << 28, 1 << 29, 30), 3 << 27);
  EXPECT_EQ(fx::mul_q(INT32_MAX, INT32_MAX, 31), 2147483646);
  EXPECT_EQ(fx::mul_q(-5, 1, 1), -3);  // ties away from zero
}

TEST(Fixed, SaturateClampsIntoInt32) {
  EXPECT_EQ(fx::saturate_i32(std::int64_t{1} << 40), INT32_MAX);
  EXPECT_EQ(fx::saturate_i32(-(std::int64_t{1} << 40)), INT32_MIN);
  EXPECT_EQ(fx::saturate_i32(-12), -12);
}

// Values through a volatile so the calls run at run time (under UBSan too), not folded.
template <class T>
T opaque(T v) {
  volatile T x = v;
  return x;
}

// Issue item 3: Reciprocal promised a relative error below 2^-30 but truncated small quotients by
// one (378 * 8 / 3 gave 1007). Now: rounded, within 1/2 + |q| 2^-29, exact for integer quotients
// below 2^28.
TEST(Fixed, ReciprocalIsWithinItsStatedErrorAndExactForSmallIntegerQuotients) {
  EXPECT_EQ(fx::Reciprocal{opaque<std::int64_t>(3)}.div(opaque<std::int64_t>(378), 3), 1008);
  // Every exact integer quotient below 2^28, for divisors and shifts across the range.
  std::mt19937_64 g{3};
  for (int i = 0; i < 200000; ++i) {
    const std::int64_t d = static_cast<std::int64_t>(g() >> (g() % 62 + 2)) + 1;
    const std::int64_t q = static_cast<std::int64_t>(g() % (std::uint64_t{1} << 28));
    if (d > INT64_MAX / (q + 1)) continue;
    const std::int64_t n = d * q;
    const int sign = (g() & 1) != 0 ? -1 : 1;
    ASSERT_EQ(fx::Reciprocal{sign * d}.div(n, 0), sign * q) << n << " / " << sign * d;
  }
  // The stated bound on random operands, shifts included.
  for (int i = 0; i < 200000; ++i) {
    std::int64_t d = static_cast<std::int64_t>(g() >> (g() % 63));
    if (d == 0) d = 1;
    if ((g() & 1) != 0) d = -d;
    std::int64_t n = static_cast<std::int64_t>(g() >> (g() % 63));
    if ((g() & 1) != 0) n = -n;
    const int sh = static_cast<int>(g() % 48) - 8;
    const long double exact =
        static_cast<long double>(n) * std::ldexp(1.0L, sh) / static_cast<long double>(d);
    if (std::fabs(exact) > 9e18L) continue;
    const long double err = std::fabs(static_cast<long double>(fx::Reciprocal{d}.div(n, sh)) - exact);
    ASSERT_LE(err, 0.5L + std::fabs(exact) * std::ldexp(1.0L, -29)) << n << " * 2^" << sh << " / " << d;
  }
  // Its inverse is round(2^61 / dn) across the whole normalised range, edges included.
  for (std::uint32_t dn : {1u << 30, (1u << 30) + 1, 1518500250u, (1u << 31) - 2, (1u << 31) - 1}) {
    const long double exact = std::ldexp(1.0L, 61) / dn;
    EXPECT_EQ(fx::Reciprocal::inverse(dn), static_cast<std::uint32_t>(std::floor(exact + 0.5L))) << dn;
  }
}

// Issue item 3: div_round(INT64_MIN, 3) and shift_round(INT64_MAX, 1) were undefined (an
// intermediate overflowed); they are now exact, and the one quotient beyond int64 saturates.
TEST(Fixed, DivRoundAndShiftRoundAreExactAtTheEdges) {
  EXPECT_EQ(fx::div_round(opaque(INT64_MIN), 3), -3074457345618258603);  // -3074457345618258602.67
  EXPECT_EQ(fx::div_round(opaque(INT64_MIN), -3), 3074457345618258603);
  EXPECT_EQ(fx::div_round(opaque(INT64_MAX), 2), 4611686018427387904);  // ...903.5, ties away
  EXPECT_EQ(fx::div_round(opaque(INT64_MIN), 1), INT64_MIN);
  EXPECT_EQ(fx::div_round(opaque(INT64_MIN), -1), INT64_MAX);  // 2^63: saturates
  EXPECT_EQ(fx::div_round(opaque(INT64_MIN), INT64_MIN), 1);
  EXPECT_EQ(fx::div_round(opaque<std::int64_t>(5), 0), INT64_MAX);
  EXPECT_EQ(fx::div_round(opaque<std::int64_t>(-5), 0), INT64_MIN);
  EXPECT_EQ(fx::div_round(opaque<std::int64_t>(0), 0), 0);
  EXPECT_EQ(fx::shift_round(opaque(INT64_MAX), 1), std::int64_t{1} << 62);  // ...903.5, ties away
  EXPECT_EQ(fx::shift_round(opaque(INT64_MIN), 1), -(std::int64_t{1} << 62));
  EXPECT_EQ(fx::shift_round(opaque(INT64_MIN), 63), -1);
  EXPECT_EQ(fx::shift_round(opaque(INT64_MAX), 63), 1);
  EXPECT_EQ(fx::shift_round(opaque(INT64_MAX), 64), 0);
  EXPECT_EQ(fx::abs64(opaque(INT64_MIN)), INT64_MAX);
  EXPECT_EQ(fx::magnitude(opaque(INT64_MIN)), std::uint64_t{1} << 63);
  // mul_q's stated range, at its edge: |a * b| just below 2^63.
  EXPECT_EQ(fx::mul_q(opaque<std::int64_t>(3037000499), 3037000499, 32), 2147483647);  // 9.22e18 / 2^32
}

// udiv64 replaces libgcc's 64-bit division (700 bytes of flash on the Cortex-M3): quotient and
// remainder exact for every dividend and divisor, on both of its paths (divisors below 2^16 by
// 32-bit divisions of 16-bit digits, larger ones bit by bit), against the native division; with
// the shift helpers and top_bits beside it.
TEST(Fixed, Udiv64IsTheExactQuotientAndRemainderOnBothPaths) {
  std::mt19937_64 g{21};
  int checked = 0;
  for (int i = 0; i < 200000; ++i) {
    const std::uint64_t a = g() >> (g() % 64);
    std::uint64_t d = g() >> (g() % 64);
    if (i % 3 == 0) d &= 0xFFFF;  // the digit path, often
    if (d == 0) continue;
    std::uint64_t r = 0;
    const std::uint64_t q = fx::udiv64(opaque(a), d, &r);
    ASSERT_EQ(q, a / d) << a << " / " << d;
    ASSERT_EQ(r, a % d) << a << " % " << d;
    ++checked;
  }
  EXPECT_GT(checked, 190000);
  for (const std::uint64_t d :
       {std::uint64_t{1}, std::uint64_t{0xFFFF}, std::uint64_t{0x10000}, ~std::uint64_t{0}}) {
    for (const std::uint64_t a : {std::uint64_t{0}, d - 1, d, ~std::uint64_t{0}}) {
      std::uint64_t r = 0;
      EXPECT_EQ(fx::udiv64(opaque(a), d, &r), a / d) << a << " / " << d;
      EXPECT_EQ(r, a % d) << a << " % " << d;
    }
  }
  std::uint64_t r = 7;
  EXPECT_EQ(fx::udiv64(opaque<std::uint64_t>(12345), 0, &r), 0u);  // d == 0: 0, remainder a
  EXPECT_EQ(r, 12345u);
  static_assert(fx::udiv64(std::uint64_t{1} << 63, 3) == (std::uint64_t{1} << 63) / 3);
  static_assert(fx::udiv64(~std::uint64_t{0}, 0x12345) == ~std::uint64_t{0} / 0x12345);
  EXPECT_EQ(fx::shr64(opaque(~std::uint64_t{0}), 63), 1u);
  EXPECT_EQ(fx::shr64(opaque(~std::uint64_t{0}), 64), 0u);
  EXPECT_EQ(fx::shl64(opaque<std::uint64_t>(1), 63), std::uint64_t{1} << 63);
  EXPECT_EQ(fx::shl64(opaque<std::uint64_t>(1), 64), 0u);
  int s = -1;
  EXPECT_EQ(fx::top_bits(opaque(~std::uint64_t{0}), 16, s), 0xFFFFu);
  EXPECT_EQ(s, 48);
  EXPECT_EQ(fx::top_bits(opaque<std::uint64_t>(12345), 16, s), 12345u);
  EXPECT_EQ(s, 0);
}

// Issue item 3: Duty::magnitude(INT32_MIN) and -Duty were undefined and from_centi_pct(INT32_MAX)
// wrapped; they saturate now, and from_centi_pct is exact up to the edge it states.
TEST(Units, DutyArithmeticSaturatesInsteadOfWrapping) {
  EXPECT_EQ(Duty::from_q16(opaque(INT32_MIN)).magnitude().q16(), INT32_MAX);
  EXPECT_EQ((-Duty::from_q16(opaque(INT32_MIN))).q16(), INT32_MAX);
  EXPECT_EQ(Duty::from_q16(opaque(-5)).magnitude().q16(), 5);
  EXPECT_EQ(Duty::from_centi_pct(opaque(INT32_MAX)).q16(), INT32_MAX);
  EXPECT_EQ(Duty::from_centi_pct(opaque(INT32_MIN)).q16(), -INT32_MAX);
  EXPECT_EQ(Duty::from_centi_pct(opaque(327'679'999)).q16(), 2'147'483'641);  // the exact edge
  EXPECT_EQ(Duty::from_centi_pct(opaque(-327'679'999)).q16(), -2'147'483'641);
  EXPECT_EQ(Duty::from_centi_pct(opaque(327'680'000)).q16(), INT32_MAX);  // 2^31: saturates
  EXPECT_EQ(Duty::from_q16(opaque(INT32_MIN)).clamped(Duty::full()), -Duty::full());
}

TEST(Units, TickStampOrderingIsWrapSafe) {
  const TickStamp late{3};
  const TickStamp early{0xFFFFFFF0u};
  EXPECT_TRUE(early.before(late));
  EXPECT_TRUE(late.after(early));
  EXPECT_EQ((early + Ticks{19}).raw(), 3u);
}

}  // namespace
