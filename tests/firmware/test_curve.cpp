// The static duty-to-position curve (curve.hpp) and where the firmware uses it: the table's checked
// construction and its refusals, the forward lookup (exact at the points, within 1.5 nm of the
// line between them), the inverse (exact rounding against a 128-bit reference, at the edges and
// beyond the ends), the chord plan (plan_on_curve: its hold is the curve's, and played on the
// chord's linear plant it ends at rest on the target), and the App, estimator and prediction
// taking their rests from it; without a curve, the App as before.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/curve.hpp"
#include "ldm/estimator.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/planner.hpp"
#include "ldm/predict.hpp"

namespace {

using namespace ldm;

void figure(const char* name, double value, const char* unit, const char* limit) {
  std::printf("figure %s %.6g %s (limit %s)\n", name, value, unit, limit);
}

CurvePoint pt(std::int32_t q16, std::int32_t nm) { return CurvePoint{Duty::from_q16(q16), PositionNm{nm}}; }

Expected<Curve, CurveError> make(std::vector<CurvePoint> p) { return make_curve(p); }

// A bent curve like a hardening spring's (the gain falls toward the ends), in the default plant's
// range: 66.7 mm per full duty at the centre, 9 points over +-40 %.
std::vector<CurvePoint> bent_points() {
  std::vector<CurvePoint> p;
  for (int i = -4; i <= 4; ++i) {
    const double u = i * 0.1;
    const double x = 0.0666667 * u * (1.0 - 0.9 * u * u);  // m
    p.push_back(pt(static_cast<std::int32_t>(std::lround(u * 65536)),
                   static_cast<std::int32_t>(std::lround(x * 1e9))));
  }
  return p;
}

// 128 bits for the reference (the products reach 2^63).
__extension__ typedef __int128 Wide;

// round(n / d) half away from zero in 128 bits (the reference for the inverse).
std::int64_t round_div(Wide n, Wide d) {
  const bool neg = (n < 0) != (d < 0);
  const Wide an = n < 0 ? -n : n, ad = d < 0 ? -d : d;
  const Wide q = (2 * an + ad) / (2 * ad);
  return static_cast<std::int64_t>(neg ? -q : q);
}
// The exact inverse on the table's own segment rule (the end segments extended), 2^-bits duty.
std::int64_t exact_inverse(const std::vector<CurvePoint>& p, std::int64_t x, unsigned bits) {
  std::size_t i = 0;
  while (i + 2 < p.size() && p[i + 1].rest.nm() <= x) ++i;
  const Wide du = p[i + 1].duty.q16() - p[i].duty.q16(), dx = p[i + 1].rest.nm() - p[i].rest.nm();
  return (std::int64_t{p[i].duty.q16()} << bits) +
         round_div((Wide{x} - p[i].rest.nm()) * du * (Wide{1} << bits), dx);
}
// The straight line the forward lookup follows, in double.
double exact_rest(const std::vector<CurvePoint>& p, double q16) {
  std::size_t i = 0;
  while (i + 2 < p.size() && p[i + 1].duty.q16() <= q16) ++i;
  const double u0 = p[i].duty.q16(), u1 = p[i + 1].duty.q16();
  return p[i].rest.nm() + (q16 - u0) * (p[i + 1].rest.nm() - p[i].rest.nm()) / (u1 - u0);
}

TEST(Curve, RefusesBadTablesWithTheirReason) {
  EXPECT_EQ(make({}).error(), CurveError::too_few_points);
  EXPECT_EQ(make({pt(0, 0)}).error(), CurveError::too_few_points);
  std::vector<CurvePoint> many;
  for (int i = 0; i < 17; ++i) many.push_back(pt(i * 1000, i * 1'000'000));
  EXPECT_EQ(make(many).error(), CurveError::too_many_points);
  many.pop_back();
  EXPECT_TRUE(make(many).ok()) << "16 points";
  EXPECT_EQ(make({pt(-65537, -1'000'000), pt(0, 0)}).error(), CurveError::duty_out_of_range);
  EXPECT_EQ(make({pt(0, 0), pt(65537, 1'000'000)}).error(), CurveError::duty_out_of_range);
  EXPECT_EQ(make({pt(0, 0), pt(1000, 1 << 30)}).error(), CurveError::position_out_of_range);
  EXPECT_EQ(make({pt(0, -(1 << 30)), pt(1000, 0)}).error(), CurveError::position_out_of_range);
  EXPECT_EQ(make({pt(0, 0), pt(0, 1'000'000)}).error(), CurveError::duties_not_increasing);  // a duplicate
  EXPECT_EQ(make({pt(0, 0), pt(-10, 1'000'000)}).error(), CurveError::duties_not_increasing);
  EXPECT_EQ(make({pt(0, 0), pt(1000, 0)}).error(), CurveError::positions_not_increasing);
  EXPECT_EQ(make({pt(0, 0), pt(1000, -5)}).error(), CurveError::positions_not_increasing);
  // Slopes: 1e3 .. 2^29 nm per full duty. 1 nm over 100 Q16 steps is 655 nm per full duty.
  EXPECT_EQ(make({pt(0, 0), pt(100, 1)}).error(), CurveError::slope_out_of_range);
  EXPECT_TRUE(make({pt(0, 0), pt(65536, 1000)}).ok()) << "1 um per full duty, the least";
  EXPECT_EQ(make({pt(0, 0), pt(65536, 999)}).error(), CurveError::slope_out_of_range);
  EXPECT_EQ(make({pt(0, 0), pt(1, 8193)}).error(), CurveError::slope_out_of_range);  // 8193 * 65536 > 2^29
  EXPECT_TRUE(make({pt(-1, -4096), pt(1, 4096)}).ok()) << "2^29 nm per full duty, the most";
  // The ends extended to +-100 %: 2^29 nm per full duty from 0.7 m at 0 % leaves the range.
  EXPECT_EQ(make({pt(0, 700'000'000), pt(1, 700'008'192)}).error(), CurveError::reach_out_of_range);
  EXPECT_EQ(make({pt(-1, -700'008'192), pt(0, -700'000'000)}).error(), CurveError::reach_out_of_range);
  EXPECT_TRUE(make({pt(0, 500'000'000), pt(1, 500'008'192)}).ok()) << "reaches 2^30 - 36,870,912 at +100 %";
  EXPECT_TRUE(make({pt(-65536, -(1 << 29)), pt(65536, (1 << 29))}).ok()) << "the full range at 2^29";
  for (const CurveError e :
       {CurveError::too_few_points, CurveError::too_many_points, CurveError::duty_out_of_range,
        CurveError::position_out_of_range, CurveError::duties_not_increasing,
        CurveError::positions_not_increasing, CurveError::slope_out_of_range, CurveError::reach_out_of_range})
    EXPECT_STRNE(to_string(e), "unknown curve error");
}

TEST(Curve, FitsItsStatedSize) {
  // The points and the segments' gains: what a board that keeps a table in RAM pays.
  figure("curve_table_bytes", sizeof(Curve), "bytes", "192");
  EXPECT_LE(sizeof(Curve), 192u);
}

TEST(Curve, ForwardIsExactAtThePointsAndWithinOneAndAHalfNmBetween) {
  const std::vector<CurvePoint> p = bent_points();
  const Curve c = make(p).value();
  ASSERT_EQ(c.size(), p.size());
  for (std::size_t i = 0; i < p.size(); ++i) {
    EXPECT_EQ(c.point(i), p[i]);
    EXPECT_EQ(c.rest_nm(p[i].duty), p[i].rest.nm()) << "point " << i;
  }
  double worst = 0.0;
  for (std::int32_t q = -65536; q <= 65536; q += 7) {
    const double err = std::fabs(c.rest_nm(Duty::from_q16(q)) - exact_rest(p, q));
    worst = std::fmax(worst, err);
  }
  figure("curve_forward_worst_error", worst, "nm", "1.5");
  EXPECT_LE(worst, 1.5);
  // Beyond +-100 %: as +-100 %. An odd table gives rests odd within the two lookups' 1.5 nm (the
  // segments are walked from their lower points).
  EXPECT_EQ(c.rest_nm(Duty::from_q16(200'000)), c.rest_nm(Duty::full()));
  EXPECT_EQ(c.rest_nm(Duty::from_q16(-200'000)), c.rest_nm(-Duty::full()));
  for (std::int32_t q = 0; q <= 65536; q += 97)
    EXPECT_LE(std::abs(c.rest_nm(Duty::from_q16(-q)) + c.rest_nm(Duty::from_q16(q))), 3);
  // The extended ends follow the end segments.
  EXPECT_NEAR(c.rest_nm(Duty::full()), exact_rest(p, 65536), 1.5);
  // The segments and their gains.
  EXPECT_EQ(c.segment_of_duty(-65536), 0u);
  EXPECT_EQ(c.segment_of_duty(p[3].duty.q16()), 3u);
  EXPECT_EQ(c.segment_of_duty(p[3].duty.q16() - 1), 2u);
  EXPECT_EQ(c.segment_of_duty(65536), p.size() - 2);
  EXPECT_EQ(c.segment_of_rest(INT32_MIN), 0u);
  EXPECT_EQ(c.segment_of_rest(p[5].rest.nm()), 5u);
  EXPECT_EQ(c.segment_of_rest(INT32_MAX), p.size() - 2);
  EXPECT_NEAR(c.segment_gain(4),
              (p[5].rest.nm() - p[4].rest.nm()) * 65536.0 / (p[5].duty.q16() - p[4].duty.q16()), 0.5);
}

TEST(Curve, InverseRoundsExactlyEverywhereAndBeyondTheEnds) {
  std::mt19937 rng(11);
  std::vector<std::vector<CurvePoint>> tables{bent_points()};
  // Random monotone tables: 2..16 points, random steps (slopes within the range).
  for (int t = 0; t < 200; ++t) {
    const int n = 2 + static_cast<int>(rng() % 15);
    std::vector<CurvePoint> p;
    std::int64_t u = -65536 + static_cast<std::int64_t>(rng() % 20000);
    std::int64_t x = -static_cast<std::int64_t>(rng() % 100'000'000);
    for (int i = 0; i < n && u <= 65536; ++i) {
      p.push_back(pt(static_cast<std::int32_t>(u), static_cast<std::int32_t>(x)));
      const std::int64_t du = 1 + rng() % (120'000 / n);
      u += du;
      x += static_cast<std::int64_t>(du * (20 + rng() % 2000) / 1);  // 1.3 mm .. 131 mm per full duty
    }
    if (p.size() >= 2 && make(p).ok()) tables.push_back(p);
  }
  ASSERT_GT(tables.size(), 150u);
  std::int64_t mismatches = 0, checked = 0;
  for (const auto& p : tables) {
    const Curve c = make(p).value();
    std::vector<std::int64_t> xs{INT32_MIN, INT32_MAX, -(1 << 30) + 1, (1 << 30) - 1, 0};
    for (const CurvePoint& q : p) {
      for (int d = -2; d <= 2; ++d) xs.push_back(std::int64_t{q.rest.nm()} + d);
    }
    for (int k = 0; k < 200; ++k) xs.push_back(static_cast<std::int32_t>(rng()) / 4);
    for (const std::int64_t x64 : xs) {
      if (x64 < INT32_MIN || x64 > INT32_MAX) continue;
      const auto x = static_cast<std::int32_t>(x64);
      ++checked;
      if (c.hold_q16(x) != exact_inverse(p, x, 0)) ++mismatches;
      if (c.duty_q30(x) != exact_inverse(p, x, Curve::kFineBits)) ++mismatches;
    }
    for (const CurvePoint& q : p) EXPECT_EQ(c.hold_q16(q.rest.nm()), q.duty.q16());
  }
  std::printf("  %lld inverse lookups on %zu tables\n", static_cast<long long>(checked), tables.size());
  figure("curve_inverse_rounding_mismatches", static_cast<double>(mismatches), "lookups", "0");
  EXPECT_EQ(mismatches, 0);
  // A tie rounds away from zero: 1 nm on a 2 nm-per-Q16-step segment is half a step.
  const Curve tie = make({pt(-100, -200'000), pt(0, 0), pt(100'00, 2 * 100'00)}).value();
  EXPECT_EQ(tie.hold_q16(1), 1);
  EXPECT_EQ(tie.hold_q16(-1), 0);  // the other segment: 2000 nm per Q16 step, far below a half
  EXPECT_EQ(tie.hold_q16(3), 2);
}

TEST(Curve, ForwardAndInverseAgreeWithinAStep) {
  const std::vector<CurvePoint> p = bent_points();
  const Curve c = make(p).value();
  double worst_x = 0.0;
  std::int64_t worst_u = 0;
  for (std::int32_t q = -65536; q <= 65536; q += 13) {
    const std::int32_t x = c.rest_nm(Duty::from_q16(q));
    const std::int64_t back = c.hold_q16(x);
    worst_u = std::max<std::int64_t>(worst_u, back > q ? back - q : q - back);
    const double seg_step = c.segment_gain(c.segment_of_duty(q)) / 65536.0;  // nm per Q16 step
    worst_x = std::fmax(worst_x, std::fabs(c.rest_nm(Duty::from_q16(static_cast<std::int32_t>(back))) - x) /
                                     (seg_step / 2 + 1.5));
  }
  // 1 um per Q16 step here: a 1.5 nm forward error cannot move the rounded inverse.
  EXPECT_EQ(worst_u, 0);
  EXPECT_LE(worst_x, 1.0);
}

// The chord's linear plant in double: w, zeta of the model; rests x0 + (u - U0) Gc (Gc the chord
// gain per unit duty). Returns the end of the profile played from `start`, after `settle` ticks of
// its hold, as (x, v / w) in nm.
struct End {
  double x_nm, y_nm;
};
End play_on_chord(const ModelSpec& spec, State start, double u0, double gc_nm, const Profile& prof,
                  std::uint32_t extra) {
  const double w = spec.omega_urad_s * 1e-6;
  const double offset_nm = start.x_nm - u0 * gc_nm;  // the line's rest at duty 0
  auto plant = host::make_ideal_plant(host::plant_from_dynamics(w, spec.zeta_ppm * 1e-6, gc_nm * 1e-9));
  plant->reset(host::PlantState{(start.x_nm - offset_nm) * 1e-9, start.y_nm * w * 1e-9, 0.0});
  const double tick = spec.tick_us * 1e-6;
  for (std::size_t i = 0; i < prof.size(); ++i) {
    const std::uint32_t n = i + 1 == prof.size() ? extra : prof[i].length.count();
    for (std::uint32_t k = 0; k < n; ++k) plant->advance(tick, prof[i].duty.q16() / 65536.0);
  }
  const auto s = plant->state();
  return End{s.x_m * 1e9 + offset_nm, s.v_mps / w * 1e9};
}

TEST(Curve, TheChordPlanHoldsTheCurvesDutyAndLandsOnTheTarget) {
  const std::vector<CurvePoint> p = bent_points();
  const Curve c = make(p).value();
  const ModelSpec spec{41'265'760, 829'000, 66'666'667, 100};
  const Model m = make_model(spec).value();
  const Duty limit = Duty::from_centi_pct(5797);
  struct Move {
    std::int32_t from, to;
  };
  // Across the stroke, both directions, from non-zero starts, within one segment and across several.
  const Move moves[] = {{0, 10'000'000},           {0, -10'000'000},         {5'000'000, 15'000'000},
                        {15'000'000, 5'000'000},   {-12'000'000, 4'000'000}, {3'000'000, 3'400'000},
                        {-20'000'000, 20'000'000}, {7'000'000, 7'000'500},   {0, 0}};
  double worst = 0.0;
  for (const Move& mv : moves) {
    const State start{c.rest_nm(Duty::from_q16(static_cast<std::int32_t>(c.hold_q16(mv.from)))), 0};
    const auto plan = plan_on_curve(m, c, start, PositionNm{mv.to}, limit);
    ASSERT_TRUE(plan.ok()) << mv.from << " -> " << mv.to << ": " << to_string(plan.error());
    const OptimalPlan& pl = plan.value();
    EXPECT_EQ(pl.hold.q16(), c.hold_q16(mv.to));
    EXPECT_EQ(pl.profile.hold_duty(), pl.hold);
    EXPECT_EQ(pl.goal_nm, c.rest_nm(pl.hold));
    // The chord (or the segment's gain) the plan assumed, and its end played on that line.
    const double u0 = static_cast<double>(c.duty_q30(start.x_nm)) / (1ll << 30);
    const double u1 = static_cast<double>(c.duty_q30(mv.to)) / (1ll << 30);
    const std::size_t seg = c.segment_of_rest(mv.to);
    const bool same = c.segment_of_rest(start.x_nm) == seg || std::fabs(u1 - u0) < 1.0 / 65536;
    const double gc = same ? c.segment_gain(seg) : (mv.to - start.x_nm) / (u1 - u0);
    const End e = play_on_chord(spec, start, u0, gc, pl.profile, 1);
    // The line's rest of the hold, and the planner's bound (planner.hpp) scaled by Gc / G.
    const double goal = start.x_nm + (pl.hold.q16() / 65536.0 - u0) * gc;
    const double theta = spec.omega_urad_s * 1e-6 * spec.tick_us * 1e-6;
    const double bound = gc * (std::ldexp(1.0, -20) + theta * std::ldexp(1.0, -17)) + 2.0;
    const double err = std::hypot(e.x_nm - goal, e.y_nm);
    worst = std::fmax(worst, err / bound);
    EXPECT_LE(err, bound) << mv.from << " -> " << mv.to;
    EXPECT_LE(std::fabs(goal - mv.to), gc / 131072.0 + 2.0) << "the hold's line rest is the target's";
  }
  figure("curve_chord_plan_end_error_worst", worst, "bounds", "1");
}

TEST(Curve, ChordPlanRefusals) {
  const Curve c = make(bent_points()).value();
  const Model m = make_model(ModelSpec{41'265'760, 829'000, 66'666'667, 100}).value();
  const Duty limit = Duty::from_centi_pct(2000);
  // 13 mm: the linear gain holds it at 19.5 %, the bent curve needs more than 20 %.
  EXPECT_TRUE(plan_optimal(m, State{}, PositionNm{13'000'000}, limit).ok());
  ASSERT_GT(c.hold_q16(13'000'000), limit.q16());
  EXPECT_EQ(plan_on_curve(m, c, State{}, PositionNm{13'000'000}, limit).error(),
            PlanError::target_not_holdable);
  EXPECT_EQ(plan_on_curve(m, c, State{}, PositionNm{1'000'000}, Duty{}).error(),
            PlanError::duty_limit_invalid);
  EXPECT_EQ(plan_on_curve(m, c, State{1 << 30, 0}, PositionNm{0}, limit).error(),
            PlanError::state_out_of_range);
  EXPECT_EQ(plan_on_curve(m, c, State{0, -(1 << 30)}, PositionNm{0}, limit).error(),
            PlanError::state_out_of_range);
  // A start the curve holds only beyond 4 x full duty (the end segment extended: about 4.5 mm per 10 %).
  ASSERT_GT(c.duty_q30(300'000'000), std::int64_t{4} << 30);
  EXPECT_EQ(plan_on_curve(m, c, State{300'000'000, 0}, PositionNm{0}, limit).error(),
            PlanError::state_out_of_range);
  // At rest on the target already: just the hold.
  const std::int32_t at = c.rest_nm(Duty::from_q16(static_cast<std::int32_t>(c.hold_q16(5'000'000))));
  const auto hold = plan_on_curve(m, c, State{at, 0}, PositionNm{5'000'000}, limit);
  ASSERT_TRUE(hold.ok());
  EXPECT_EQ(hold.value().profile.size(), 1u);
}

TEST(Curve, EstimatorAndPredictionTakeTheirRestsFromTheCurve) {
  const Curve c = make({pt(-30'000, -15'000'000), pt(0, 1'000), pt(30'000, 20'000'000)}).value();
  const Model m = make_model(ModelSpec{50'000'000, 700'000, 66'666'667, 100}).value();
  Estimator est{m, State{}, &c};
  EXPECT_EQ(est.curve(), &c);
  for (int k = 0; k < 4000; ++k) est.advance(Duty{});  // the bridge off: the curve's rest of 0
  EXPECT_NEAR(est.state().x_nm, 1'000, 100);
  const Duty d = Duty::from_q16(20'000);
  for (int k = 0; k < 4000; ++k) est.advance(d);
  EXPECT_NEAR(est.state().x_nm, c.rest_nm(d), 100);
  EXPECT_GT(std::abs(c.rest_nm(d) - m.rest_nm(d)), 1'000'000) << "the curve differs from the gain here";
  // predict() plays a cursor ahead exactly as the estimator steps it, with the same rests.
  Playback pb;
  pb.running = true;
  pb.profile.push(Duty::from_q16(-25'000), Ticks{37});
  pb.profile.push(Duty::from_q16(10'000), Ticks{12});
  pb.profile.push(Duty::from_q16(5'000), Ticks{0});
  pb.cursor = pb.profile.first_tick();
  Estimator stepped{m, State{2'000'000, 300'000}, &c};
  stepped.advance(pb.profile[0].duty);  // the tick the cursor describes
  const State after_first = stepped.state();
  Cursor cur = pb.cursor;
  for (int k = 0; k < 80; ++k) {
    pb.profile.next_tick(cur);
    stepped.advance(pb.profile[cur.stage].duty);
  }
  // (Within the few nm by which n ticks at once round differently from n single ticks.)
  const State predicted = predict(m, after_first, pb, 80, Duty::full(), &c);
  EXPECT_NEAR(predicted.x_nm, stepped.state().x_nm, 8);
  EXPECT_NEAR(predicted.y_nm, stepped.state().y_nm, 8);
  Playback off;
  EXPECT_EQ(predict(m, State{5'000, 0}, off, 10, Duty::full(), &c), m.advance(State{5'000, 0}, 1'000, 10));
}

struct NullDog {
  void start() noexcept {}
  void feed() noexcept {}
};
using TestApp = App<hal::FakeBridge, NullDog, hal::SpinLock>;

TEST(Curve, TheAppHoldsAndPlansWithTheCurveAndWithoutItAsBefore) {
  const Curve c = make(bent_points()).value();
  const Model m = make_model(ModelSpec{41'265'760, 829'000, 66'666'667, 100}).value();
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, 65535};
  hal::SpinLock lock;
  NullDog dog;
  AppConfig cfg{Duty::from_centi_pct(5797), Ticks{5}, Ticks{0}};
  const TestApp plain{bridge, dog, lock, m, cfg};
  cfg.curve = &c;
  const State start{c.rest_nm(Duty::from_q16(static_cast<std::int32_t>(c.hold_q16(-4'000'000)))), 0};
  TestApp app{bridge, dog, lock, m, cfg, start};
  // Without a curve: the model's gain, as the planner computes it.
  EXPECT_EQ(plain.rest_nm(Duty::from_q16(12'345)), m.rest_nm(Duty::from_q16(12'345)));
  EXPECT_EQ(plain.hold_duty(PositionNm{10'000'000}).value().q16(),
            fx::div_round(std::int64_t{10'000'000} * 65536, 66'666'667));
  EXPECT_EQ(plain.hold_duty(PositionNm{40'000'000}).error(), PlanError::target_not_holdable);
  // With one: the curve's.
  EXPECT_EQ(app.rest_nm(Duty::from_q16(12'345)), c.rest_nm(Duty::from_q16(12'345)));
  EXPECT_EQ(app.hold_duty(PositionNm{10'000'000}).value().q16(), c.hold_q16(10'000'000));
  app.start();
  app.hold_from_start(app.hold_duty(PositionNm{start.x_nm}).value());
  // An optimal move, then one of the paper's kinds, then an uploaded profile: each holds the
  // curve's duty, and the estimate settles on the curve's rest of it.
  Command opt;
  opt.target = PositionNm{12'000'000};
  Command dual;
  dual.target = PositionNm{-6'000'000};
  dual.profile = MoveProfile::dual;
  dual.t1 = Ticks{40};
  for (const Command& cmd : {opt, dual}) {
    ASSERT_EQ(app.submit(cmd), Reject::none);
    for (int k = 0; k < 6000; ++k) {
      app.on_tick();
      app.poll();
    }
    const Duty hold = app.last_plan().hold_duty();
    EXPECT_EQ(hold.q16(), c.hold_q16(cmd.target.nm()));
    EXPECT_TRUE(app.status().move_done);
    // The estimator's own rounding leaves it a few hundred nm from rest on this slow a plant.
    EXPECT_NEAR(app.estimate().x_nm, c.rest_nm(hold), 400);
    EXPECT_NEAR(app.estimate().x_nm, cmd.target.nm(), 1000) << "a Q16 step is 1 um here";
  }
  Profile up;
  up.push(Duty::from_centi_pct(3000), Ticks{30});
  up.push(Duty::from_centi_pct(500), Ticks{0});
  ASSERT_EQ(app.submit_play(up), Reject::none);
  for (int k = 0; k < 20; ++k) {
    app.on_tick();
    app.poll();
  }
  EXPECT_EQ(app.status().target.nm(), c.rest_nm(Duty::from_centi_pct(500)));
}

}  // namespace
