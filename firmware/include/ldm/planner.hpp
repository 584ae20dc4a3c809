// The time-optimal profile generator: full drive toward the target, full drive against, hold;
// switch instants solved on the tick grid, plus the trim ticks that land the move at rest on
// the goal. Where no such one-reversal move exists (a start with more energy than one reversal
// can remove, such as a coil coasting after an e-stop), braking arcs come first. Integer-only,
// bounded work, no heap. The stages and the derivation are in planner_stages.hpp; this is the
// public entry.
//
// What a plan guarantees (theta = w * tick, at most 0.5 over the documented range)
// ----------------------
// Inputs: limit in (0, 65536] (Q16); |start.x|, |start.y|, |target| < 2^30 nm; a holdable target,
// |h| < limit for the hold duty h = round(target * 2^16 / gain) (ties away from zero). Below,
// reach = gain * limit / 2^16 (the rest of full drive) and A = |(x, v / w)| of the start,
// measured from 0 (the rest with the bridge off, about which a coasting coil swings).
// - The goal is the rest position of the hold, gain * h / 2^16: within gain / 2^17 of the target
//   (half a Q16 step of duty). plan.goal_nm is the goal rounded to the nearest nm.
// - Every stage's duty is within the limit.
// - The end state: played exactly (each stage's Q16 duty held for its ticks on the plant the
//   model describes), the state after end_tick ticks lies within
//       gain * (2^-20 + theta * 2^-17)   of (goal, 0), measured as |(x - goal, v / w)|:
//   a sixteenth of the goal's Q16 step (gain / 2^16) for slow plants on short ticks, up to 0.31
//   of it at theta = 0.5. What is left is the Q16 rounding of the three trim duties, each of which
//   moves the end by up to |gamma| / 2^17 (|gamma| ~ theta * gain, see planner_stages.hpp); the
//   rounding is chosen along the line of exact trims, and the model's own arithmetic adds about
//   gain / 2^22 at most. This holds for starts with |x - goal| + |y| <= 16 * gain * limit,
//   which covers every start at rest in the holdable range, every state on the way between
//   two of them and every start with A < 3 reach; from farther the planning frame coarsens in
//   proportion. Measured worst: 63 % of the bound over 2 x 10^6 random plans (ldm-sweep, seeds
//   1 and 2; 56 % over the 6,660 of them that braked first).
// - The move. From rest in the holdable range, and from any state reached on the way between two
//   holdable rests: the time-optimal one-reversal move on the tick grid (never braked first: 0 in
//   1.6 x 10^6 such sweep plans). From other states: that move when the search finds one;
//   otherwise the fallback, which is not time-optimal: braking arcs first (full drive against
//   the motion until the velocity turns; along each the distance from any point between the two
//   rests of full drive never grows, see planner_stages.hpp), then the one-reversal move from the
//   turn. The fallback is taken at once where the coil, at rest or just turned, lies beyond the
//   rest of the braking duty with braking overshooting the goal; at the very edge of that region a
//   one-reversal move may exist within the turn's tick (0.05 % of the sweep's coasting starts),
//   and the braked plan is then longer (median 25 % in the sweep). The braking arcs lead the
//   profile (the last merged with the move's first stage when they drive alike); first_sign is
//   that of the first stage, and switch_tick, end_tick, switch_q16 and end_q16 count from the
//   start.
// - How many arcs (lightly damped coils, zeta < 1, where each arc ends at a velocity turn within
//   half a damped period): with A < reach one arc leaves the coil turned inside the holdable
//   range, on the way between two holdable rests, so the move follows; with A < 3 reach (every
//   state a move between holdable rests passes through, coasting on) at most two; with A <
//   5 reach at most three (kMaxBrakingArcs), when the profile fits Profile::kCapacity = 18 stages.
// - Refusals: duty_limit_invalid, state_out_of_range and target_not_holdable for inputs outside
//   the above; move_too_long when an arc of the one-reversal move would last beyond the powers
//   (arc 1 past 65533 ticks, or the braking arc from the tick after the switch past 65527), or a
//   braking arc past 65534 ticks (an overdamped coil beyond a rest may creep in without its
//   velocity turning); no_trim_solution only when three braking arcs are not enough (A of 5 reach
//   or more; three arcs and a six-stage move need at most 9 stages, within the capacity). From
//   rest in the holdable range, from any state reached on the way between two holdable rests and
//   from any start with A < 3 reach (coasting, say), over the whole documented range of model.hpp
//   and any limit: no no_trim_solution, and move_too_long only where the exact continuous optimum
//   has an arc within 64 ticks of 65535 or beyond (0 exceptions in 2 x 10^6 random plans,
//   ldm-sweep; 10^5 in the suite, tests/firmware/test_sweep.cpp).
// - Work is bounded (see plan_optimal). On the Cortex-M3 (tests/qemu/test_planner_budget.cpp):
//   the worst measured plan of the budget sweep from rest or between rests is 17,432 instructions
//   (budget 20,000), from its coasting starts 21,330, braked first or not (budget 25,000; the
//   application's 500 us planning deadline at 62.5 million instructions per second is 31,250).
//   The costliest plans ldm-sweep finds, with the most trim solves, take more: up to 28,462 between
//   two rests, 31,813 braked first and 48,860 from a coasting start without braking (the end
//   search's bracket is that wide when the reversal lies in the turn's tick), beyond the deadline;
//   the application then plans again from where the coil is by then.
#pragma once

#include <cstdint>

#include "ldm/curve.hpp"
#include "ldm/expected.hpp"
#include "ldm/fixed.hpp"
#include "ldm/model.hpp"
#include "ldm/planner_stages.hpp"
#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

constexpr const char* to_string(PlanError e) {
  switch (e) {
    case PlanError::duty_limit_invalid: return "duty limit must be in (0, 100] %";
    case PlanError::target_not_holdable: return "target needs a hold duty at or beyond the duty limit";
    case PlanError::state_out_of_range: return "start state outside +-2^30 nm";
    case PlanError::move_too_long: return "move longer than the planner's 65535-tick arcs";
    case PlanError::no_trim_solution: return "no one-reversal move reaches the target from this state";
  }
  return "unknown plan error";
}

namespace planner {

// How the search for a one-reversal move from one frame ended.
enum class Outcome : std::uint8_t { found, too_long, beyond, none };
struct OneReversal {
  Outcome outcome = Outcome::none;
  Arcs a{};
  Found found{};
};

// The time-optimal one-reversal move from f.e0: the first sign's frame, and in the rare knife-edge
// case that the tick-grid brake test misjudges (the stop falls between two ticks right at the
// goal) the other sign's.
template <class Probe>
constexpr OneReversal one_reversal(const Model& m, const Frame& f, const Gamma& g, std::int64_t good_enough,
                                   Probe& probe) {
  OneReversal out;
  probe.enter(PlanStage::first_sign);
  const int sign = first_sign(m, f);
  probe.leave(PlanStage::first_sign);
  for (int attempt = 0; attempt < 2; ++attempt) {
    out.a = arcs_for(f, attempt == 0 ? sign : -sign);
    probe.enter(PlanStage::switch_search);
    const Switch sw = switch_search(m, out.a);
    probe.leave(PlanStage::switch_search);
    if (!sw.ok) {
      // Beyond the one-reversal region (driving the other way first only adds energy), or an
      // arc too long for the powers in the first sign's frame (the other sign only helps at
      // the knife edge, where both are short).
      if (attempt == 0) {
        out.outcome = sw.beyond ? Outcome::beyond : Outcome::too_long;
        return out;
      }
      continue;
    }
    // Exact trims first; near misses (see trim_solve) only when none fits and the limit is
    // close enough to the hold for them to be the answer.
    EndSearch es{&m, out.a, g, f.shift, sw.n1, good_enough, 0};
    probe.enter(PlanStage::end_search);
    out.found = end_search(es, sw, probe);
    probe.leave(PlanStage::end_search);
    // With the reversal pinned to the turn's tick and no end admitting it, the coil is past the
    // edge of the one-reversal region: neither near misses nor the other sign (which drives away
    // first) reach the goal from there (none did in 6 x 10^6 sweep plans), braking does.
    if (!out.found.ok && sw.turn_tick) break;
    es.near = near_tolerance(m, out.a, f.shift);
    if (!out.found.ok && es.near > 0) {
      probe.enter(PlanStage::end_search);
      out.found = end_search(es, sw, probe);
      probe.leave(PlanStage::end_search);
    }
    if (out.found.ok) {
      out.outcome = Outcome::found;
      return out;
    }
  }
  out.outcome = Outcome::none;
  return out;
}

// The move from `start` to rest with the Q16 hold `hold_q16`, for plan_optimal and plan_on_curve,
// which have checked the limit, the start's range and |hold_q16| < limit. The plan's goal_nm is
// the rest of the hold: the curve's when there is one (it plays no part in the plan).
template <class Probe>
constexpr Expected<OptimalPlan, PlanError> plan_to_hold(const Model& m, State start, std::int64_t hold_q16,
                                                        Duty limit, const Curve* curve, Probe& probe) {
  using R = Expected<OptimalPlan, PlanError>;
  // One way out for every refusal (each builds an empty plan).
  PlanError error = PlanError::no_trim_solution;
  const Duty hold = Duty::from_q16(static_cast<std::int32_t>(hold_q16));
  const std::int32_t goal_nm = curve != nullptr ? curve->rest_nm(hold) : m.rest_nm(hold);
  probe.enter(PlanStage::frame);
  Frame f = make_frame(m, start, hold_q16, limit);
  const Gamma g = make_gamma(m);
  const std::int64_t good = good_enough(m, g);
  probe.leave(PlanStage::frame);
  // Already at rest on the goal, within what a plan could do better: just hold.
  if (fx::abs64(f.e0.x_nm) + fx::abs64(f.e0.y_nm) <= at_goal_tolerance(m, f.shift)) {
    OptimalPlan plan;
    plan.hold = hold;
    plan.goal_nm = goal_nm;
    plan.profile.push(hold, Ticks{0});
    return plan;
  }
  // The one-reversal move, after braking arcs when there is none from where the coil is.
  Braked pre;
  for (;;) {
    const OneReversal r = one_reversal(m, f, g, good, probe);
    error = PlanError::move_too_long;
    if (r.outcome == Outcome::too_long) break;
    error = PlanError::no_trim_solution;
    if (r.outcome == Outcome::found) {
      probe.enter(PlanStage::profile);
      const OptimalPlan plan = make_plan(r.a, limit, hold, goal_nm, r.found, pre);
      probe.leave(PlanStage::profile);
      if (plan.profile[plan.profile.size() - 1].length.count() == 0) return plan;
      break;  // more stages than a profile holds
    }
    if (pre.count == kMaxBrakingArcs) break;
    probe.enter(PlanStage::braking);
    const BrakeArc b = brake_arc(m, f, f.e0);
    probe.leave(PlanStage::braking);
    error = PlanError::move_too_long;
    if (!b.ok) break;
    pre.sign[pre.count] = static_cast<std::int8_t>(b.drive);
    pre.length[pre.count++] = b.ticks;
    pre.ticks += b.ticks;
    f.e0 = b.end;
  }
  return R::failure(error);
}

}  // namespace planner

// Plans the move from `start` (any state, moving or at rest) to rest at `target` with
// |duty| <= limit: the time-optimal one-reversal move when one exists; otherwise braking arcs
// first (full drive against the motion until the velocity turns, at most kMaxBrakingArcs), then
// the one-reversal move from where they leave the coil (not time-optimal: see above).
// Work is bounded: one one-reversal search, plus one per braking arc. Each search is per first
// sign tried (the second only in the rare retry) a switch search of at most about (2 + 16) x 33
// matrix-vector steps and an end search of at most 3 x (1 + 2 x 16 + 8 + 2 x 16) + 2 x kExtraEnds
// trim solves, twice when near misses are looked for; a search that finds the coil beyond the
// one-reversal region stops at the switch search's turn. Each braking arc is one braking search
// (at most 2 x 16 steps) and one advance. `probe` sees each stage start and end
// (planner::NoProbe: nothing).
template <class Probe>
constexpr Expected<OptimalPlan, PlanError> plan_move(const Model& m, const Curve* curve, State start,
                                                     PositionNm target, Duty limit, Probe& probe);

template <class Probe>
constexpr Expected<OptimalPlan, PlanError> plan_optimal(const Model& m, State start, PositionNm target,
                                                        Duty limit, Probe& probe) {
  return plan_move(m, nullptr, start, target, limit, probe);
}

constexpr Expected<OptimalPlan, PlanError> plan_optimal(const Model& m, State start, PositionNm target,
                                                        Duty limit) {
  planner::NoProbe probe;
  return plan_optimal(m, start, target, limit, probe);
}

namespace planner {

// plan_on_curve's map of the start onto the line of the model's gain (see there), for a holdable
// target and a start within +-2^30 nm: false when the mapped state leaves that range (or the start
// needs more than 4 x full duty).
constexpr bool map_onto_curve(const Model& m, const Curve& curve, State start, PositionNm target,
                              State& out) {
  constexpr std::int32_t kStateLimit = 1 << 30;
  constexpr std::int64_t kDutyReachQ30 = std::int64_t{4} << 30;  // |U0| <= 4 x full duty
  const std::int64_t u0 = curve.duty_q30(start.x_nm);
  if (fx::abs64(u0) > kDutyReachQ30) return false;
  const std::int64_t u1 = curve.duty_q30(target.nm());  // |u1| < 2^30 (holdable)
  const std::int64_t gain = m.spec().gain_nm_per_duty;  // <= 2^29
  const std::size_t seg = curve.segment_of_rest(target.nm());
  const std::int64_t du = u1 - u0;  // |du| < 5 x 2^30
  // scale = G / chord gain in Q30: G (U1 - U0) / (x1 - x0), |G du| < 2^29 x 5 x 2^30 < 2^62.
  const std::int64_t scale =
      curve.segment_of_rest(start.x_nm) == seg || fx::abs64(du) < (std::int64_t{1} << Curve::kFineBits)
          ? curve.segment_scale_q30(seg, gain)
          : fx::div_round(gain * du, std::int64_t{target.nm()} - start.x_nm);
  const std::int64_t x = curve_detail::round_shift<30>(gain * u0);  // |G u0| <= 2^61
  // |y| scale < 2^62 when the bit lengths add up to at most 62; beyond, |y'| >= 2^30 anyway.
  if (fx::bit_length(fx::magnitude(start.y_nm)) + fx::bit_length(fx::magnitude(scale)) > 62) return false;
  const std::int64_t y = curve_detail::round_shift<30>(std::int64_t{start.y_nm} * scale);
  if (x <= -kStateLimit || x >= kStateLimit || y <= -kStateLimit || y >= kStateLimit) return false;
  out = State{static_cast<std::int32_t>(x), static_cast<std::int32_t>(y)};
  return true;
}

}  // namespace planner

// plan_optimal (curve == nullptr) or plan_on_curve: one call of the generator, so that an App,
// which plans both ways, carries one copy of its code.
template <class Probe>
constexpr Expected<OptimalPlan, PlanError> plan_move(const Model& m, const Curve* curve, State start,
                                                     PositionNm target, Duty limit, Probe& probe) {
  using R = Expected<OptimalPlan, PlanError>;
  constexpr std::int32_t kStateLimit = 1 << 30;
  PlanError error = PlanError::duty_limit_invalid;
  do {
    if (limit.q16() <= 0 || limit.q16() > Duty::kOne) break;
    error = PlanError::state_out_of_range;
    if (start.x_nm <= -kStateLimit || start.x_nm >= kStateLimit || start.y_nm <= -kStateLimit ||
        start.y_nm >= kStateLimit || target.nm() <= -kStateLimit || target.nm() >= kStateLimit)
      break;
    const std::int64_t hold_q16 =
        curve != nullptr ? curve->hold_q16(target.nm())
                         : fx::div_round(std::int64_t{target.nm()} * Duty::kOne, m.spec().gain_nm_per_duty);
    error = PlanError::target_not_holdable;
    if (fx::abs64(hold_q16) >= limit.q16()) break;
    State from = start;
    error = PlanError::state_out_of_range;
    if (curve != nullptr && !planner::map_onto_curve(m, *curve, start, target, from)) break;
    return planner::plan_to_hold(m, from, hold_q16, limit, curve, probe);
  } while (false);
  return R::failure(error);
}

// With a static curve (curve.hpp): the move from `start` to rest at `target`, planned on the
// model's w and zeta with the curve's local gain, and held at the curve's duty for the target.
//
// The hold is h = curve.hold_q16(target) (|h| < limit, else target_not_holdable): the move ends
// exactly on the curve's duty for the target, whatever the plant does between. The gain is the
// chord's, Gc = (x1 - x0) / (U1 - U0) between the start x0 and the target x1 at the curve's duties
// U0, U1 (duty_q30): the straight line through the start's and the target's points of the curve.
// When the two lie on one segment, or the move spans less than a Q16 step of duty (where the
// chord's rounding would show), it is the target's segment's gain (exact). The model's w and zeta
// stay: the curve says where a duty holds the coil, not how fast it gets there.
//
// How: positions map onto the line of the model's gain G through the same duties, x' = G U(x)
// (the start to G U0; the plan's goal is G h), velocities by the chord's factor, y' = y G / Gc
// (`scale`, Q30). On the chord's line (rests x0 + (u - U0) Gc) that map is exact, and the linear
// model's plan is invariant under it, so the generator (plan_to_hold) plans the move as it is: the
// profile's duties and ticks are the move's. From rest (y = 0) the plan depends on U0 and h alone,
// the move in the duty domain whatever the gain; the chord maps a moving start's velocity (a
// retarget mid-move: on the bent plant of tests/sim/test_curve_moves.cpp, over 7 retargets, it
// settled within 0.3 ms of the start's local slope or faster, up to 30 ms; the local slope is the
// derivative of the map at the start, the chord its mean over the move). plan.goal_nm is the
// curve's rest of h. The
// plan's guarantees (above) hold in the mapped frame: its end errors are those of a model of gain
// G, times Gc / G in nm.
//
// Refusals as plan_optimal's, and state_out_of_range also for a start the curve holds only beyond
// 4 x full duty (|U0| > 4) or whose mapped state leaves +-2^30 nm. Work: plan_optimal's, plus three
// inverse lookups and the chord (four 64-bit divisions, five binary searches over the points;
// tests/qemu/test_planner_budget.cpp counts them).
template <class Probe>
constexpr Expected<OptimalPlan, PlanError> plan_on_curve(const Model& m, const Curve& curve, State start,
                                                         PositionNm target, Duty limit, Probe& probe) {
  return plan_move(m, &curve, start, target, limit, probe);
}

constexpr Expected<OptimalPlan, PlanError> plan_on_curve(const Model& m, const Curve& curve, State start,
                                                         PositionNm target, Duty limit) {
  planner::NoProbe probe;
  return plan_on_curve(m, curve, start, target, limit, probe);
}

}  // namespace ldm
