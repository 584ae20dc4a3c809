// The time-optimal profile generator: full drive toward the target, full drive against, hold;
// switch instants solved on the tick grid, plus the two fractional trim ticks that land the
// move exactly at rest on target. Integer-only, bounded work, no heap.
#pragma once

#include <cstdint>

#include "ldm/expected.hpp"
#include "ldm/fixed.hpp"
#include "ldm/model.hpp"
#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

enum class PlanError : std::uint8_t {
  duty_limit_invalid,   // limit not in (0, 100 %]
  target_not_holdable,  // |hold duty| must be strictly below the limit
  state_out_of_range,   // |x|, |v / w| must be below 2^30 nm
  move_too_long,        // an arc would exceed Model::kMaxArcTicks ticks
  no_trim_solution,     // no pair of trim duties within the limit near the optimum
};

constexpr const char* to_string(PlanError e) {
  switch (e) {
    case PlanError::duty_limit_invalid: return "duty limit must be in (0, 100] %";
    case PlanError::target_not_holdable: return "target needs a hold duty at or beyond the duty limit";
    case PlanError::state_out_of_range: return "start state outside +-2^30 nm";
    case PlanError::move_too_long: return "move longer than the planner's 65535-tick arcs";
    case PlanError::no_trim_solution: return "no trim duties within the limit (internal)";
  }
  return "unknown plan error";
}

// The optimal profile and how it was built (for tests, tools and status).
struct OptimalPlan {
  Profile profile;
  std::int8_t first_sign = 1;     // +1: the first arc drives at +limit
  std::uint32_t switch_tick = 0;  // index of the tick carrying the reversal (trim duty 1)
  std::uint32_t end_tick = 0;     // ticks until the hold starts (the last carries trim duty 2)
  Duty trim1{};                   // duty of the reversal tick
  Duty trim2{};                   // duty of the last tick before the hold
  Duty hold{};
  std::int32_t goal_nm = 0;  // rest position of the hold duty (the target, rounded)
  // Effective continuous instants in ticks * 2^16: the reversal and the start of the hold,
  // from the trim duties read as the fraction of their tick spent at each neighbouring level.
  std::int64_t switch_q16 = 0;
  std::int64_t end_q16 = 0;
};

namespace detail {

// Last offset n (counted from s, which must satisfy pred) for which pred holds under the duty
// whose rest position is eq_nm, assuming pred holds on [0, n*] and fails on (n*, 2 n* + 1]:
// exponential search then successive approximation, at most 2 * kPowers steps.
struct Reach {
  std::uint32_t ticks;
  State state;
  bool saturated;
};

template <class Pred>
constexpr Reach last_true(const Model& m, State s, std::int32_t eq_nm, Pred pred, unsigned first_k = 0) {
  // A caller that knows the answer is at least 2^first_k starts there (one step, not
  // first_k + 1); if the guess overshoots, the search starts from the first tick.
  unsigned k = first_k;
  State cand = m.step(s, eq_nm, k);
  if (!pred(cand)) {
    if (k == 0) return Reach{0, s, false};
    k = 0;
    cand = m.step(s, eq_nm, 0);
    if (!pred(cand)) return Reach{0, s, false};
  }
  s = cand;
  std::uint32_t n = std::uint32_t{1} << k;
  for (;;) {
    if (k >= Model::kPowers) return Reach{n, s, true};
    cand = m.step(s, eq_nm, k);  // offset 2^(k+1)
    if (!pred(cand)) break;
    s = cand;
    n <<= 1;
    ++k;
  }
  for (unsigned j = k; j-- > 0;) {
    cand = m.step(s, eq_nm, j);
    if (pred(cand)) {
      s = cand;
      n += std::uint32_t{1} << j;
    }
  }
  return Reach{n, s, false};
}

// Position where a forward-moving state (y > 0) first stops under the duty resting at eq_nm
// (the tick before its velocity reaches zero); x itself when it is not moving forward.
// `hint` carries 2^hint <= half the previous answer between calls on nearby states: a start
// that is safe, since the velocity's first zero comes within half a damped period and stays
// negative for the next half period, so a positive velocity at 2^hint means the zero is later.
constexpr std::int32_t stop_x(const Model& m, State s, std::int32_t eq_nm, unsigned& hint) {
  if (s.y_nm <= 0) return s.x_nm;
  const Reach r = last_true(
      m, s, eq_nm, [](State c) { return c.y_nm > 0; }, hint);
  hint = r.ticks >= 4 ? fx::bit_length(r.ticks) - 2 : 0;
  return r.state.x_nm;
}
constexpr std::int32_t stop_x(const Model& m, State s, std::int32_t eq_nm) {
  unsigned hint = 0;
  return stop_x(m, s, eq_nm, hint);
}

constexpr State negate(State s) { return State{-s.x_nm, -s.y_nm}; }

// Solves the two trim inputs (frame deviation duties, Q16) that put the state at rest on the
// goal after `end` ticks when the reversal sits in tick j. Fails when the system is singular or
// a trim exceeds twice full duty (then surely infeasible).
struct Trim {
  bool ok;
  std::int64_t wa_q16;
  std::int64_t wb_q16;
};

constexpr bool solve_cramer(std::int64_t num, const fx::Reciprocal& inv_det, unsigned det_bits, int sh,
                            std::int64_t& out_q16) {
  // out = num / det * 2^sh, known to need |out| < 2^18 to be of use.
  const unsigned bn = fx::bit_length(static_cast<std::uint64_t>(fx::abs64(num)));
  if (det_bits < 16) return false;
  if (static_cast<int>(bn) + sh > static_cast<int>(det_bits) + 18) return false;
  out_q16 = inv_det.div(num, sh);
  return true;
}

// Narrows [t_lo, t_hi] to where base + t * slope / 2^16 stays within [lo, hi].
constexpr bool clip_line(std::int64_t base, std::int64_t slope_q16, std::int64_t lo, std::int64_t hi,
                         std::int64_t& t_lo, std::int64_t& t_hi) {
  if (slope_q16 == 0) return base >= lo && base <= hi;
  const fx::Reciprocal inv{slope_q16};
  std::int64_t a = inv.div(lo - base, 16);
  std::int64_t b = inv.div(hi - base, 16);
  if (a > b) {
    const std::int64_t tmp = a;
    a = b;
    b = tmp;
  }
  if (a > t_lo) t_lo = a;
  if (b < t_hi) t_hi = b;
  return t_lo <= t_hi;
}

}  // namespace detail

// Plans the time-optimal move from `start` (any state, moving or at rest) to rest at `target`
// with |duty| <= limit. Work is bounded: at most about 2 x 16 x 16 matrix-vector steps for the
// switch search, and for the trim at most 8 + 2 x 16 end ticks of two 2x2 solves each, for each
// of the two first signs (the second only in the rare retry).
constexpr Expected<OptimalPlan, PlanError> plan_optimal(const Model& m, State start, PositionNm target,
                                                        Duty limit) {
  using R = Expected<OptimalPlan, PlanError>;
  constexpr std::int32_t kStateLimit = 1 << 30;
  if (limit.q16() <= 0 || limit.q16() > Duty::kOne) return R::failure(PlanError::duty_limit_invalid);
  if (start.x_nm <= -kStateLimit || start.x_nm >= kStateLimit || start.y_nm <= -kStateLimit ||
      start.y_nm >= kStateLimit || target.nm() <= -kStateLimit || target.nm() >= kStateLimit)
    return R::failure(PlanError::state_out_of_range);
  const std::int64_t gain = m.spec().gain_nm_per_duty;
  const std::int64_t hold_q16 = fx::div_round(std::int64_t{target.nm()} * Duty::kOne, gain);
  if (fx::abs64(hold_q16) >= limit.q16()) return R::failure(PlanError::target_not_holdable);

  OptimalPlan plan;
  plan.hold = Duty::from_q16(static_cast<std::int32_t>(hold_q16));
  plan.goal_nm = m.rest_nm(plan.hold);
  const std::int32_t goal = plan.goal_nm;
  const State e{start.x_nm - goal, start.y_nm};  // deviation from the goal
  if (e.x_nm == 0 && e.y_nm == 0) {
    plan.profile.push(plan.hold, Ticks{0});
    return plan;
  }
  const std::int32_t dev_plus = m.rest_nm(limit) - goal;    // rest of +limit, deviation
  const std::int32_t dev_minus = m.rest_nm(-limit) - goal;  // rest of -limit, deviation

  // First sign: if the move is heading forward (or at rest), brake now and see where it stops;
  // short of the goal -> drive forward first. Mirror for backward motion.
  int sign;
  if (e.y_nm >= 0) {
    sign = detail::stop_x(m, e, dev_minus) < 0 ? 1 : -1;
  } else {
    const std::int32_t stop = -detail::stop_x(m, detail::negate(e), -dev_plus);
    sign = stop > 0 ? -1 : 1;
  }
  // The search in the frame of one first sign; a knife-edge case that the tick-grid brake test
  // misjudges (the stop falls between two ticks right at the goal) is retried with the other.
  const auto attempt = [&](int frame_sign) -> R {
    OptimalPlan out = plan;
    out.first_sign = static_cast<std::int8_t>(frame_sign);
    // Frame: multiply by frame_sign so the first arc always drives +, the second -.
    const State f0 = frame_sign > 0 ? e : detail::negate(e);
    const std::int32_t eq1 = frame_sign > 0 ? dev_plus : -dev_minus;
    const std::int32_t eq2 = frame_sign > 0 ? dev_minus : -dev_plus;

    // If moving backward in the frame, arc 1 first turns it around.
    State s_a = f0;
    std::uint32_t n_a = 0;
    if (f0.y_nm < 0) {
      const detail::Reach turn = detail::last_true(m, f0, eq1, [](State c) { return c.y_nm < 0; });
      if (turn.saturated) return R::failure(PlanError::move_too_long);
      s_a = m.step(turn.state, eq1, 0);
      n_a = turn.ticks + 1;
    }
    // Switch search: keep driving while braking from here would still stop short of the goal.
    unsigned brake_hint = 0;
    const auto keep_driving = [&m, eq2, &brake_hint](State c) {
      return c.y_nm >= 0 && detail::stop_x(m, c, eq2, brake_hint) < 0;
    };
    std::uint32_t n1 = n_a;
    State p = s_a;
    if (keep_driving(s_a)) {
      const detail::Reach sw = detail::last_true(m, s_a, eq1, keep_driving);
      if (sw.saturated) return R::failure(PlanError::move_too_long);
      n1 += sw.ticks;
      p = sw.state;
    }
    // Braking time from the last state before the switch and from the first one past it bound
    // the end of the move.
    const auto braking_ticks = [&m, eq2](State c) -> std::uint32_t {
      if (c.y_nm <= 0) return 0;
      const detail::Reach br = detail::last_true(m, c, eq2, [](State d) { return d.y_nm > 0; });
      return br.saturated ? Model::kMaxArcTicks : br.ticks;
    };
    const std::uint32_t n2_lo = braking_ticks(p);
    const std::uint32_t n2_hi = braking_ticks(m.step(p, eq1, 0));
    if (std::uint64_t{n1} + n2_hi + 16 > Model::kMaxArcTicks) return R::failure(PlanError::move_too_long);

    // Trim. gamma: the response to one tick of full duty, scaled to about 2^28.
    const std::int64_t gx = m.gamma_x_q12();
    const std::int64_t gy = m.gamma_y_q12();
    const unsigned gbits = fx::bit_length(
        static_cast<std::uint64_t>(fx::abs64(gx) > fx::abs64(gy) ? fx::abs64(gx) : fx::abs64(gy)));
    const int gshift = static_cast<int>(gbits) - 28;  // gamma scaled to ~2^28: nm * 2^(12 - gshift)
    const State gamma =
        gshift >= 0 ? State{static_cast<std::int32_t>(fx::shift_round(gx, static_cast<unsigned>(gshift))),
                            static_cast<std::int32_t>(fx::shift_round(gy, static_cast<unsigned>(gshift)))}
                    : State{static_cast<std::int32_t>(gx * (std::int64_t{1} << -gshift)),
                            static_cast<std::int32_t>(gy * (std::int64_t{1} << -gshift))};
    const std::int64_t w1 = std::int64_t{limit.q16()} - frame_sign * hold_q16;  // frame deviation duty, arc 1
    const std::int64_t w2 = -std::int64_t{limit.q16()} - frame_sign * hold_q16;  // arc 2
    const std::uint32_t n_lo = n1 + n2_lo > 2 ? n1 + n2_lo : 2;
    const std::uint32_t n_hi = n1 + n2_hi + 4;
    // Free ticks: the reversal tick j and the last two ticks (one when j is the third-last).
    // The end state is affine in their duties: two equations, so with three free ticks the
    // solutions form a line, and we take the middle of the part inside the duty limits.
    const std::int64_t lo = w2;  // frame deviation duty bounds of every free tick
    const std::int64_t hi = w1;
    const int sh = 28 - gshift;
    // The reversal tick sits in the searched tick or the one before (rarely after); the state
    // after it (at the goal's duty) does not depend on the end, so it is computed once per cell.
    constexpr std::int32_t kCellOffsets[] = {0, -1, 1};
    State after_reversal[3]{};
    bool have_reversal[3]{};
    const auto reversal_state = [&](int c) -> const State& {
      if (!have_reversal[c]) {
        const auto j = static_cast<std::uint32_t>(std::int64_t{n1} + kCellOffsets[c]);
        after_reversal[c] = m.step(m.advance(f0, eq1, j), 0, 0);
        have_reversal[c] = true;
      }
      return after_reversal[c];
    };
    const State mc = m.step(gamma, 0, 0);  // response to the second-last tick (when free)
    // Tries one end tick: true, with `out` filled, when some cell admits trims within the limit.
    // Tries the reversal in cell c (tick n1 + kCellOffsets[c]) for one end tick. Returns 0 with
    // `out` filled when the trims fit the limit; else which way the reversal trim misses
    // (+1: it needs more drive than the limit, so the reversal belongs a tick later; -1: a tick
    // earlier), or 2 when that is not the problem (or the cell does not exist).
    const auto try_cell = [&](std::uint32_t end, int c) -> int {
      const std::int64_t jj = std::int64_t{n1} + kCellOffsets[c];
      if (jj < 0 || jj + 2 > end) return 2;
      const std::uint32_t j = static_cast<std::uint32_t>(jj);
      const bool three = j + 3 <= end;
      const std::uint32_t mid_reverse = end - j - (three ? 3 : 2);  // full-reverse ticks
      // End state with the free ticks at the goal's duty, and the response to each.
      State z = m.advance(reversal_state(c), eq2, mid_reverse);
      if (three) z = m.step(z, 0, 0);
      const State e0 = m.step(z, 0, 0);
      const State ma = m.advance(gamma, 0, end - 1 - j);
      const State& mb = gamma;  // response to the last tick
      // Necessary condition, no division: the free ticks can move each coordinate of the end
      // state by at most the sum of their responses times the largest trim; a shorter end fails it.
      {
        const std::int64_t w_max = -lo > hi ? -lo : hi;  // Q16
        const auto reach = [&](std::int32_t a, std::int32_t b, std::int32_t c3) {
          const std::int64_t sum = fx::abs64(a) + fx::abs64(b) + (three ? fx::abs64(c3) : 0);
          return (sum * w_max) >> 16;  // nm * 2^(12 - gshift)
        };
        const int up = 12 - gshift;
        const auto scaled = [up](std::int32_t v) {
          return up >= 0 ? fx::abs64(v) << up : fx::abs64(v) >> -up;
        };
        if (scaled(e0.x_nm) > reach(ma.x_nm, mb.x_nm, mc.x_nm) ||
            scaled(e0.y_nm) > reach(ma.y_nm, mb.y_nm, mc.y_nm))
          return 2;
      }
      const std::int64_t det = std::int64_t{ma.x_nm} * mb.y_nm - std::int64_t{ma.y_nm} * mb.x_nm;
      if (det == 0) return 2;
      const fx::Reciprocal inv_det{det};
      const unsigned det_bits = fx::bit_length(static_cast<std::uint64_t>(fx::abs64(det)));
      // (wa, wb) = A^-1 (-e0) + t A^-1 (-mc), t the second-last tick's duty.
      std::int64_t wa0 = 0, wb0 = 0, da = 0, db = 0;
      if (!detail::solve_cramer(-(std::int64_t{e0.x_nm} * mb.y_nm - std::int64_t{e0.y_nm} * mb.x_nm), inv_det,
                                det_bits, sh, wa0))
        return 2;
      if (!three) {
        if (wa0 > hi) return 1;
        if (wa0 < lo) return -1;
      }
      if (!detail::solve_cramer(-(std::int64_t{ma.x_nm} * e0.y_nm - std::int64_t{ma.y_nm} * e0.x_nm), inv_det,
                                det_bits, sh, wb0))
        return 2;
      std::int64_t t_lo = 0, t_hi = 0;
      if (three) {
        // Ratios, Q16, of the response to the second-last tick in the (a, b) basis.
        if (!detail::solve_cramer(-(std::int64_t{mc.x_nm} * mb.y_nm - std::int64_t{mc.y_nm} * mb.x_nm),
                                  inv_det, det_bits, 16, da))
          return 2;
        t_lo = lo;
        t_hi = hi;
        if (!detail::clip_line(wa0, da, lo, hi, t_lo, t_hi)) {
          // No second-last duty brings the reversal trim within the limit: which side?
          return wa0 + fx::shift_round(((lo + hi) / 2) * da, 16) > hi ? 1 : -1;
        }
        if (!detail::solve_cramer(-(std::int64_t{ma.x_nm} * mc.y_nm - std::int64_t{ma.y_nm} * mc.x_nm),
                                  inv_det, det_bits, 16, db) ||
            !detail::clip_line(wb0, db, lo, hi, t_lo, t_hi))
          return 2;
      } else if (wb0 < lo || wb0 > hi) {
        return 2;
      }
      const std::int64_t wc = (t_lo + t_hi) / 2;
      const std::int64_t wa = wa0 + fx::shift_round(wc * da, 16);
      const std::int64_t wb = wb0 + fx::shift_round(wc * db, 16);
      if (wa < lo || wa > hi || wb < lo || wb > hi) return 2;  // rounding at an interval edge

      const Duty drive = frame_sign > 0 ? limit : -limit;
      const auto real = [&](std::int64_t w) {
        return Duty::from_q16(static_cast<std::int32_t>(hold_q16 + frame_sign * w));
      };
      if (j > 0) out.profile.push(drive, Ticks{j});
      out.profile.push(real(wa), Ticks{1});
      if (mid_reverse > 0) out.profile.push(-drive, Ticks{mid_reverse});
      if (three) out.profile.push(real(wc), Ticks{1});
      out.profile.push(real(wb), Ticks{1});
      out.profile.push(out.hold, Ticks{0});
      out.switch_tick = j;
      out.end_tick = end;
      out.trim1 = real(wa);
      out.trim2 = real(wb);
      // Effective instants: the time spent at arc 1 in the reversal tick moves the reversal;
      // the time spent at the goal's duty in the trailing free ticks moves the end.
      out.switch_q16 = (std::int64_t{j} << 16) + fx::div_round((wa - w2) << 16, w1 - w2);
      out.end_q16 = (std::int64_t{end} << 16) - fx::div_round((three ? w2 - wc : 0) << 16, w2) -
                    fx::div_round((w2 - wb) << 16, w2);
      return 0;
    };
    // Per end: the searched cell first, then the neighbour the reversal trim points to (the
    // earlier one when it points nowhere: the search stops a tick early more often than late).
    const auto try_end = [&](std::uint32_t end) -> bool {
      const int miss = try_cell(end, 0);
      if (miss == 0) return true;
      return try_cell(end, miss == 1 ? 2 : 1) == 0;
    };
    // The end lies within two ticks of n_lo almost always: scan 8 ends. Beyond (a hold duty
    // close to the limit, weak drive toward the goal), gallop to a feasible end and bisect back
    // for the first one: bounded work, at most 8 + 2 * 16 ends.
    const std::uint32_t scan_hi = n_hi < n_lo + 7 ? n_hi : n_lo + 7;
    for (std::uint32_t end = n_lo; end <= scan_hi; ++end)
      if (try_end(end)) return out;
    std::uint32_t bad = scan_hi;
    for (std::uint32_t step = 8; bad < n_hi; step *= 2) {
      const std::uint32_t end = bad + step < n_hi ? bad + step : n_hi;
      if (try_end(end)) {
        OptimalPlan found = out;
        std::uint32_t good = end;
        while (good - bad > 1) {
          const std::uint32_t mid = bad + (good - bad) / 2;
          out = OptimalPlan{};
          out.hold = found.hold;
          out.goal_nm = found.goal_nm;
          out.first_sign = found.first_sign;
          if (try_end(mid)) {
            found = out;
            good = mid;
          } else {
            bad = mid;
          }
        }
        return found;
      }
      bad = end;
    }
    return R::failure(PlanError::no_trim_solution);
  };
  const R first = attempt(sign);
  if (first.ok() || first.error() != PlanError::no_trim_solution) return first;
  return attempt(-sign);
}

}  // namespace ldm
