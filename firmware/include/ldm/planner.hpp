// The time-optimal profile generator: full drive toward the target, full drive against, hold;
// switch instants solved on the tick grid, plus the trim ticks that land the move at rest on
// the goal. Integer-only, bounded work, no heap. The stages and the derivation are in
// planner_stages.hpp; this is the public entry.
//
// What a plan guarantees (theta = w * tick, at most 0.5 over the documented range)
// ----------------------
// Inputs: limit in (0, 65536] (Q16); |start.x|, |start.y|, |target| < 2^30 nm; a holdable target,
// |h| < limit for the hold duty h = round(target * 2^16 / gain) (ties away from zero).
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
//   which covers every start at rest in the holdable range and every state on the way between
//   two of them; from farther the planning frame coarsens in proportion. Measured worst: 63 % of
//   the bound over 4 x 10^6 random plans (ldm-sweep).
// - Refusals: duty_limit_invalid, state_out_of_range and target_not_holdable for inputs outside
//   the above; move_too_long when an arc of the one-reversal move would last beyond the powers
//   (arc 1 past 65533 ticks, or the braking arc from the tick after the switch past 65527);
//   no_trim_solution only when no one-reversal move reaches the goal (a start with more energy
//   than one reversal can remove). From rest in the holdable range, and from any state reached
//   on the way between two holdable rests, over the whole documented range of model.hpp and any
//   limit: no no_trim_solution, and move_too_long only where the exact continuous optimum has an
//   arc within 64 ticks of 65535 or beyond (0 exceptions in 4 x 10^6 random plans, ldm-sweep;
//   10^5 in the suite, tests/firmware/test_sweep.cpp). From arbitrary moving states within the
//   bound above it may also refuse, rarely, right at the edge of the one-reversal region.
// - Work is bounded (see plan_optimal); on the Cortex-M3 the worst measured plan is 16,771
//   instructions over 15,246 plans (tests/qemu/test_planner_budget.cpp, budget 20,000).
#pragma once

#include <cstdint>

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

// Plans the time-optimal move from `start` (any state, moving or at rest) to rest at `target`
// with |duty| <= limit. Work is bounded: per first sign tried (the second only in the rare
// retry), a switch search of at most about (2 + 16) x 33 matrix-vector steps and an end search of
// at most 3 x (1 + 2 x 16 + 8 + 2 x 16) + 2 x kExtraEnds trim solves, twice when near misses are
// looked for. `probe` sees each stage start and end (planner::NoProbe: nothing).
template <class Probe>
constexpr Expected<OptimalPlan, PlanError> plan_optimal(const Model& m, State start, PositionNm target,
                                                        Duty limit, Probe& probe) {
  using R = Expected<OptimalPlan, PlanError>;
  using planner::PlanStage;
  constexpr std::int32_t kStateLimit = 1 << 30;
  if (limit.q16() <= 0 || limit.q16() > Duty::kOne) return R::failure(PlanError::duty_limit_invalid);
  if (start.x_nm <= -kStateLimit || start.x_nm >= kStateLimit || start.y_nm <= -kStateLimit ||
      start.y_nm >= kStateLimit || target.nm() <= -kStateLimit || target.nm() >= kStateLimit)
    return R::failure(PlanError::state_out_of_range);
  const std::int64_t gain = m.spec().gain_nm_per_duty;
  const std::int64_t hold_q16 = fx::div_round(std::int64_t{target.nm()} * Duty::kOne, gain);
  if (fx::abs64(hold_q16) >= limit.q16()) return R::failure(PlanError::target_not_holdable);

  const Duty hold = Duty::from_q16(static_cast<std::int32_t>(hold_q16));
  const std::int32_t goal_nm = m.rest_nm(hold);
  probe.enter(PlanStage::frame);
  const planner::Frame f = planner::make_frame(m, start, hold_q16, limit);
  const planner::Gamma g = planner::make_gamma(m);
  const std::int64_t good_enough = planner::good_enough(m, g);
  probe.leave(PlanStage::frame);
  // Already at rest on the goal, within what a plan could do better: just hold.
  if (fx::abs64(f.e0.x_nm) + fx::abs64(f.e0.y_nm) <= planner::at_goal_tolerance(m, f.shift)) {
    OptimalPlan plan;
    plan.hold = hold;
    plan.goal_nm = goal_nm;
    plan.profile.push(hold, Ticks{0});
    return plan;
  }
  probe.enter(PlanStage::first_sign);
  const int sign = planner::first_sign(m, f);
  probe.leave(PlanStage::first_sign);
  // The search in the frame of one first sign; a knife-edge case that the tick-grid brake test
  // misjudges (the stop falls between two ticks right at the goal) is retried with the other.
  for (int attempt = 0; attempt < 2; ++attempt) {
    const planner::Arcs a = planner::arcs_for(f, attempt == 0 ? sign : -sign);
    probe.enter(PlanStage::switch_search);
    const planner::Switch sw = planner::switch_search(m, a);
    probe.leave(PlanStage::switch_search);
    // An arc too long for the powers in the first sign's frame is a move too long (the other
    // sign only helps at the knife edge, where both are short).
    if (!sw.ok) {
      if (attempt == 0) return R::failure(PlanError::move_too_long);
      continue;
    }
    // Exact trims first; near misses (see planner::trim_solve) only when none fits and the limit
    // is close enough to the hold for them to be the answer.
    planner::EndSearch es{&m, a, g, f.shift, sw.n1, good_enough, 0};
    probe.enter(PlanStage::end_search);
    planner::Found found = planner::end_search(es, sw, probe);
    probe.leave(PlanStage::end_search);
    es.near = planner::near_tolerance(m, a, f.shift);
    if (!found.ok && es.near > 0) {
      probe.enter(PlanStage::end_search);
      found = planner::end_search(es, sw, probe);
      probe.leave(PlanStage::end_search);
    }
    if (found.ok) {
      probe.enter(PlanStage::profile);
      const OptimalPlan plan = planner::make_plan(a, limit, hold, goal_nm, found);
      probe.leave(PlanStage::profile);
      return plan;
    }
  }
  return R::failure(PlanError::no_trim_solution);
}

constexpr Expected<OptimalPlan, PlanError> plan_optimal(const Model& m, State start, PositionNm target,
                                                        Duty limit) {
  planner::NoProbe probe;
  return plan_optimal(m, start, target, limit, probe);
}

}  // namespace ldm
