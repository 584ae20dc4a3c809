// Strong types for what must not be mixed: ticks, tick stamps, duty and positions.
// No implicit conversions; every constructor and accessor names its unit.
#pragma once

#include <compare>
#include <cstdint>

#include "ldm/fixed.hpp"

namespace ldm {

// A signed PWM duty in Q16: 65536 is +100 %, -65536 is -100 %. Sign is the bridge direction.
// Any int32 can be held (is_valid() tells the playable ones, within +-100 %); arithmetic on
// duties saturates at +-(2^31 - 1), so it never wraps.
class Duty {
 public:
  static constexpr std::int32_t kOne = 65536;
  constexpr Duty() = default;
  static constexpr Duty from_q16(std::int32_t q16) { return Duty{q16}; }
  // Duty in hundredths of a percent (1500 = 15 %), rounded to the nearest Q16 step (ties away
  // from zero): exact for |centi_pct| <= 327'679'999 (|q16| < 2^31); beyond that it saturates
  // to +-(2^31 - 1).
  static constexpr Duty from_centi_pct(std::int32_t centi_pct) {
    const std::int64_t num = std::int64_t{centi_pct} * kOne;  // |num| < 2^47
    const auto mag = static_cast<std::int64_t>(fx::udiv64(fx::magnitude(num) + 5000, 10000));
    const std::int64_t q = num >= 0 ? mag : -mag;
    return Duty{q > INT32_MAX ? INT32_MAX : q < -INT32_MAX ? -INT32_MAX : static_cast<std::int32_t>(q)};
  }
  static constexpr Duty full() { return Duty{kOne}; }
  constexpr std::int32_t q16() const { return q16_; }
  // -d; -INT32_MIN saturates to INT32_MAX.
  constexpr Duty operator-() const { return Duty{q16_ == INT32_MIN ? INT32_MAX : -q16_}; }
  // |d|; |INT32_MIN| saturates to INT32_MAX.
  constexpr Duty magnitude() const { return q16_ < 0 ? -*this : *this; }
  // Clamp into [-limit, +limit]; limit must be non-negative (a negative one clamps to its
  // negation, wrapped, never undefined behaviour). As cheap as the plain form: it runs in the
  // tick at each stage change.
  constexpr Duty clamped(Duty limit) const {
    if (q16_ > limit.q16_) return limit;
    const Duty low{wrap_negate(limit.q16_)};
    if (q16_ < low.q16_) return low;
    return *this;
  }
  constexpr bool is_valid() const { return q16_ >= -kOne && q16_ <= kOne; }
  friend constexpr auto operator<=>(Duty, Duty) = default;

 private:
  constexpr explicit Duty(std::int32_t q16) : q16_{q16} {}
  // -v by two's complement (INT32_MIN stays INT32_MIN), without the signed overflow.
  static constexpr std::int32_t wrap_negate(std::int32_t v) {
    const std::uint32_t n = 0u - static_cast<std::uint32_t>(v);
    return n <= static_cast<std::uint32_t>(INT32_MAX)
               ? static_cast<std::int32_t>(n)
               : static_cast<std::int32_t>(n - 0x80000000u) + INT32_MIN;
  }
  std::int32_t q16_ = 0;
};

// A number of scheduler ticks (a duration). 0 .. 2^32 - 1.
class Ticks {
 public:
  constexpr Ticks() = default;
  constexpr explicit Ticks(std::uint32_t count) : count_{count} {}
  constexpr std::uint32_t count() const { return count_; }
  friend constexpr auto operator<=>(Ticks, Ticks) = default;

 private:
  std::uint32_t count_ = 0;
};

// A point on the free-running tick counter. Wraps at 2^32; compare only with before()/after(),
// which are exact while the two stamps are less than 2^31 ticks apart.
class TickStamp {
 public:
  constexpr TickStamp() = default;
  constexpr explicit TickStamp(std::uint32_t raw) : raw_{raw} {}
  constexpr std::uint32_t raw() const { return raw_; }
  constexpr TickStamp operator+(Ticks d) const { return TickStamp{raw_ + d.count()}; }
  // Signed distance this - earlier, in ticks (wrap-safe).
  constexpr std::int32_t since(TickStamp earlier) const {
    return static_cast<std::int32_t>(raw_ - earlier.raw_);
  }
  constexpr bool before(TickStamp other) const { return since(other) < 0; }
  constexpr bool after(TickStamp other) const { return since(other) > 0; }
  friend constexpr bool operator==(TickStamp, TickStamp) = default;

 private:
  std::uint32_t raw_ = 0;
};

// A position along the stroke in nanometres, measured from the spring's rest point (duty 0).
// Range: |x| < 2^30 nm (about 1.07 m), which the planner checks.
class PositionNm {
 public:
  constexpr PositionNm() = default;
  constexpr explicit PositionNm(std::int32_t nm) : nm_{nm} {}
  constexpr std::int32_t nm() const { return nm_; }
  friend constexpr auto operator<=>(PositionNm, PositionNm) = default;

 private:
  std::int32_t nm_ = 0;
};

}  // namespace ldm
