// The generator's stages, each on its own (planner_stages.hpp): the frame, the first sign, the
// switch search, the trim solve (and its choice along the line), the end search, and their
// composition in plan_optimal. Cases come from the sweep's generator (fixed seeds), judged by
// the exact continuous optimum and the model itself.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "ldm/host/reference.hpp"
#include "ldm/planner.hpp"
#include "test_sweep_cases.hpp"

namespace {

using namespace ldm;
using namespace ldm::planner;

struct Planning {
  sweep::Case c;
  Model m;
  Frame f;
  Gamma g;
};

Planning setup(const sweep::Case& c) {
  Planning s{c, make_model(c.spec).value(), {}, {}};
  const std::int64_t hold = fx::div_round(std::int64_t{c.target.nm()} * Duty::kOne, c.spec.gain_nm_per_duty);
  s.f = make_frame(s.m, c.start, hold, c.limit);
  s.g = make_gamma(s.m);
  return s;
}

// The continuous optimum to the planner's goal (the Q16 hold's rest), in ticks.
struct Reference {
  bool ok = false;
  int sign = 0;
  double t1 = 0, total = 0;
};
Reference reference(const sweep::Case& c) {
  const double w = c.spec.omega_urad_s * 1e-6, g = c.spec.gain_nm_per_duty * 1e-9,
               tick = c.spec.tick_us * 1e-6;
  const std::int64_t h = fx::div_round(std::int64_t{c.target.nm()} * Duty::kOne, c.spec.gain_nm_per_duty);
  const auto r =
      host::solve_bang_bang({w, c.spec.zeta_ppm * 1e-6, g}, c.limit.q16() / 65536.0, c.start.x_nm * 1e-9,
                            c.start.y_nm * 1e-9 * w, g * static_cast<double>(h) / 65536.0);
  Reference out;
  if (!r.solution) return out;
  return Reference{true, r.solution->first_sign, r.solution->t1_s / tick, r.solution->total_s() / tick};
}

TEST(PlannerFrame, ScalesTheLargestDeviationToMostOfInt32AndKeepsPlansInStepRange) {
  sweep::Generator gen{7};
  for (int i = 0; i < 3000; ++i) {
    const sweep::Case c = gen.next();
    SCOPED_TRACE(sweep::describe(c));
    const Planning s = setup(c);
    const Frame& f = s.f;
    const std::int64_t bound =
        fx::abs64(f.e0.x_nm) + fx::abs64(f.e0.y_nm) + 3 * (std::int64_t{f.dev_plus} - f.dev_minus);
    EXPECT_LE(bound, (std::int64_t{1} << kFrameBits) + 8);  // + the rounding of each term
    EXPECT_GE(bound, std::int64_t{1} << (kFrameBits - 2));  // no resolution left unused
    // e0 is the start's deviation from the exact goal, scaled.
    const double goal_nm = c.spec.gain_nm_per_duty * static_cast<double>(f.hold_q16) / 65536.0;
    EXPECT_NEAR(f.e0.x_nm, std::ldexp(c.start.x_nm - goal_nm, f.shift), 1.0);
    EXPECT_NEAR(f.e0.y_nm, std::ldexp(c.start.y_nm, f.shift), 1.0);
    // Every stage of the plan, played on the model in the frame, starts in step range.
    const auto plan = plan_optimal(s.m, c.start, c.target, c.limit);
    if (!plan.ok()) continue;
    State x = f.e0;
    const Profile& p = plan.value().profile;
    for (std::size_t k = 0; k + 1 < p.size(); ++k) {
      const std::int64_t dev_q16 = std::int64_t{p[k].duty.q16()} - f.hold_q16;
      const auto eq = static_cast<std::int32_t>(std::llround(
          std::ldexp(static_cast<double>(c.spec.gain_nm_per_duty * dev_q16) / 65536.0, f.shift)));
      EXPECT_TRUE(Model::in_step_range(x, eq)) << "stage " << k;
      x = s.m.advance(x, eq, p[k].length.count());
    }
  }
}

TEST(PlannerFirstSign, AgreesWithTheContinuousOptimumAwayFromTheKnifeEdge) {
  sweep::Generator gen{8};
  int checked = 0, disagree = 0;
  for (int i = 0; i < 3000; ++i) {
    const sweep::Case c = gen.next();
    const Reference r = reference(c);
    if (!r.ok || r.t1 < 1.0) continue;  // a switch within the first tick: the knife edge
    const Planning s = setup(c);
    ++checked;
    if (first_sign(s.m, s.f) != r.sign) {
      ++disagree;
      ADD_FAILURE() << sweep::describe(c) << ": reference sign " << r.sign << ", t1 " << r.t1 << " ticks";
    }
  }
  EXPECT_GT(checked, 2000);
  EXPECT_EQ(disagree, 0);
  // The regression: a tiny move from a moving state whose braking stops within the first tick
  // (the tick-grid stop read as the start itself, and the sign came out wrong).
  const sweep::Case edge{ModelSpec{16'251'418, 449'934, 2034, 524}, Duty::from_q16(14'415), State{286, 6},
                         PositionNm{286}, sweep::Kind::retarget};
  const Reference r = reference(edge);
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(first_sign(setup(edge).m, setup(edge).f), r.sign);
}

// From rest and between two holdable rests (the coasting starts the generator mixes in, one in
// five, may lie beyond the one-reversal region or at its edge, where the fallback takes over).
TEST(PlannerSwitchSearch, PlacesTheReversalAndTheEndNextToTheContinuousOnes) {
  sweep::Generator gen{9};
  int checked = 0;
  double worst_end = 0;
  for (int i = 0; i < 3750; ++i) {
    const sweep::Case c = gen.next();
    if (c.kind == sweep::Kind::coast) continue;
    const Reference r = reference(c);
    if (!r.ok || r.total > 60000) continue;
    const Planning s = setup(c);
    if (first_sign(s.m, s.f) != r.sign) continue;  // the knife edge (see PlannerFirstSign)
    const Switch sw = switch_search(s.m, arcs_for(s.f, r.sign));
    ASSERT_TRUE(sw.ok) << sweep::describe(c);
    ++checked;
    SCOPED_TRACE(sweep::describe(c));
    // The last full tick of arc 1 is the reversal's tick (within the grid's braking test).
    EXPECT_GE(static_cast<double>(sw.n1) + 2, r.t1);
    EXPECT_LE(static_cast<double>(sw.n1) - 1, r.t1);
    // The estimated end is the continuous end rounded up, within a tick or two.
    EXPECT_GE(static_cast<double>(sw.end_est) + 2, r.total);
    EXPECT_LE(static_cast<double>(sw.end_est) - 3, r.total);
    EXPECT_LE(sw.end_lo, sw.end_est);
    EXPECT_GE(sw.end_hi, sw.end_est);
    worst_end = std::fmax(worst_end, std::fabs(sw.end_est - r.total));
  }
  EXPECT_GT(checked, 2000);
  std::printf("figure planner_switch_search_worst_end_estimate_error %.2f ticks (limit 3)\n", worst_end);
}

TEST(PlannerTrimSolve, LandsTheModelOnTheGoalWithinTheLimit) {
  sweep::Generator gen{10};
  for (int i = 0; i < 2000; ++i) {
    const sweep::Case c = gen.next();
    SCOPED_TRACE(sweep::describe(c));
    const Planning s = setup(c);
    const int sign = first_sign(s.m, s.f);
    const Arcs a = arcs_for(s.f, sign);
    const Switch sw = switch_search(s.m, a);
    if (!sw.ok) continue;
    EndSearch es{&s.m, a, s.g, s.f.shift, sw.n1, good_enough(s.m, s.g), near_tolerance(s.m, a, s.f.shift)};
    const Found found = end_search(es, sw);
    if (!found.ok) continue;
    // The trim again, on its own: the end it leaves in the model is the rounding residual.
    const State after = s.m.step(s.m.advance(a.f0, a.eq1, found.j), 0, 0);
    const TrimSystem t = trim_system(s.m, a, s.g, after, found.j, found.end);
    const Trim trim = trim_solve(a, s.g, s.f.shift, t, es.good_enough, es.near);
    ASSERT_EQ(trim.status, 0);
    for (std::int64_t w : {trim.wa, trim.wc, trim.wb}) {
      EXPECT_GE(w, a.w2);
      EXPECT_LE(w, a.w1);
    }
    const int up = 46 - s.g.exp - s.f.shift;
    const std::int64_t err_frame = end_error(t, up, trim.wa, trim.wc, trim.wb);
    const double err_nm = std::ldexp(static_cast<double>(err_frame), -s.f.shift);
    // Within the stated end bound in the model alone (the plant adds only the model's error).
    EXPECT_LE(err_nm, sweep::end_error_bound_nm(c.spec));
  }
}

// Along the line of exact solutions the chosen Q16 point leaves no more rounding residual than the
// middle one, every one of its duties is within [lo, hi], and its residual is what it reports.
TEST(PlannerTrimSolve, PickOnLineChoosesTheRoundingNoWorseThanTheMiddle) {
  std::mt19937_64 g{11};
  const auto uni = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(g); };
  for (int i = 0; i < 20000; ++i) {
    const std::int64_t lo = -static_cast<std::int64_t>(uni(100, 131072)),
                       hi = static_cast<std::int64_t>(uni(100, 131072));
    const double lo_d = static_cast<double>(lo), hi_d = static_cast<double>(hi);
    const auto wa0 = static_cast<std::int64_t>(std::ldexp(uni(lo_d, hi_d), kLineFrac));
    const auto wb0 = static_cast<std::int64_t>(std::ldexp(uni(lo_d, hi_d), kLineFrac));
    const auto da = static_cast<std::int64_t>(std::ldexp(uni(-3, 3), kLineFrac));
    const auto db = static_cast<std::int64_t>(std::ldexp(uni(-3, 3), kLineFrac));
    const State ma{static_cast<std::int32_t>(uni(-2e8, 2e8)), static_cast<std::int32_t>(uni(-2e8, 2e8))};
    const State mb{static_cast<std::int32_t>(uni(-2e8, 2e8)), static_cast<std::int32_t>(uni(-2e8, 2e8))};
    const State ma15 = shifted15(ma), mb15 = shifted15(mb);
    std::int64_t t_lo = lo, t_hi = hi;
    line_range(wa0, da, lo, hi, t_lo, t_hi);
    line_range(wb0, db, lo, hi, t_lo, t_hi);
    if (t_lo > t_hi) continue;
    const LinePick p = pick_on_line(wa0, da, wb0, db, t_lo, t_hi, lo, hi, ma15, mb15, 0);
    const std::int64_t mid = std::max(t_lo, lo) + (std::min(t_hi, hi) - std::max(t_lo, lo)) / 2;
    const std::int64_t va = wa0 + mid * da, vb = wb0 + mid * db;
    const bool mid_ok =
        round_line(va) >= lo && round_line(va) <= hi && round_line(vb) >= lo && round_line(vb) <= hi;
    if (!p.ok) {
      EXPECT_FALSE(mid_ok);
      continue;
    }
    EXPECT_GE(p.wa, lo);
    EXPECT_LE(p.wa, hi);
    EXPECT_GE(p.wb, lo);
    EXPECT_LE(p.wb, hi);
    EXPECT_GE(p.wc, lo);
    EXPECT_LE(p.wc, hi);
    const std::int64_t pa = wa0 + p.wc * da, pb = wb0 + p.wc * db;
    EXPECT_EQ(p.wa, round_line(pa));
    EXPECT_EQ(p.wb, round_line(pb));
    EXPECT_EQ(p.residual, residual_of(rounding_error16(pa), rounding_error16(pb), ma15, mb15));
    if (mid_ok) {
      EXPECT_LE(p.residual, residual_of(rounding_error16(va), rounding_error16(vb), ma15, mb15));
    }
  }
}

// The end search's end is the first end on the grid at which one of the three cells admits an
// exact trim, or one later (the estimate rounded past it), plus up to kExtraEnds when the first
// one's rounding residual is poor; never before the first end with any trim (near misses too).
// From rest and between two holdable rests (see PlannerSwitchSearch).
TEST(PlannerEndSearch, EndsNextToTheFirstFeasibleOne) {
  sweep::Generator gen{12};
  int checked = 0;
  for (int i = 0; i < 1875; ++i) {
    const sweep::Case c = gen.next();
    if (c.kind == sweep::Kind::coast) continue;
    SCOPED_TRACE(sweep::describe(c));
    const Planning s = setup(c);
    const Arcs a = arcs_for(s.f, first_sign(s.m, s.f));
    const Switch sw = switch_search(s.m, a);
    if (!sw.ok || sw.end_hi - sw.end_lo > 64) continue;
    EndSearch es{&s.m, a, s.g, s.f.shift, sw.n1, good_enough(s.m, s.g), near_tolerance(s.m, a, s.f.shift)};
    const Found found = end_search(es, sw);
    if (!found.ok) continue;
    ++checked;
    EndSearch exact = es;
    exact.near = 0;
    std::uint32_t first_any = 0, first_exact = 0;
    NoProbe probe;
    for (std::uint32_t n = sw.end_lo > 4 ? sw.end_lo - 4 : 2; n <= found.end + 8 && first_exact == 0; ++n) {
      for (int cell = 0; cell < kCells; ++cell) {
        Found f;
        if (first_any == 0 && try_cell(es, n, cell, f, probe) == 0) first_any = n;
        if (first_exact == 0 && try_cell(exact, n, cell, f, probe) == 0) first_exact = n;
      }
    }
    ASSERT_NE(first_any, 0u);
    EXPECT_GE(found.end, first_any);
    if (first_exact != 0) {
      EXPECT_LE(found.end, first_exact + 1 + static_cast<std::uint32_t>(kExtraEnds));
    }
  }
  EXPECT_GT(checked, 1000);
}

// plan_optimal is the stages composed: each seen once per first sign tried, and the same plan as
// the stages called by hand. (Braking first, with one more search per arc, only from coasting
// starts; see PlannerBraking.)
TEST(PlannerStages, PlanOptimalComposesTheStages) {
  struct Counting {
    int calls[7]{};
    void enter(PlanStage st) { ++calls[static_cast<int>(st)]; }
    void leave(PlanStage) {}
  };
  sweep::Generator gen{13};
  for (int i = 0; i < 1000; ++i) {
    const sweep::Case c = gen.next();
    SCOPED_TRACE(sweep::describe(c));
    const Planning s = setup(c);
    Counting probe;
    const auto plan = plan_optimal(s.m, c.start, c.target, c.limit, probe);
    if (!plan.ok()) continue;
    if (plan.value().profile.size() == 1) continue;  // already on the goal: nothing to plan
    if (probe.calls[static_cast<int>(PlanStage::braking)] > 0) {
      EXPECT_EQ(c.kind, sweep::Kind::coast);
      continue;
    }
    EXPECT_EQ(probe.calls[static_cast<int>(PlanStage::frame)], 1);
    EXPECT_EQ(probe.calls[static_cast<int>(PlanStage::first_sign)], 1);
    EXPECT_GE(probe.calls[static_cast<int>(PlanStage::switch_search)], 1);
    EXPECT_LE(probe.calls[static_cast<int>(PlanStage::switch_search)], 2);
    EXPECT_EQ(probe.calls[static_cast<int>(PlanStage::profile)], 1);
    EXPECT_GE(probe.calls[static_cast<int>(PlanStage::trim_solve)], 1);
    // By hand, in the first sign's frame (the retry is rare).
    const Arcs a = arcs_for(s.f, first_sign(s.m, s.f));
    const Switch sw = switch_search(s.m, a);
    if (!sw.ok || a.sign != plan.value().first_sign) continue;
    // Exact trims first, near misses only when those find nothing (as plan_optimal does).
    EndSearch es{&s.m, a, s.g, s.f.shift, sw.n1, good_enough(s.m, s.g), 0};
    Found found = end_search(es, sw);
    if (!found.ok) {
      es.near = near_tolerance(s.m, a, s.f.shift);
      found = end_search(es, sw);
    }
    ASSERT_TRUE(found.ok);
    const OptimalPlan by_hand = make_plan(a, c.limit, plan.value().hold, plan.value().goal_nm, found);
    EXPECT_TRUE(by_hand.profile == plan.value().profile);
    EXPECT_EQ(by_hand.end_tick, plan.value().end_tick);
  }
}

// The fallback's braking arc (brake_arc): full drive against the motion for as long as the exact
// plant's velocity keeps its sign (the model may round the turn a tick later), ending in the state
// the exact plant reaches (within the model's arithmetic).
TEST(PlannerBraking, DrivesAgainstTheMotionUntilTheVelocityTurns) {
  sweep::Generator gen{14};
  int checked = 0;
  double worst_error = 0;  // |model - exact| at the end of the arc, frame units
  for (int i = 0; checked < 600 && i < 20000; ++i) {
    const sweep::Case c = gen.next();
    if (c.kind != sweep::Kind::coast || c.start.y_nm == 0) continue;
    SCOPED_TRACE(sweep::describe(c));
    const Planning s = setup(c);
    const BrakeArc b = brake_arc(s.m, s.f, s.f.e0);
    ASSERT_TRUE(b.ok);  // lightly damped: the velocity turns within half a period
    ++checked;
    const int motion = c.start.y_nm > 0 ? 1 : -1;
    EXPECT_EQ(b.drive, -motion);
    const double w = c.spec.omega_urad_s * 1e-6, tick = c.spec.tick_us * 1e-6;
    auto plant = host::make_ideal_plant(
        host::plant_from_dynamics(w, c.spec.zeta_ppm * 1e-6, c.spec.gain_nm_per_duty * 1e-9));
    plant->reset({c.start.x_nm * 1e-9, c.start.y_nm * 1e-9 * w, 0});
    const double duty = b.drive * c.limit.q16() / 65536.0;
    std::uint32_t turned = 0;  // the first tick after which the exact velocity has turned
    for (std::uint32_t k = 1; k <= b.ticks; ++k) {
      plant->advance(tick, duty);
      if (turned == 0 && plant->state().v_mps * motion <= 0) turned = k;
    }
    EXPECT_TRUE(turned == b.ticks || turned + 1 == b.ticks)
        << "turned after " << turned << ", arc " << b.ticks;
    const double goal_nm = c.spec.gain_nm_per_duty * static_cast<double>(s.f.hold_q16) / 65536.0;
    const double ex = std::ldexp(plant->state().x_m * 1e9 - goal_nm, s.f.shift);
    const double ey = std::ldexp(plant->state().v_mps / w * 1e9, s.f.shift);
    const double err = std::hypot(b.end.x_nm - ex, b.end.y_nm - ey);
    EXPECT_LE(err, 64.0);
    worst_error = std::fmax(worst_error, err);
  }
  EXPECT_GE(checked, 600);
  std::printf("figure planner_braking_arc_worst_state_error %.1f frame_units (limit 64)\n", worst_error);
}

TEST(PlannerStages, NumericHelpersAreWithinTheirStatedError) {
  // 16 bits of the larger argument are kept: 2^-14 relative, plus what the smaller one loses to the
  // same scaling (2^16 * 2^drop / den), plus the truncation.
  for (std::uint32_t num : {0u, 1u, 12345u, 65535u, 1u << 24, (1u << 31) + 12345, 0xFFFF'FFFFu}) {
    for (std::uint32_t den : {1u, 7u, 65536u, 1u << 25, (1u << 31) + 1, 0xFFFF'FFFFu}) {
      if (num > std::uint64_t{den} * 30000) continue;
      const double exact = std::ldexp(static_cast<double>(num) / static_cast<double>(den), 16);
      const int bits = static_cast<int>(fx::bit_length(num > den ? num : den));
      const double lost = bits > 16 ? std::ldexp(1.0, 16 + bits - 16) / den : 0;
      EXPECT_NEAR(ratio_q16(num, den), exact, exact * std::ldexp(1.0, -14) + lost + 1) << num << " / " << den;
    }
  }
  for (std::int64_t num : {std::int64_t{1} << 50, -(std::int64_t{1} << 45) - 77, std::int64_t{123456789}}) {
    for (std::int64_t den : {std::int64_t{3}, -(std::int64_t{1} << 33) + 5, std::int64_t{1} << 20}) {
      const double exact = static_cast<double>(num) / static_cast<double>(den);
      if (std::fabs(exact) > std::ldexp(1.0, 40)) continue;
      EXPECT_NEAR(static_cast<double>(approx_div(num, den)), exact,
                  std::fabs(exact) * std::ldexp(1.0, -14) + 1);
    }
  }
}

}  // namespace
