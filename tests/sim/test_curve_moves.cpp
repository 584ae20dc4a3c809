// The static duty-to-position curve through the simulator's closed loop (sim::run: the firmware's
// App on the host plant, as ldm-sim and the boards run it), on a full-model plant whose spring
// hardens (k3 x^3) and whose force constant falls toward the stroke's ends: with the model's linear
// gain the moves land off target by several percent of the move; with a 16-point table measured
// from the plant itself (held at each duty until it stops, as a user would) they land within
// 0.5 % of the move. Also: the host plant's stroke-dependent terms (their static curve, their
// validation, the ideal model's refusal) and the run's refusal of bad tables.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "ldm/host/metrics.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/sim/runner.hpp"

namespace ldm::sim {
namespace {

void figure(const std::string& name, double value, const char* unit, const std::string& limit) {
  std::printf("figure %s %.6g %s (limit %s)\n", name.c_str(), value, unit, limit.c_str());
}

// The default plant (fitted to the paper's Table 1: L 2 mH, back-EMF, stops at +-20 mm) with a
// hardening spring, k3 x^3 = 2.3 % of k x at 10 mm (9.4 % at the stops), and a force constant
// (and back-EMF) falling by 12 % at the stops. Friction off: its band (friction / k, 1.2 % of a
// 10 mm move on the default plant) would hide what the curve does.
host::PlantParams bent_plant() {
  host::PlantParams p = host::default_plant();
  p.friction_n = 0.0;
  p.cubic_stiffness_n_per_m3 = 4000.0;
  p.force_constant_falloff = 0.12;
  p.force_constant_falloff_m = 0.020;
  return p;
}

RunConfig config_for(const host::PlantParams& plant, double from_m, double target_m) {
  RunConfig c;
  c.plant = plant;
  c.duty_max = host::default_duty_max();
  c.from_m = from_m;
  c.moves = {MoveCommand{0.0, target_m}};
  c.duration_s = 0.5;
  return c;
}

struct Landing {
  double error_pct = 0.0;  // (x(end) - target) / |move|, signed
  double settling_s = std::numeric_limits<double>::quiet_NaN();
  double tight_settling_s = std::numeric_limits<double>::quiet_NaN();  // +-0.5 %
  double overshoot_pct = 0.0;
};

Landing land(const RunConfig& c) {
  const RunResult r = run(c);
  EXPECT_TRUE(r.ok()) << r.error;
  Landing l;
  if (!r.ok()) return l;
  std::vector<double> t, x;
  for (const Sample& s : r.samples) {
    t.push_back(s.t_s);
    x.push_back(s.x_m);
  }
  const double target = c.moves.front().target_m;
  const double move = std::fabs(target - c.from_m);
  l.error_pct = (x.back() - target) / move * 100.0;
  const host::StepMetrics m = host::step_metrics(t, x, 0.0, r.samples.front().x_m, target);
  l.settling_s = m.settling_time_s;
  l.overshoot_pct = m.overshoot_pct;
  l.tight_settling_s = host::step_metrics(t, x, 0.0, r.samples.front().x_m, target, 0.005).settling_time_s;
  return l;
}

struct Move {
  const char* name;
  double from_m, to_m;
};
// The headline 10 mm move, and others across the stroke, both directions, from non-zero starts.
const Move kMoves[] = {
    {"0_to_10mm", 0.0, 10e-3},  {"0_to_-10mm", 0.0, -10e-3},    {"5_to_15mm", 5e-3, 15e-3},
    {"15_to_5mm", 15e-3, 5e-3}, {"-15_to_-5mm", -15e-3, -5e-3}, {"-12_to_4mm", -12e-3, 4e-3},
    {"8_to_18mm", 8e-3, 18e-3}, {"2_to_-8mm", 2e-3, -8e-3},
};

TEST(CurveMoves, ATableMeasuredFromThePlantLandsWithinHalfAPercentWhereTheLinearGainMissesBySeveral) {
  const host::PlantParams plant = bent_plant();
  // The table, as a user would measure it: 16 duties over the range that stays within the stops.
  const std::vector<CurvePointSpec> table = measure_curve(config_for(plant, 0.0, 0.01), 16);
  ASSERT_EQ(table.size(), 16u);
  std::printf("  measured table (duty %%: rest mm):");
  for (const CurvePointSpec& p : table) std::printf(" %.2f:%.4f", p.duty * 100, p.rest_m * 1e3);
  std::printf("\n");
  // The measurement is the plant's static curve (to its 10 nm settling tolerance).
  double measure_worst = 0.0;
  for (const CurvePointSpec& p : table)
    measure_worst = std::max(measure_worst, std::fabs(p.rest_m - host::static_rest_m(plant, p.duty)));
  figure("curve_measured_vs_static_worst", measure_worst * 1e9, "nm", "20");
  EXPECT_LE(measure_worst, 20e-9);

  double linear_headline = 0.0, linear_least = std::numeric_limits<double>::infinity();
  double table_worst = 0.0, settle_worst = 0.0, over_worst = 0.0;
  for (const Move& mv : kMoves) {
    RunConfig c = config_for(plant, mv.from_m, mv.to_m);
    const Landing lin = land(c);
    c.curve = table;
    const Landing tab = land(c);
    std::printf(
        "  %-12s linear gain: off by %+.2f %% of the move, settling (2 %%) %.1f ms | table: off by "
        "%+.3f %%, settling (2 %%) %.1f ms, (0.5 %%) %.1f ms, overshoot %.2f %%\n",
        mv.name, lin.error_pct, lin.settling_s * 1e3, tab.error_pct, tab.settling_s * 1e3,
        tab.tight_settling_s * 1e3, tab.overshoot_pct);
    figure(std::string{"curve_table_landing_error_"} + mv.name, std::fabs(tab.error_pct), "%", "0.5");
    figure(std::string{"curve_table_settling_"} + mv.name, tab.settling_s * 1e3, "ms", "150");
    EXPECT_LE(std::fabs(tab.error_pct), 0.5) << mv.name;
    EXPECT_TRUE(std::isfinite(tab.settling_s)) << mv.name;
    EXPECT_LE(tab.settling_s, 0.150) << mv.name;
    if (std::string{mv.name} == "0_to_10mm") linear_headline = std::fabs(lin.error_pct);
    linear_least = std::min(linear_least, std::fabs(lin.error_pct));
    table_worst = std::max(table_worst, std::fabs(tab.error_pct));
    settle_worst = std::max(settle_worst, tab.settling_s);
    over_worst = std::max(over_worst, tab.overshoot_pct);
  }
  // The curve matters: the headline move misses by several percent with the linear gain.
  figure("curve_linear_gain_landing_error_10mm", linear_headline, "%", ">= 3");
  EXPECT_GE(linear_headline, 3.0);
  figure("curve_table_landing_error_worst", table_worst, "%", "0.5");
  figure("curve_table_settling_worst", settle_worst * 1e3, "ms", "150");
  std::printf(
      "  least linear-gain miss %.2f %% (moves ending near the centre, where the curve is straight); "
      "worst overshoot with the table %.2f %%\n",
      linear_least, over_worst);
}

TEST(CurveMoves, ARetargetMidMoveAndTheOtherProfileKindsHoldTheTablesDuty) {
  const host::PlantParams plant = bent_plant();
  RunConfig c = config_for(plant, 0.0, 0.0);
  c.curve = measure_curve(c, 16);
  // A retarget at 15 ms, mid-move: planned from the moving state with the chord from there.
  c.moves = {MoveCommand{0.0, 12e-3}, MoveCommand{0.015, 16e-3}};
  const RunResult r = run(c);
  ASSERT_TRUE(r.ok()) << r.error;
  const double retarget_pct = (r.samples.back().x_m - 16e-3) / 16e-3 * 100.0;
  figure("curve_table_retarget_landing_error", std::fabs(retarget_pct), "%", "0.5");
  EXPECT_LE(std::fabs(retarget_pct), 0.5);
  // The paper's single-stage kind and a ZV-shaped move end on the table's hold as well.
  for (const ProfileKind kind : {ProfileKind::single, ProfileKind::shaped}) {
    RunConfig k = config_for(plant, 0.0, 10e-3);
    k.curve = c.curve;
    k.kind = kind;
    k.shaper = shaping::Kind::zv;
    k.duration_s = 1.0;
    const RunResult rk = run(k);
    ASSERT_TRUE(rk.ok()) << rk.error;
    const double pct = (rk.samples.back().x_m - 10e-3) / 10e-3 * 100.0;
    const std::string name = kind == ProfileKind::single ? "single" : "zv_shaped";
    figure("curve_table_landing_error_" + name, std::fabs(pct), "%", "0.5");
    EXPECT_LE(std::fabs(pct), 0.5) << name;
  }
  // The robust profile (host/robust, planned on the move mapped as plan_on_curve maps it) from a
  // held start: its hold is the table's too (about 2 s: the planner's LPs).
  RunConfig rb = config_for(plant, 5e-3, 10e-3);
  rb.curve = c.curve;
  rb.kind = ProfileKind::robust;
  const RunResult rr = run(rb);
  ASSERT_TRUE(rr.ok()) << rr.error;
  const double robust_pct = (rr.samples.back().x_m - 10e-3) / 5e-3 * 100.0;
  figure("curve_table_landing_error_robust", std::fabs(robust_pct), "%", "0.5");
  EXPECT_LE(std::fabs(robust_pct), 0.5);
}

TEST(CurveMoves, WithoutATableOrBendTheRunIsAsBefore) {
  // A table that is the model's own line (two points on the gain) plans the same moves within a
  // Q16 step; no table: bit for bit what a run without the field gives (same samples).
  RunConfig c = config_for(host::default_plant(), 2e-3, 10e-3);
  const RunResult plain = run(c);
  ASSERT_TRUE(plain.ok()) << plain.error;
  RunConfig again = c;
  again.curve.clear();
  const RunResult same = run(again);
  ASSERT_EQ(plain.samples.size(), same.samples.size());
  for (std::size_t i = 0; i < plain.samples.size(); ++i) ASSERT_EQ(plain.samples[i].x_m, same.samples[i].x_m);
  const double gain = c.plant.gain_m_per_duty();
  c.curve = {{-0.5, -0.5 * gain}, {0.5, 0.5 * gain}};
  const RunResult lined = run(c);
  ASSERT_TRUE(lined.ok()) << lined.error;
  EXPECT_NEAR(lined.samples.back().x_m, plain.samples.back().x_m, gain / 65536.0);
  // The curve's terms off: the plant is linear in x, its rests gain * u exactly.
  const host::PlantParams p = host::default_plant();
  EXPECT_TRUE(p.linear_in_x());
  EXPECT_EQ(host::static_rest_m(p, 0.15), p.gain_m_per_duty() * 0.15);
  EXPECT_EQ(p.force_constant_at(0.01), p.force_constant_n_per_a);
  EXPECT_EQ(p.spring_force_n(0.01), p.stiffness_n_per_m * 0.01);
}

TEST(CurveMoves, ThePlantsBentStaticCurveAndItsChecks) {
  const host::PlantParams p = bent_plant();
  EXPECT_FALSE(p.linear_in_x());
  EXPECT_FALSE(p.validate()) << *p.validate();
  // The exact rest balances the forces, and bends below the linear gain toward the ends.
  for (const double u : {-0.3, -0.15, -0.01, 0.0, 0.05, 0.15, 0.25}) {
    const double x = host::static_rest_m(p, u);
    const double residual = p.force_constant_at(x) * u * p.supply_v / p.resistance_ohm - p.spring_force_n(x);
    EXPECT_LE(std::fabs(residual), 1e-12) << u;
    EXPECT_LE(std::fabs(x), std::fabs(p.gain_m_per_duty() * u)) << u;
  }
  const double short_pct = (1.0 - host::static_rest_m(p, 0.15) / (p.gain_m_per_duty() * 0.15)) * 100.0;
  std::printf("  15 %% duty holds %.4f mm (the linear gain: 10 mm), %.2f %% short\n",
              host::static_rest_m(p, 0.15) * 1e3, short_pct);
  // Pressed against a stop beyond it.
  EXPECT_EQ(host::static_rest_m(p, 0.57), p.stop_high_m);
  // The full model held at a duty settles there (as measure_static_curve does it).
  const double duties[] = {0.2};
  const auto measured = host::measure_static_curve(p, host::FullModelOptions{}, duties);
  ASSERT_EQ(measured.size(), 1u);
  EXPECT_NEAR(measured[0].rest_m, host::static_rest_m(p, 0.2), 20e-9);
  EXPECT_GT(measured[0].settle_s, 0.0);

  // The ideal model refuses the stroke-dependent terms (it is linear in x); a run picks the full one.
  try {
    (void)host::make_ideal_plant(p);
    ADD_FAILURE() << "the ideal plant took a cubic spring";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string{e.what()}.find("needs the full model"), std::string::npos) << e.what();
  }
  host::PlantParams ideal = p;
  ideal.inductance_h = 0.0;
  ideal.back_emf_v_s_per_m = 0.0;
  RunConfig c = config_for(ideal, 0.0, 5e-3);
  EXPECT_TRUE(needs_full_model(c));
  EXPECT_TRUE(run(c).ok());

  // Validation, one line each.
  const auto message = [&](auto change) {
    host::PlantParams q = p;
    change(q);
    const auto m = q.validate();
    return m ? *m : std::string{};
  };
  EXPECT_NE(message([](host::PlantParams& q) { q.cubic_stiffness_n_per_m3 = -1.0; }).find("cubic stiffness"),
            std::string::npos);
  EXPECT_NE(
      message([](host::PlantParams& q) { q.force_constant_falloff = 1.0; }).find("falloff must be in [0, 1)"),
      std::string::npos);
  EXPECT_NE(message([](host::PlantParams& q) { q.force_constant_falloff_m = 0.0; }).find("falloff distance"),
            std::string::npos);
  const std::string reach = message([](host::PlantParams& q) { q.stop_high_m = 0.1; });
  EXPECT_NE(reach.find("falls to 0 within the stroke"), std::string::npos) << reach;
  std::printf("  e.g.: %s\n", reach.c_str());
  // Without a falloff its distance is unused (0 is fine).
  host::PlantParams no_falloff = host::default_plant();
  no_falloff.cubic_stiffness_n_per_m3 = 1000.0;
  EXPECT_FALSE(no_falloff.validate());
}

TEST(CurveMoves, BadTablesAreRefusedWithOneLineNamingThePoint) {
  const double g = host::default_plant().gain_m_per_duty();
  const auto error = [&](std::vector<CurvePointSpec> table) {
    RunConfig c = config_for(host::default_plant(), 0.0, 5e-3);
    c.curve = std::move(table);
    const RunResult r = run(c);
    EXPECT_FALSE(r.ok());
    EXPECT_FALSE(r.runtime_failure);
    EXPECT_EQ(r.error.find('\n'), std::string::npos);
    return r.error;
  };
  const auto has = [](const std::string& text, const char* part) {
    EXPECT_NE(text.find(part), std::string::npos) << text;
  };
  has(error({{0.1, 0.1 * g}}), "curve table: 1 point: a curve needs at least 2 points");
  std::vector<CurvePointSpec> many;
  for (int i = 0; i < 17; ++i) many.push_back({i * 0.05 - 0.4, (i * 0.05 - 0.4) * g});
  has(error(many), "curve table: 17 points: a curve holds at most 16 points");
  has(error({{-0.1, -0.1 * g}, {0.1, 0.1 * g}, {0.1, 0.11 * g}}),
      "curve table: point 3 (10 %, 7.33333 mm): duties must increase strictly (no duplicates)");
  has(error({{-0.1, -0.1 * g}, {0.1, 0.1 * g}, {0.1000001, 0.11 * g}}), "point 3");  // the same Q16 step
  has(error({{-0.1, -0.1 * g}, {0.0, 0.0}, {0.1, 0.0}}),
      "point 3 (10 %, 0 mm): rest positions must increase");
  has(error({{-1.5, -0.01}, {0.1, 0.1 * g}}), "point 1 (-150 %, -10 mm): a duty is beyond +-100 %");
  has(error({{0.0, 0.0}, {0.1, std::nan("")}}), "point 2");
  has(error({{0.0, 0.0}, {0.1, 2.0}}), "beyond +-2^30 nm");
  has(error({{0.0, 0.0}, {0.5, 1e-7}}), "slope is outside");
  has(error({{0.0, 0.7}, {0.1, 0.75}}), "curve table: the end segments extended");
  // A start or target the table cannot hold within the limit.
  RunConfig c = config_for(host::default_plant(), 0.0, 18e-3);
  c.curve = {{-0.2, -0.005}, {0.2, 0.005}};  // 25 mm per full duty: 18 mm needs 72 %
  const RunResult r = run(c);
  EXPECT_FALSE(r.ok());
  has(r.error, "target 18 mm needs a hold duty of 71.9");
  c.from_m = 16e-3;
  c.moves.front().target_m = 0.0;
  has(run(c).error, "start 16 mm is beyond what the duty limit can hold");
}

}  // namespace
}  // namespace ldm::sim
