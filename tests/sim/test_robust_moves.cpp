// The robust planner's claims (issue: robust moves), checked through the simulator's closed loop
// (sim::run: the firmware's App plays the planner's stages on the host plant, as ldm-sim and the
// boards do), on true plants the planner was not designed on:
// - the lightly damped plant (omega 100 rad/s, zeta 0.05, 10 mm per full duty, 5 mm move, the
//   default duty limit) with omega +-10 %: the worst settling over plants between the design
//   samples within 1.15 x the minimax bound (host/robust's LP, the best any duty profile within
//   the limit reaches on the sampled set), at least 25 % shorter than the best of ZV, ZVD and EI
//   over the same plants, overshoot at most 1 % on every one of them;
// - the same with a zeta uncertainty, and for a move down from a held start;
// - the price of robustness on the default plant (the robust move at +-10 % at the nominal plant
//   against the optimal move), printed, and the robust plan within 1.15 x the minimax bound of
//   the firmware's model of that plant (the price is the set's);
// - the planner's refusals: an uncertainty outside 0..50 %, an undamped model, a target the limit
//   cannot hold, no staged profile that can settle the set (all bad input, nothing planned).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "ldm/host/metrics.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/profile.hpp"
#include "ldm/robust/minimax.hpp"
#include "ldm/robust/staged.hpp"
#include "ldm/sim/runner.hpp"

namespace ldm::sim {
namespace {

void figure(const std::string& name, double value, const char* unit, const std::string& limit) {
  std::printf("figure %s %.6g %s (limit %s)\n", name.c_str(), value, unit, limit.c_str());
}
std::string num(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.6g", v);
  return text;
}

host::PlantParams light_plant() { return host::light_plant(); }

struct Outcome {
  double settling_s = std::numeric_limits<double>::infinity();  // from the command
  double overshoot_pct = 0.0;
  std::size_t stages = 0;  // as the application played them
};

Outcome run_move(const host::PlantParams& plant, ProfileKind kind, shaping::Kind shaper, TrueScale scale,
                 double from_m, double target_m, double omega_pct = 10.0, double zeta_pct = 0.0,
                 double duration_s = 1.0) {
  RunConfig c;
  c.plant = plant;
  c.duty_max = host::default_duty_max();
  c.kind = kind;
  c.shaper = shaper;
  c.robust_omega_pct = omega_pct;
  c.robust_zeta_pct = zeta_pct;
  c.true_scale = scale;
  c.from_m = from_m;
  c.moves = {MoveCommand{0.0, target_m}};
  c.duration_s = duration_s;
  const RunResult r = run(c);
  EXPECT_TRUE(r.ok()) << r.error;
  Outcome o;
  if (!r.ok() || r.profiles.empty()) return o;
  std::vector<double> t, x;
  for (const Sample& s : r.samples) {
    t.push_back(s.t_s);
    x.push_back(s.x_m);
  }
  const host::StepMetrics m = host::step_metrics(t, x, 0.0, from_m, target_m);
  if (std::isfinite(m.settling_time_s)) o.settling_s = m.settling_time_s;
  o.overshoot_pct = std::isfinite(m.overshoot_pct) ? m.overshoot_pct : 0.0;
  o.stages = r.profiles.back().stages.size();
  return o;
}

// A true omega of (1 + e) x the model's with zeta as calibrated: mass x 1 / (1 + e)^2 and damping
// x 1 / (1 + e) (zeta = c / (2 sqrt(k m)) stays, the rest position too).
TrueScale omega_only(double e) { return {1.0 / ((1.0 + e) * (1.0 + e)), 1.0 / (1.0 + e), 1.0, 1.0}; }
// Through the mass alone, as ldm-sim robustness sweeps it: omega and zeta both (1 + e) x.
TrueScale through_mass(double e) { return {1.0 / ((1.0 + e) * (1.0 + e)), 1.0, 1.0, 1.0}; }

// Omega errors between the design samples (which sit at multiples of 2.5 % for +-10 %): the odd
// multiples of 0.5 % in (-10, 10), and the ends.
std::vector<double> off_sample_errors(double range_pct) {
  std::vector<double> e{-range_pct / 100.0, range_pct / 100.0};
  for (double pct = -range_pct + 0.5; pct < range_pct; pct += 1.0) e.push_back(pct / 100.0);
  return e;
}

TEST(RobustMoves, LightPlantTenPercentWithinTheBoundAndFarAheadOfTheShapers) {
  const host::PlantParams plant = light_plant();
  const double target = 5e-3;
  const std::vector<double> errors = off_sample_errors(10.0);

  // The robust move on every off-sample plant, two families of model error.
  double robust_worst = 0.0, robust_over = 0.0;
  std::size_t stages = 0;
  for (const double e : errors)
    for (const TrueScale& s : {omega_only(e), through_mass(e)}) {
      const Outcome o = run_move(plant, ProfileKind::robust, shaping::Kind::zvd, s, 0.0, target);
      robust_worst = std::max(robust_worst, o.settling_s);
      robust_over = std::max(robust_over, o.overshoot_pct);
      stages = std::max(stages, o.stages);
    }
  // The shapers a user would pick, on the same plants (through the mass, as the table).
  double best_shaper = std::numeric_limits<double>::infinity();
  for (const shaping::Kind k : {shaping::Kind::zv, shaping::Kind::zvd, shaping::Kind::ei}) {
    double worst = 0.0;
    for (const double e : errors)
      worst =
          std::max(worst, run_move(plant, ProfileKind::shaped, k, through_mass(e), 0.0, target).settling_s);
    figure(std::string("robust_moves_light_") + shaping::name(k) + "_worst_settling_10pct", worst * 1e3, "ms",
           "NONE");
    best_shaper = std::min(best_shaper, worst);
  }
  // The minimax bound on the sampled set of ldm-sim robustness (the plants at -10, -5, 0, 5, 10 %
  // through the mass; horizon 1200 ticks).
  robust::MinimaxProblem p;
  for (const double f : {-1.0, -0.5, 0.0, 0.5, 1.0}) {
    const double e = f * 0.1;
    p.plants.push_back({plant.natural_frequency_rad_s() * (1.0 + e), plant.damping_ratio() * (1.0 + e),
                        plant.gain_m_per_duty()});
  }
  p.duty_limit = host::default_duty_max();
  p.tick_s = 100e-6;
  p.target_m = target;
  p.horizon_ticks = 1200;
  const robust::MinimaxResult bound = robust::minimax_settling(p);
  ASSERT_TRUE(bound.feasible) << bound.error;

  figure("robust_moves_light_minimax_bound_10pct", bound.settle_s * 1e3, "ms", "NONE");
  figure("robust_moves_light_robust_worst_settling_10pct", robust_worst * 1e3, "ms",
         num(1.15 * bound.settle_s * 1e3));
  figure("robust_moves_light_robust_to_bound_10pct", robust_worst / bound.settle_s, "", "1.15");
  figure("robust_moves_light_robust_to_best_shaper_10pct", robust_worst / best_shaper, "", "0.75");
  figure("robust_moves_light_robust_worst_overshoot_10pct", robust_over, "%", "1");
  figure("robust_moves_light_robust_stages", static_cast<double>(stages), "stages",
         std::to_string(Profile::kCapacity));
  EXPECT_LE(robust_worst, 1.15 * bound.settle_s);
  EXPECT_LE(robust_worst, 0.75 * best_shaper);
  EXPECT_LE(robust_over, 1.0);
  EXPECT_LE(stages, Profile::kCapacity);
  EXPECT_GE(stages, 2u);
}

// With zeta +-30 % as well: every plant of that set (off the samples in both) in the band by the
// planner's design settling plus a tick's margin, never over by more than 1 %.
TEST(RobustMoves, ZetaUncertaintyAndAMoveDownFromAHeldStart) {
  const host::PlantParams plant = light_plant();
  robust::RobustRequest rq;
  rq.omega_rad_s = plant.natural_frequency_rad_s();
  rq.zeta = plant.damping_ratio();
  rq.gain_m_per_duty = plant.gain_m_per_duty();
  rq.omega_pct = 10.0;
  rq.zeta_pct = 30.0;
  rq.duty_limit = host::default_duty_max();
  rq.start_m = 3e-3;
  rq.target_m = -2e-3;
  const robust::RobustPlan plan = robust::plan_robust(rq);
  ASSERT_TRUE(plan.ok) << plan.error;
  EXPECT_EQ(plan.design.size(), 27u);
  double worst = 0.0, over = 0.0;
  for (const double e : {-0.095, -0.045, 0.005, 0.055, 0.0975})
    for (const double z : {0.72, 0.88, 1.12, 1.28}) {
      // omega (1 + e) x with zeta z x: mass 1 / (1 + e)^2, damping z / (1 + e).
      const TrueScale s{1.0 / ((1.0 + e) * (1.0 + e)), z / (1.0 + e), 1.0, 1.0};
      const Outcome o =
          run_move(plant, ProfileKind::robust, shaping::Kind::zvd, s, rq.start_m, rq.target_m, 10.0, 30.0);
      worst = std::max(worst, o.settling_s);
      over = std::max(over, o.overshoot_pct);
    }
  // The application starts the profile its lead (5 ticks at 100 us) after the command.
  const double allowed = plan.settle_s + 5e-4 + 1e-3;
  figure("robust_moves_light_zeta30_worst_settling", worst * 1e3, "ms", num(allowed * 1e3));
  figure("robust_moves_light_zeta30_worst_overshoot", over, "%", "1");
  EXPECT_LE(worst, allowed);
  EXPECT_LE(over, 1.0);
}

// The price of robustness on the default plant, and that it is the set's, not the planner's: the
// minimax bound on the firmware's model of it over the set's two extreme plants (omega -10 % and
// +10 %: a lower bound on the bound over any sample of the set that contains them, each plant
// only adds constraints) against the robust plan's design settling.
TEST(RobustMoves, ThePriceOfRobustnessOnTheDefaultPlant) {
  const host::PlantParams plant = host::default_plant();
  const Outcome opt =
      run_move(plant, ProfileKind::optimal, shaping::Kind::zvd, {}, 0.0, 10e-3, 10.0, 0.0, 0.5);
  const Outcome rob =
      run_move(plant, ProfileKind::robust, shaping::Kind::zvd, {}, 0.0, 10e-3, 10.0, 0.0, 0.5);
  figure("robust_moves_default_optimal_nominal_settling", opt.settling_s * 1e3, "ms", "NONE");
  figure("robust_moves_default_robust10_nominal_settling", rob.settling_s * 1e3, "ms", "NONE");
  figure("robust_moves_default_price_of_robustness", rob.settling_s / opt.settling_s, "", "NONE");
  EXPECT_TRUE(std::isfinite(opt.settling_s));
  EXPECT_TRUE(std::isfinite(rob.settling_s));
  EXPECT_LE(rob.overshoot_pct, 1.0);

  ModelSpec spec;
  ASSERT_EQ(model_spec_for(plant, 100e-6, spec), "");
  robust::RobustRequest rq;
  rq.omega_rad_s = spec.omega_urad_s * 1e-6;
  rq.zeta = spec.zeta_ppm * 1e-6;
  rq.gain_m_per_duty = spec.gain_nm_per_duty * 1e-9;
  rq.omega_pct = 10.0;
  rq.duty_limit = host::default_duty_max();
  rq.target_m = 10e-3;
  const robust::RobustPlan plan = robust::plan_robust(rq);
  ASSERT_TRUE(plan.ok) << plan.error;
  robust::MinimaxProblem p;
  for (const double f : {-1.0, 1.0})
    p.plants.push_back({rq.omega_rad_s * (1.0 + 0.1 * f), rq.zeta, rq.gain_m_per_duty});
  p.duty_limit = rq.duty_limit;
  p.target_m = rq.target_m;
  p.horizon_ticks = 1200;
  const robust::MinimaxResult bound = robust::minimax_settling(p);
  ASSERT_TRUE(bound.feasible) << bound.error;
  figure("robust_moves_default_minimax_bound_10pct", bound.settle_s * 1e3, "ms", "NONE");
  figure("robust_moves_default_robust10_design_to_bound", plan.settle_s / bound.settle_s, "", "1.15");
  EXPECT_LE(plan.settle_s, 1.15 * bound.settle_s);
}

TEST(RobustMoves, RefusalsAreBadInputAndPlanNothing) {
  const host::PlantParams plant = light_plant();
  robust::RobustRequest base;
  base.omega_rad_s = plant.natural_frequency_rad_s();
  base.zeta = plant.damping_ratio();
  base.gain_m_per_duty = plant.gain_m_per_duty();
  base.duty_limit = host::default_duty_max();
  base.target_m = 5e-3;
  struct Case {
    const char* name;
    robust::RobustRequest rq;
    const char* mentions;
  };
  std::vector<Case> cases;
  const auto with = [&](const char* name, auto change, const char* mentions) {
    robust::RobustRequest rq = base;
    change(rq);
    cases.push_back({name, rq, mentions});
  };
  with(
      "omega above 50", [](auto& r) { r.omega_pct = 50.01; }, "outside 0..50 %");
  with(
      "omega below 0", [](auto& r) { r.omega_pct = -0.5; }, "outside 0..50 %");
  with(
      "omega NaN", [](auto& r) { r.omega_pct = std::nan(""); }, "outside 0..50 %");
  with(
      "zeta above 50", [](auto& r) { r.zeta_pct = 51.0; }, "zeta uncertainty");
  with(
      "undamped", [](auto& r) { r.zeta = 0.0; }, "damping ratio is not positive");
  with(
      "beyond the limit", [](auto& r) { r.target_m = 6e-3; }, "beyond the duty limit");
  // One block and the hold cannot settle +-50 %: no profile of 2 stages does.
  with(
      "no such profile", [](auto& r) { r.omega_pct = 50.0, r.max_stages = 2; }, "no profile of 2 stages");
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const robust::RobustPlan p = robust::plan_robust(c.rq);
    EXPECT_FALSE(p.ok);
    EXPECT_TRUE(p.bad_input);
    EXPECT_TRUE(p.stages.empty());
    EXPECT_NE(p.error.find(c.mentions), std::string::npos) << p.error;
  }
  // The edges of the range are taken.
  for (const double pct : {0.0, 50.0}) {
    robust::RobustRequest rq = base;
    rq.omega_pct = pct;
    const robust::RobustPlan p = robust::plan_robust(rq);
    EXPECT_TRUE(p.ok) << pct << " %: " << p.error;
    figure("robust_moves_light_design_settling_" + num(pct) + "pct", p.settle_s * 1e3, "ms", "NONE");
  }
}

}  // namespace
}  // namespace ldm::sim
