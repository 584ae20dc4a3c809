// The static duty-to-position curve (the paper's Figure 7): an optional table of measured rest
// positions against duty, for a drive whose spring or force constant is not linear over the
// stroke. Integer-only, no heap.
//
// What it is
// ----------
// Up to kMaxPoints points (duty u_i in Q16, rest x_i in nm), strictly increasing in both. Between
// two points the curve is the straight line through them; below the first and above the last it
// is the end segment extended, so every duty has a rest and every position a duty (a table
// measured over the duties a drive uses needs no more). Ranges, checked by make_curve:
//   2 .. 16 points; |u_i| <= 65536 (+-100 %); |x_i| < 2^30 nm (PositionNm's range);
//   u_i and x_i strictly increasing (no duplicate duty, no flat or falling segment);
//   every segment's slope, its gain g_i = (x_{i+1} - x_i) 2^16 / (u_{i+1} - u_i), within the
//   model's documented gain range, 1e3 .. 2^29 nm per full duty (ModelSpec);
//   the end segments extended to -100 % and +100 % duty stay within |x| < 2^30 nm.
//
// What uses it (the App, when AppConfig::curve is set; without one every user below takes the
// linear model's gain, bit for bit as before):
//   - rest_nm(d): the rest held by a duty. The estimator's rest each stage (estimator.hpp), the
//     prediction of the plan's start (predict.hpp), the target of an uploaded profile (the rest of
//     its hold), App::rest_nm (the CAN node's stop edges).
//   - hold_q16(x): the duty that holds x, by inverse interpolation. The hold of every move (the
//     optimal one through plan_on_curve, planner.hpp, and the paper's kinds), App::hold_duty (the
//     start's hold in the simulator).
//   - duty_q30(x) and segment_scale_q30: the chord the optimal move plans with (plan_on_curve,
//     planner::map_onto_curve).
//
// Memory: 192 bytes (the points and each segment's gain, for a forward lookup without a
// division in the tick interrupt). The App holds a pointer to it (4 bytes): a board keeps its
// table constexpr in flash, a host wherever it likes, the CAN node the tables uploaded to it
// (built in place: set_point(), complete()), handed over with App::set_curve().
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "ldm/expected.hpp"
#include "ldm/fixed.hpp"
#include "ldm/units.hpp"

namespace ldm {

namespace curve_detail {
// v / 2^S rounded to nearest, ties away from zero (fx::shift_round's rounding) for a constant S,
// |v| < 2^63: a few instructions inline, where the tick wants them.
template <unsigned S>
constexpr std::int64_t round_shift(std::int64_t v) {
  constexpr std::int64_t half = std::int64_t{1} << (S - 1);
  return v >= 0 ? (v + half) >> S : -((half - v) >> S);
}
}  // namespace curve_detail

struct CurvePoint {
  Duty duty;        // Q16, within +-100 %
  PositionNm rest;  // where the coil comes to rest with that duty held
  friend constexpr bool operator==(CurvePoint, CurvePoint) = default;
};

enum class CurveError : std::uint8_t {
  too_few_points,            // fewer than 2
  too_many_points,           // more than Curve::kMaxPoints
  duty_out_of_range,         // a duty beyond +-100 %
  position_out_of_range,     // a rest at or beyond +-2^30 nm
  duties_not_increasing,     // a duty equal to (a duplicate) or below the one before
  positions_not_increasing,  // a rest equal to or below the one before (the curve must rise)
  slope_out_of_range,        // a segment's gain outside 1e3 .. 2^29 nm per full duty
  reach_out_of_range,        // the end segments extended to +-100 % duty leave +-2^30 nm
};

constexpr const char* to_string(CurveError e) {
  switch (e) {
    case CurveError::too_few_points: return "a curve needs at least 2 points";
    case CurveError::too_many_points: return "a curve holds at most 16 points";
    case CurveError::duty_out_of_range: return "a duty is beyond +-100 %";
    case CurveError::position_out_of_range: return "a rest position is beyond +-2^30 nm (1.07 m)";
    case CurveError::duties_not_increasing: return "duties must increase strictly (no duplicates)";
    case CurveError::positions_not_increasing: return "rest positions must increase strictly with duty";
    case CurveError::slope_out_of_range: return "a segment's slope is outside 1 um..0.54 m per full duty";
    case CurveError::reach_out_of_range:
      return "the end segments extended to +-100 % duty reach beyond +-2^30 nm (1.07 m)";
  }
  return "unknown curve error";
}

class Curve {
 public:
  static constexpr std::size_t kMaxPoints = 16;
  // duty_q30's unit: 2^-30 of full duty (Q16 with 14 more bits).
  static constexpr unsigned kFineBits = 14;

  constexpr std::size_t size() const { return count_; }
  constexpr CurvePoint point(std::size_t i) const {
    return CurvePoint{Duty::from_q16(duty_q16_[i]), PositionNm{rest_nm_[i]}};
  }
  // Gain of segment i (between points i and i + 1), nm per full duty, rounded to nearest.
  constexpr std::int32_t segment_gain(std::size_t i) const { return gain_[i]; }

  // The segment a duty falls on: the last i <= size() - 2 with u_i <= d, else 0. Four steps of a
  // binary search (8, 4, 2, 1: every index up to 14).
  constexpr std::size_t segment_of_duty(std::int32_t q16) const { return segment_of(duty_q16_, q16); }
  // The segment a position falls on: the last i <= size() - 2 with x_i <= x, else 0.
  constexpr std::size_t segment_of_rest(std::int32_t x_nm) const { return segment_of(rest_nm_, x_nm); }

  // The rest held by duty d: x_i + (d - u_i) g_i / 2^16 on d's segment, rounded to nearest (ties
  // away from zero), with g_i the segment's gain rounded to a whole nm per full duty: exact at
  // the points, within 1.5 nm of the straight line between them (g_i's rounding moves it by at
  // most |d - u_i| / 2^17 <= 1 nm, the result's by 0.5). A duty beyond +-100 % is taken as
  // +-100 %; then |result| < 2^30 + 2.
  // One binary search and one 32 x 32 -> 64-bit product: no division (the estimator runs it in the
  // tick interrupt at each stage change).
  constexpr std::int32_t rest_nm(Duty d) const {
    const std::int32_t q = d.q16() > Duty::kOne ? Duty::kOne : d.q16() < -Duty::kOne ? -Duty::kOne : d.q16();
    const std::size_t i = segment_of_duty(q);
    return rest_nm_[i] + static_cast<std::int32_t>(
                             curve_detail::round_shift<16>(std::int64_t{q - duty_q16_[i]} * gain_[i]));
  }

  // The duty that holds x, in Q16: u_i + (x - x_i) (u_{i+1} - u_i) / (x_{i+1} - x_i) on x's
  // segment, rounded once to nearest (ties away from zero), exactly. Any int32 x (beyond the
  // points, the end segments extended): the result may lie beyond +-100 %, for the caller to
  // check against its limit.
  constexpr std::int64_t hold_q16(std::int32_t x_nm) const { return inverse(x_nm, 0); }
  // The same in units of 2^-30 of full duty (14 more bits), for the chord.
  constexpr std::int64_t duty_q30(std::int32_t x_nm) const { return inverse(x_nm, kFineBits); }

  // gain * (u_{i+1} - u_i) / (x_{i+1} - x_i) in Q30 (the factor from positions on segment i to
  // positions on a line of that gain through the same duties), rounded to nearest. gain <= 2^29.
  constexpr std::int64_t segment_scale_q30(std::size_t i, std::int64_t gain) const {
    const std::int64_t du = std::int64_t{duty_q16_[i + 1]} - duty_q16_[i];  // (0, 2^17]
    const std::int64_t dx = std::int64_t{rest_nm_[i + 1]} - rest_nm_[i];    // (0, 2^31)
    return fx::div_round(gain * du * (std::int64_t{1} << kFineBits), dx);   // < 2^60 / dx
  }

  // Building a table in place, a point at a time (an upload over CAN: no second copy of the
  // points). set_point(i, p) for i = 0..n-1 makes the table invalid (size 0) until complete(n)
  // has checked points 0..n-1 as make_curve does and made it whole; nothing may use the table in
  // between. complete() returns false, the rule in `error` and the point that broke it in
  // `bad_point` (as make_curve), leaving the table invalid.
  constexpr void set_point(std::size_t i, CurvePoint p) {
    count_ = 0;
    duty_q16_[i] = p.duty.q16();
    rest_nm_[i] = p.rest.nm();
  }
  constexpr bool complete(std::size_t n, CurveError& error, std::size_t& bad_point);

 private:
  constexpr std::size_t segment_of(const std::array<std::int32_t, kMaxPoints>& v, std::int32_t key) const {
    std::size_t lo = 0;
    const std::size_t top = count_ - 2u;
    for (std::size_t step = 8; step != 0; step >>= 1)
      if (lo + step <= top && v[lo + step] <= key) lo += step;
    return lo;
  }
  // |x - x_i| < 1.5 * 2^31 and du * 2^bits <= 2^31, so the product stays below 2^63.
  constexpr std::int64_t inverse(std::int32_t x_nm, unsigned bits) const {
    const std::size_t i = segment_of_rest(x_nm);
    const std::int64_t du = std::int64_t{duty_q16_[i + 1]} - duty_q16_[i];
    const std::int64_t dx = std::int64_t{rest_nm_[i + 1]} - rest_nm_[i];
    const std::int64_t base = std::int64_t{duty_q16_[i]} * (std::int64_t{1} << bits);
    return base + fx::div_round((std::int64_t{x_nm} - rest_nm_[i]) * (du * (std::int64_t{1} << bits)), dx);
  }

  std::array<std::int32_t, kMaxPoints> duty_q16_{};
  std::array<std::int32_t, kMaxPoints> rest_nm_{};
  std::array<std::int32_t, kMaxPoints - 1> gain_{};
  std::uint8_t count_ = 0;
};

// Checks the points against the ranges above (in order: the count, then point by point its duty,
// its rest, the order against the one before and the segment's slope, then the reach of the
// extended ends) and completes the table.
constexpr bool Curve::complete(std::size_t n, CurveError& error, std::size_t& bad_point) {
  constexpr std::int32_t kPositionLimit = 1 << 30;
  count_ = 0;
  bad_point = 0;
  const auto fail = [&](CurveError e) {
    error = e;
    return false;
  };
  if (n < 2) return fail(CurveError::too_few_points);
  if (n > kMaxPoints) return fail(CurveError::too_many_points);
  for (std::size_t i = 0; i < n; ++i) {
    bad_point = i;
    const std::int32_t u = duty_q16_[i];
    const std::int32_t x = rest_nm_[i];
    if (u < -Duty::kOne || u > Duty::kOne) return fail(CurveError::duty_out_of_range);
    if (x <= -kPositionLimit || x >= kPositionLimit) return fail(CurveError::position_out_of_range);
    if (i > 0) {
      if (u <= duty_q16_[i - 1]) return fail(CurveError::duties_not_increasing);
      if (x <= rest_nm_[i - 1]) return fail(CurveError::positions_not_increasing);
      const std::int64_t dx = std::int64_t{x} - rest_nm_[i - 1];   // < 2^31
      const std::int64_t du = std::int64_t{u} - duty_q16_[i - 1];  // <= 2^17
      const std::int64_t g = fx::div_round(dx * Duty::kOne, du);   // < 2^47
      if (g < 1000 || g > (std::int64_t{1} << 29)) return fail(CurveError::slope_out_of_range);
      gain_[i - 1] = static_cast<std::int32_t>(g);
    }
  }
  bad_point = 0;
  // The extended ends, as rest_nm computes them (in 64 bits here: they may be out of range).
  const std::size_t last = n - 2;
  const std::int64_t low =
      rest_nm_[0] + curve_detail::round_shift<16>((std::int64_t{-Duty::kOne} - duty_q16_[0]) * gain_[0]);
  const std::int64_t high = rest_nm_[last] + curve_detail::round_shift<16>(
                                                 (std::int64_t{Duty::kOne} - duty_q16_[last]) * gain_[last]);
  if (low <= -kPositionLimit || high >= kPositionLimit) return fail(CurveError::reach_out_of_range);
  count_ = static_cast<std::uint8_t>(n);
  return true;
}

// The same from a list of points: the table, or the rule broken (and in `bad_point` the point
// that broke it: the later point of a segment; 0 for the count and the reach).
constexpr Expected<Curve, CurveError> make_curve(std::span<const CurvePoint> points, std::size_t& bad_point) {
  using R = Expected<Curve, CurveError>;
  bad_point = 0;
  if (points.size() > Curve::kMaxPoints) return R::failure(CurveError::too_many_points);
  Curve c;
  for (std::size_t i = 0; i < points.size(); ++i) c.set_point(i, points[i]);
  CurveError error{};
  if (!c.complete(points.size(), error, bad_point)) return R::failure(error);
  return c;
}
constexpr Expected<Curve, CurveError> make_curve(std::span<const CurvePoint> points) {
  std::size_t bad_point = 0;
  return make_curve(points, bad_point);
}

}  // namespace ldm
