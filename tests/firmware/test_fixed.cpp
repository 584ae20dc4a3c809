// Fixed-point helpers and strong unit types: exactness at the edges of their documented ranges.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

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

TEST(Units, TickStampOrderingIsWrapSafe) {
  const TickStamp late{3};
  const TickStamp early{0xFFFFFFF0u};
  EXPECT_TRUE(early.before(late));
  EXPECT_TRUE(late.after(early));
  EXPECT_EQ((early + Ticks{19}).raw(), 3u);
}

}  // namespace
