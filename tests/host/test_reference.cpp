// Tests of the bang-bang reference solver and the paper's closed form, judged by the undamped
// closed form in FIELD.md, by simulation with the ideal plant, and by a separating-hyperplane
// proof that no control at all reaches the target 0.1 % sooner.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "ldm/host/plant.hpp"
#include "ldm/host/reference.hpp"

namespace ldm::host {
namespace {

constexpr double kGain = 0.010 / 0.15;  // m per unit duty, as the default plant
constexpr double kDutyMax = 0.9;

PlantParams plant_for(const ModelParams& m) {
  PlantParams p = plant_from_dynamics(m.omega_rad_s, m.zeta, m.gain_m_per_duty);
  p.stop_low_m = -10.0;  // the ideal plant ignores stops; keep them out of the way anyway
  p.stop_high_m = 10.0;
  return p;
}

// A start state and target in units of the reach U = gain * duty_max (velocities in U omega).
struct Move {
  double x0_u, v0_u, target_u;
};

// Rest-to-rest moves both ways, moving starts that push on, moves that must first turn round
// (starting away from the target) and moves that must brake first (heading past the target).
const std::vector<Move>& moves() {
  static const std::vector<Move> m{
      {0.0, 0.0, 0.3},    {0.0, 0.0, 0.95},  {0.0, 0.0, -0.5},   {0.5, 0.0, -0.6},
      {-0.9, 0.0, 0.9},   {0.2, 0.5, 0.6},   {0.1, -0.6, 0.5},   {0.7, 0.8, 0.3},
      {-0.2, -0.5, -0.6}, {-0.3, 0.4, -0.7}, {0.3, 0.0, 0.3001},
  };
  return m;
}

const double kZetas[] = {0.0, 0.3, 0.7, 1.0, 1.2, 1.5};
const double kOmegas[] = {5.0, 50.0, 500.0};

std::string describe(const ModelParams& m, const Move& mv) {
  return "zeta " + std::to_string(m.zeta) + " omega " + std::to_string(m.omega_rad_s) + " from (" +
         std::to_string(mv.x0_u) + " U, " + std::to_string(mv.v0_u) + " U w) to " +
         std::to_string(mv.target_u) + " U";
}

TEST(BangBang, UndampedMatchesFieldClosedForm) {
  // From rest at 0 (the duty-0 rest position): Xs = xf (xf + 2U) / (4U), cos(w t1) = 1 - Xs/U,
  // cos(w t2) = (Xs + U) / (xf + U).
  for (const double w : kOmegas) {
    const ModelParams model{w, 0.0, kGain};
    const double u = kGain * kDutyMax;
    for (const double frac : {0.1, 0.3, 0.6, 0.9, 0.99}) {
      for (const double sign : {1.0, -1.0}) {
        const double xf = sign * frac * u;
        const double axf = std::abs(xf);
        const double xs = axf * (axf + 2.0 * u) / (4.0 * u);
        const double t1 = std::acos(1.0 - xs / u) / w;
        const double t2 = std::acos((xs + u) / (axf + u)) / w;
        const BangBangResult r = solve_bang_bang(model, kDutyMax, 0.0, 0.0, xf);
        ASSERT_TRUE(r.solution) << r.error;
        EXPECT_EQ(r.solution->first_sign, sign > 0 ? 1 : -1);
        EXPECT_NEAR(r.solution->t1_s, t1, 1e-12) << "w " << w << " xf " << xf;
        EXPECT_NEAR(r.solution->t2_s, t2, 1e-12) << "w " << w << " xf " << xf;
        EXPECT_NEAR(r.solution->hold_duty, xf / kGain, 1e-15);
      }
    }
  }
}

// State after applying the solution to the ideal plant from the start state.
PlantState simulate(const ModelParams& model, const BangBang& bb, double x0_m, double v0_mps) {
  const auto plant = make_ideal_plant(plant_for(model));
  plant->reset({x0_m, v0_mps, 0.0});
  plant->advance(bb.t1_s, bb.first_sign * kDutyMax);
  plant->advance(bb.t2_s, -bb.first_sign * kDutyMax);
  return plant->state();
}

// Largest margin (in reach units) by which the target lies outside the set reachable at time
// T_s with |u| <= duty_max: a positive value proves that no control reaches it in T_s.
// The reachable set is z_free(T) + integral Phi(s) B u(T - s) ds, whose support function in a
// direction l is l.z_free + Dmax integral |l.Phi(s) B| ds; Phi(s) B is the derivative of the unit
// step response, which the ideal plant gives exactly.
double unreachability_margin(const ModelParams& model, double x0_m, double v0_mps, double target_m,
                             double horizon_s) {
  const double w = model.omega_rad_s;
  const double u = kGain * kDutyMax;
  constexpr int kIntervals = 4000;
  const double h_s = horizon_s / kIntervals;
  const auto plant = make_ideal_plant(plant_for(model));
  plant->reset({x0_m, v0_mps, 0.0});
  plant->advance(horizon_s, 0.0);
  const PlantState free_end = plant->state();
  // Impulse response (Phi(s) B) in scaled units, sampled on the quadrature grid.
  std::vector<double> imp_x(kIntervals + 1);
  std::vector<double> imp_v(kIntervals + 1);
  plant->reset({});
  for (std::size_t k = 0; k <= kIntervals; ++k) {
    const PlantState s = plant->state();
    imp_x[k] = s.v_mps / u;
    imp_v[k] = (w * w * (kGain - s.x_m) - 2.0 * model.zeta * w * s.v_mps) / (u * w);
    plant->advance(h_s, 1.0);
  }
  const double free_x = free_end.x_m / u;
  const double free_v = free_end.v_mps / (u * w);
  const double target = target_m / u;
  auto margin = [&](double theta) {
    const double lx = std::cos(theta);
    const double lv = std::sin(theta);
    double integral = 0.0;
    for (std::size_t k = 0; k <= kIntervals; ++k) {
      const double f = std::abs(lx * imp_x[k] + lv * imp_v[k]);
      integral += (k == 0 || k == kIntervals) ? 0.5 * f : f;
    }
    integral *= h_s * kDutyMax;
    return lx * target - (lx * free_x + lv * free_v) - integral;
  };
  // Coarse scan of directions, then golden-section refinement around the best.
  constexpr int kDirections = 180;
  const double step = 2.0 * std::numbers::pi / kDirections;
  double best_theta = 0.0;
  double best = -1e300;
  for (int i = 0; i < kDirections; ++i) {
    const double m = margin(i * step);
    if (m > best) {
      best = m;
      best_theta = i * step;
    }
  }
  double lo = best_theta - step;
  double hi = best_theta + step;
  const double g = (std::sqrt(5.0) - 1.0) / 2.0;
  double a = hi - g * (hi - lo);
  double b = lo + g * (hi - lo);
  double fa = margin(a);
  double fb = margin(b);
  for (int i = 0; i < 50; ++i) {
    if (fa > fb) {
      hi = b;
      b = a;
      fb = fa;
      a = hi - g * (hi - lo);
      fa = margin(a);
    } else {
      lo = a;
      a = b;
      fa = fb;
      b = lo + g * (hi - lo);
      fb = margin(b);
    }
  }
  return std::max({best, fa, fb});
}

TEST(BangBang, SweepLandsAtRestOnTarget) {
  for (const double zeta : kZetas) {
    for (const double w : kOmegas) {
      const ModelParams model{w, zeta, kGain};
      const double u = kGain * kDutyMax;
      for (const Move& mv : moves()) {
        const double x0 = mv.x0_u * u;
        const double v0 = mv.v0_u * u * w;
        const double xf = mv.target_u * u;
        const BangBangResult r = solve_bang_bang(model, kDutyMax, x0, v0, xf);
        ASSERT_TRUE(r.solution) << describe(model, mv) << ": " << r.error;
        const BangBang& bb = *r.solution;
        EXPECT_GE(bb.t1_s, 0.0);
        EXPECT_GE(bb.t2_s, 0.0);
        const PlantState end = simulate(model, bb, x0, v0);
        EXPECT_NEAR(end.x_m, xf, 1e-12 * u) << describe(model, mv);
        EXPECT_NEAR(end.v_mps / w, 0.0, 1e-12 * u) << describe(model, mv);
      }
    }
  }
}

TEST(BangBang, NoControlArrivesSooner) {
  // The solution is time-optimal: at 99.9 % of its duration the target is provably outside the
  // reachable set, while at the full duration it is on its boundary (margin ~ 0).
  for (const double zeta : kZetas) {
    for (const double w : kOmegas) {
      const ModelParams model{w, zeta, kGain};
      const double u = kGain * kDutyMax;
      for (const std::size_t i : {1u, 3u, 6u, 7u}) {
        const Move& mv = moves()[i];
        const double x0 = mv.x0_u * u;
        const double v0 = mv.v0_u * u * w;
        const double xf = mv.target_u * u;
        const BangBangResult r = solve_bang_bang(model, kDutyMax, x0, v0, xf);
        ASSERT_TRUE(r.solution) << describe(model, mv) << ": " << r.error;
        const double total_s = r.solution->total_s();
        const double at_optimum = unreachability_margin(model, x0, v0, xf, total_s);
        const double sooner = unreachability_margin(model, x0, v0, xf, 0.999 * total_s);
        EXPECT_LT(std::abs(at_optimum), 1e-5) << describe(model, mv);
        EXPECT_GT(sooner, 10.0 * std::abs(at_optimum) + 1e-6) << describe(model, mv);
      }
    }
  }
}

TEST(BangBang, SignAndTurnAround) {
  const ModelParams model{50.0, 0.3, kGain};
  const double u = kGain * kDutyMax;
  // Heading up fast from 0.7 U to 0.3 U: braking at once would stop beyond, so push down first.
  const auto brake_first = solve_bang_bang(model, kDutyMax, 0.7 * u, 0.8 * u * 50.0, 0.3 * u);
  ASSERT_TRUE(brake_first.solution);
  EXPECT_EQ(brake_first.solution->first_sign, -1);
  // Heading away (down) from a target above: push up, turning round during the first arc.
  const auto turn = solve_bang_bang(model, kDutyMax, 0.1 * u, -0.6 * u * 50.0, 0.5 * u);
  ASSERT_TRUE(turn.solution);
  EXPECT_EQ(turn.solution->first_sign, 1);
  // Heading up slowly towards a target above: keep pushing.
  const auto push = solve_bang_bang(model, kDutyMax, 0.2 * u, 0.5 * u * 50.0, 0.6 * u);
  ASSERT_TRUE(push.solution);
  EXPECT_EQ(push.solution->first_sign, 1);
}

TEST(BangBang, ContinuousThroughCriticalDamping) {
  // The closed forms switch from trigonometric to series to hyperbolic around zeta = 1; the
  // switch times must vary smoothly (slope O(1 / omega) per unit zeta) across that seam.
  for (const double w : kOmegas) {
    const double u = kGain * kDutyMax;
    const auto at = [&](double zeta) {
      const auto r = solve_bang_bang({w, zeta, kGain}, kDutyMax, 0.1 * u, 0.2 * u * w, 0.7 * u);
      EXPECT_TRUE(r.solution) << r.error;
      return r.solution.value_or(BangBang{});
    };
    const BangBang c = at(1.0);
    for (const double dz : {1e-12, 1e-9, 1e-6}) {
      for (const double zeta : {1.0 - dz, 1.0 + dz}) {
        const BangBang n = at(zeta);
        EXPECT_NEAR(n.t1_s, c.t1_s, 10.0 * dz / w + 1e-13) << "zeta " << zeta;
        EXPECT_NEAR(n.t2_s, c.t2_s, 10.0 * dz / w + 1e-13) << "zeta " << zeta;
      }
    }
  }
}

TEST(BangBang, LandsAtRestEitherSideOfTheSeriesSeam) {
  // The solver leaves its power series for trigonometric or hyperbolic forms where
  // |omega^2 (1 - zeta^2) t^2| = 1e-3, i.e. for |zeta - 1| of order 1e-4 .. 1e-2 here; the
  // plant has its own seam elsewhere, so landing exactly on both sides checks both.
  for (const double zeta : {0.99, 0.999, 0.9999, 0.99999, 1.00001, 1.0001, 1.001, 1.01}) {
    for (const double w : kOmegas) {
      const ModelParams model{w, zeta, kGain};
      const double u = kGain * kDutyMax;
      for (const Move& mv : moves()) {
        const double x0 = mv.x0_u * u;
        const double v0 = mv.v0_u * u * w;
        const double xf = mv.target_u * u;
        const BangBangResult r = solve_bang_bang(model, kDutyMax, x0, v0, xf);
        ASSERT_TRUE(r.solution) << describe(model, mv) << ": " << r.error;
        const PlantState end = simulate(model, *r.solution, x0, v0);
        EXPECT_NEAR(end.x_m, xf, 1e-12 * u) << describe(model, mv);
        EXPECT_NEAR(end.v_mps / w, 0.0, 1e-12 * u) << describe(model, mv);
      }
    }
  }
}

TEST(BangBang, AlreadyThereNeedsNoMove) {
  const auto r = solve_bang_bang({50.0, 0.7, kGain}, kDutyMax, 0.004, 0.0, 0.004);
  ASSERT_TRUE(r.solution);
  EXPECT_DOUBLE_EQ(r.solution->total_s(), 0.0);
  EXPECT_DOUBLE_EQ(r.solution->hold_duty, 0.004 / kGain);
}

TEST(BangBang, RejectsUnholdableTargetsAndBadModels) {
  const ModelParams model{50.0, 0.7, kGain};
  const double u = kGain * kDutyMax;
  EXPECT_FALSE(solve_bang_bang(model, kDutyMax, 0.0, 0.0, u).solution);  // not strictly inside
  EXPECT_FALSE(solve_bang_bang(model, kDutyMax, 0.0, 0.0, -1.2 * u).solution);
  EXPECT_FALSE(solve_bang_bang({0.0, 0.7, kGain}, kDutyMax, 0.0, 0.0, 0.001).solution);
  EXPECT_FALSE(solve_bang_bang({50.0, -0.1, kGain}, kDutyMax, 0.0, 0.0, 0.001).solution);
  EXPECT_FALSE(solve_bang_bang({50.0, 0.7, 0.0}, kDutyMax, 0.0, 0.0, 0.001).solution);
  EXPECT_FALSE(solve_bang_bang(model, 0.0, 0.0, 0.0, 0.0).solution);
  const auto r = solve_bang_bang(model, kDutyMax, 0.0, 0.0, 1.5 * u);
  EXPECT_FALSE(r.error.empty());
}

TEST(BangBang, TooMuchEnergyForOneSwitchIsAnError) {
  // Undamped and swinging far beyond the reach: one switch cannot bring it to rest.
  const ModelParams model{50.0, 0.0, kGain};
  const double u = kGain * kDutyMax;
  const auto r = solve_bang_bang(model, kDutyMax, 0.0, 6.0 * u * 50.0, 0.2 * u);
  EXPECT_FALSE(r.solution);
  EXPECT_FALSE(r.error.empty());
}

// The paper's four profiles (and one with steps between ticks) simulated on the ideal plant.
TEST(StagedResponse, MatchesIdealPlant) {
  const double high = 0.56;
  const std::vector<std::vector<DutyStep>> profiles{
      {{0.0, 0.15}},
      {{0.0, high}, {0.020, 0.15}},
      {{0.0, high}, {0.020, -high}, {0.028, 0.15}},
      {{0.0, high}, {0.020, -high}, {0.028, high}, {0.030, 0.15}},
      {{0.0, 0.3}, {0.01234, -0.7}, {0.01711, 0.05}},
  };
  for (const double zeta : {0.0, 0.3, 0.78, 0.95}) {
    for (const double w : {20.0, 43.0, 300.0}) {
      const ModelParams model{w, zeta, kGain};
      for (const auto& steps : profiles) {
        const auto plant = make_ideal_plant(plant_for(model));
        plant->reset({});
        double t_s = 0.0;
        std::size_t next = 1;
        double duty = steps[0].duty;
        for (int k = 1; k <= 2500; ++k) {
          const double tick_end_s = k * 1e-4;
          // Split the tick at any step inside it, so the plant sees the exact input.
          while (next < steps.size() && steps[next].start_s < tick_end_s) {
            plant->advance(steps[next].start_s - t_s, duty);
            t_s = steps[next].start_s;
            duty = steps[next].duty;
            ++next;
          }
          plant->advance(tick_end_s - t_s, duty);
          t_s = tick_end_s;
          ASSERT_NEAR(staged_response_m(model, steps, t_s), plant->state().x_m, 1e-12)
              << "zeta " << zeta << " w " << w << " t " << t_s;
        }
      }
    }
  }
}

TEST(StagedResponse, SingleStageIsThePapersEquation7) {
  // x(t) = F/k [1 - e^{-at} cos bt - (a/b) e^{-at} sin bt] with F/k = gain * duty.
  const ModelParams model{42.0, 0.5, kGain};
  const std::vector<DutyStep> steps{{0.0, 0.15}};
  const double a = 21.0;
  const double b = 42.0 * std::sqrt(0.75);
  for (const double t : {0.0, 0.01, 0.05, 0.2}) {
    const double expected =
        kGain * 0.15 *
        (1.0 - std::exp(-a * t) * std::cos(b * t) - a / b * std::exp(-a * t) * std::sin(b * t));
    EXPECT_NEAR(staged_response_m(model, steps, t), expected, 1e-15);
  }
  EXPECT_DOUBLE_EQ(staged_response_m(model, steps, -0.01), 0.0);
}

TEST(StagedResponse, NotDefinedFromCriticalDampingOn) {
  const std::vector<DutyStep> steps{{0.0, 0.15}};
  EXPECT_TRUE(std::isnan(staged_response_m({42.0, 1.0, kGain}, steps, 0.01)));
  EXPECT_TRUE(std::isnan(staged_response_m({42.0, 1.3, kGain}, steps, 0.01)));
}

}  // namespace
}  // namespace ldm::host
