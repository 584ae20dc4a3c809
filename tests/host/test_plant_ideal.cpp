// Tests of PlantParams (derived quantities, validation, the default plant) and of the ideal
// plant against analytic step and free responses written out independently here.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "ldm/host/plant.hpp"

namespace ldm::host {
namespace {

constexpr double kTickS = 1e-4;
constexpr double kGainMPerDuty = 0.010 / 0.15;  // the paper: 15 % duty holds 10 mm

// A second-order plant with natural frequency w and damping ratio zeta (mass 10 g, 3.6 ohm,
// 12 V, gain 0.01/0.15 m per duty). Inductance, back-EMF and friction are left at 0.
PlantParams second_order(double w_rad_s, double zeta) {
  PlantParams p;
  p.mass_kg = 0.010;
  p.stiffness_n_per_m = p.mass_kg * w_rad_s * w_rad_s;
  p.damping_ns_per_m = 2.0 * zeta * w_rad_s * p.mass_kg;
  p.resistance_ohm = 3.6;
  p.supply_v = 12.0;
  p.force_constant_n_per_a = kGainMPerDuty * p.resistance_ohm * p.stiffness_n_per_m / p.supply_v;
  return p;
}

// The paper's eq 7: x = X [1 - e^{-at} cos(bt) - (a/b) e^{-at} sin(bt)], a = zeta w, b = wd.
double step_underdamped(double move_m, double w, double zeta, double t) {
  const double a = zeta * w;
  const double b = w * std::sqrt(1.0 - zeta * zeta);
  return move_m * (1.0 - std::exp(-a * t) * std::cos(b * t) - a / b * std::exp(-a * t) * std::sin(b * t));
}

double step_critical(double move_m, double w, double t) {
  return move_m * (1.0 - (1.0 + w * t) * std::exp(-w * t));
}

// Two real poles r1 (slow) and r2 (fast): x = X [1 + (r2 e^{r1 t} - r1 e^{r2 t}) / (r1 - r2)].
double step_overdamped(double move_m, double w, double zeta, double t) {
  const double root = std::sqrt(zeta * zeta - 1.0);
  const double r1 = -w * (zeta - root);
  const double r2 = -w * (zeta + root);
  return move_m * (1.0 + (r2 * std::exp(r1 * t) - r1 * std::exp(r2 * t)) / (r1 - r2));
}

// Runs the ideal plant from rest on 100 us ticks with one duty and returns the worst error
// against the formula, relative to the move.
double worst_step_error(double w, double zeta, double duty, double duration_s,
                        const std::function<double(double move_m, double t_s)>& expected) {
  const PlantParams p = second_order(w, zeta);
  auto plant = make_ideal_plant(p);
  plant->reset({});
  const double move_m = p.gain_m_per_duty() * duty;
  double worst = 0.0;
  const int ticks = static_cast<int>(std::lround(duration_s / kTickS));
  for (int n = 1; n <= ticks; ++n) {
    plant->advance(kTickS, duty);
    const double err = std::fabs(plant->state().x_m - expected(move_m, n * kTickS));
    worst = std::max(worst, err / std::fabs(move_m));
  }
  return worst;
}

// ---- PlantParams ----------------------------------------------------------------------

TEST(PlantParams, DerivedQuantities) {
  const PlantParams p = second_order(80.0, 0.35);
  EXPECT_NEAR(p.natural_frequency_rad_s(), 80.0, 1e-12);
  EXPECT_NEAR(p.damping_ratio(), 0.35, 1e-14);
  EXPECT_NEAR(p.gain_m_per_duty(), kGainMPerDuty, 1e-15);
}

TEST(PlantParams, DefaultPlantIsValidAndMatchesThePaperOperatingPoint) {
  const PlantParams p = default_plant();
  EXPECT_EQ(p.validate(), std::nullopt);
  EXPECT_GT(p.natural_frequency_rad_s(), 0.0);
  EXPECT_GT(p.damping_ratio(), 0.0);
  // 15 % duty draws 0.5 A and holds 10 mm.
  EXPECT_NEAR(0.15 * p.supply_v / p.resistance_ohm, 0.5, 1e-12);
  EXPECT_NEAR(0.15 * p.gain_m_per_duty(), 0.010, 1e-12);
  EXPECT_DOUBLE_EQ(p.back_emf_v_s_per_m, p.force_constant_n_per_a);
  EXPECT_LT(p.stop_low_m, 0.0);
  EXPECT_GT(p.stop_high_m, 0.010);  // the paper's 10 mm move fits inside the stroke
}

TEST(PlantParams, ValidateNamesTheFirstBadParameter) {
  struct Case {
    std::function<void(PlantParams&)> spoil;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](PlantParams& p) { p.mass_kg = -1.0; }, "mass must be > 0 kg (got -1)"},
      {[](PlantParams& p) { p.stiffness_n_per_m = 0.0; }, "stiffness must be > 0 N/m (got 0)"},
      {[](PlantParams& p) { p.resistance_ohm = -3.6; }, "resistance must be > 0 ohm (got -3.6)"},
      {[](PlantParams& p) { p.supply_v = 0.0; }, "supply must be > 0 V (got 0)"},
      {[](PlantParams& p) { p.force_constant_n_per_a = -0.5; }, "force constant must be > 0 N/A (got -0.5)"},
      {[](PlantParams& p) { p.damping_ns_per_m = -0.25; }, "damping must be >= 0 N s/m (got -0.25)"},
      {[](PlantParams& p) { p.inductance_h = -0.002; }, "inductance must be >= 0 H (got -0.002)"},
      {[](PlantParams& p) { p.back_emf_v_s_per_m = -1.0; }, "back-EMF constant must be >= 0 V s/m (got -1)"},
      {[](PlantParams& p) { p.friction_n = -0.5; }, "friction must be >= 0 N (got -0.5)"},
      {[](PlantParams& p) { p.stop_low_m = 0.03; }, "stop_low must be < stop_high (got 0.03 m >= 0.02 m)"},
      {[](PlantParams& p) { p.stop_high_m = p.stop_low_m; },
       "stop_low must be < stop_high (got -0.02 m >= -0.02 m)"},
      {[](PlantParams& p) { p.mass_kg = std::numeric_limits<double>::quiet_NaN(); },
       "mass must be > 0 kg (got nan)"},
      {[](PlantParams& p) { p.mass_kg = std::numeric_limits<double>::infinity(); },
       "mass must be > 0 kg (got inf)"},
      {[](PlantParams& p) { p.damping_ns_per_m = std::numeric_limits<double>::infinity(); },
       "damping must be >= 0 N s/m (got inf)"},
      {[](PlantParams& p) { p.stop_high_m = std::numeric_limits<double>::infinity(); },
       "stop_high must be finite (got inf)"},
      {[](PlantParams& p) { p.stop_low_m = -std::numeric_limits<double>::infinity(); },
       "stop_low must be finite (got -inf)"},
      // Two bad parameters: the first in documented order is named.
      {[](PlantParams& p) {
         p.friction_n = -1.0;
         p.stiffness_n_per_m = -1.0;
       },
       "stiffness must be > 0 N/m (got -1)"},
  };
  for (const auto& c : cases) {
    PlantParams p = default_plant();
    c.spoil(p);
    const auto message = p.validate();
    ASSERT_TRUE(message.has_value()) << c.message;
    EXPECT_EQ(*message, c.message);
  }
  // A default-constructed PlantParams is not a plant.
  EXPECT_EQ(PlantParams{}.validate(), "mass must be > 0 kg (got 0)");
}

TEST(PlantParams, ZeroIsAllowedWhereDocumented) {
  PlantParams p = default_plant();
  p.damping_ns_per_m = 0.0;
  p.inductance_h = 0.0;
  p.back_emf_v_s_per_m = 0.0;
  p.friction_n = 0.0;
  EXPECT_EQ(p.validate(), std::nullopt);
}

TEST(PlantFactories, RejectInvalidParameters) {
  PlantParams p = default_plant();
  p.resistance_ohm = 0.0;
  EXPECT_THROW(make_ideal_plant(p), std::invalid_argument);
  EXPECT_THROW(make_full_plant(p, {}), std::invalid_argument);
}

// ---- Ideal plant: exact step responses ------------------------------------------------

TEST(IdealPlant, UnderdampedStepMatchesPaperEquation7) {
  for (const double zeta : {0.05, 0.3, 0.7, 0.95}) {
    const double w = 50.0;
    const double worst = worst_step_error(
        w, zeta, 0.15, 0.5, [&](double move_m, double t) { return step_underdamped(move_m, w, zeta, t); });
    EXPECT_LT(worst, 1e-9) << "zeta " << zeta;
  }
}

TEST(IdealPlant, UndampedStepIsOneMinusCosine) {
  const double w = 50.0;
  const double worst = worst_step_error(
      w, 0.0, 0.15, 0.5, [&](double move_m, double t) { return move_m * (1.0 - std::cos(w * t)); });
  EXPECT_LT(worst, 1e-9);
}

TEST(IdealPlant, CriticallyDampedStep) {
  const double w = 50.0;
  const double worst = worst_step_error(w, 1.0, -0.2, 0.5,
                                        [&](double move_m, double t) { return step_critical(move_m, w, t); });
  EXPECT_LT(worst, 1e-9);
}

TEST(IdealPlant, OverdampedStepIsTwoExponentials) {
  for (const double zeta : {1.05, 1.5, 2.0}) {
    const double w = 50.0;
    const double worst = worst_step_error(
        w, zeta, 0.15, 0.5, [&](double move_m, double t) { return step_overdamped(move_m, w, zeta, t); });
    EXPECT_LT(worst, 1e-9) << "zeta " << zeta;
  }
}

TEST(IdealPlant, FreeResponseFromAMovingState) {
  // x'' + 2 a x' + w^2 x = 0 from (x0, v0): x = e^{-at} (x0 cos bt + (v0 + a x0)/b sin bt).
  const double w = 50.0;
  const double zeta = 0.2;
  const double a = zeta * w;
  const double b = w * std::sqrt(1.0 - zeta * zeta);
  const double x0_m = 0.004;
  const double v0_mps = -0.3;
  auto plant = make_ideal_plant(second_order(w, zeta));
  plant->reset({x0_m, v0_mps, 0.0});
  for (int n = 1; n <= 2000; ++n) {
    plant->advance(kTickS, 0.0);
    const double t = n * kTickS;
    const double decay = std::exp(-a * t);
    const double x = decay * (x0_m * std::cos(b * t) + (v0_mps + a * x0_m) / b * std::sin(b * t));
    const double v = decay * (v0_mps * std::cos(b * t) - (a * v0_mps + w * w * x0_m) / b * std::sin(b * t));
    ASSERT_NEAR(plant->state().x_m, x, 1e-12) << "t " << t;
    ASSERT_NEAR(plant->state().v_mps, v, 1e-10) << "t " << t;
  }
}

TEST(IdealPlant, DualStageIsASumOfShiftedSteps) {
  // The paper's eq 9: duty u1 until t1, then u2: x = G u1 g(t) + G (u2 - u1) g(t - t1).
  const double w = 50.0;
  const double zeta = 0.4;
  const double u1 = 0.4;
  const double u2 = 0.15;
  const int t1_ticks = 173;
  const PlantParams p = second_order(w, zeta);
  auto plant = make_ideal_plant(p);
  plant->reset({});
  const double gain = p.gain_m_per_duty();
  for (int n = 1; n <= 3000; ++n) {
    plant->advance(kTickS, n <= t1_ticks ? u1 : u2);
    const double t = n * kTickS;
    double x = step_underdamped(gain * u1, w, zeta, t);
    if (n > t1_ticks) x += step_underdamped(gain * (u2 - u1), w, zeta, t - t1_ticks * kTickS);
    ASSERT_NEAR(plant->state().x_m, x, 1e-9 * gain * u2) << "tick " << n;
  }
}

// ---- Ideal plant: exactness properties ------------------------------------------------

TEST(IdealPlant, ResultDoesNotDependOnHowTimeIsSplit) {
  for (const double zeta : {0.0, 0.3, 1.0, 1.7}) {
    const PlantParams p = second_order(50.0, zeta);
    const PlantState start{0.002, 0.1, 0.0};
    auto once = make_ideal_plant(p);
    auto ticks = make_ideal_plant(p);
    auto uneven = make_ideal_plant(p);
    once->reset(start);
    ticks->reset(start);
    uneven->reset(start);
    once->advance(0.01, 0.3);
    for (int n = 0; n < 100; ++n) ticks->advance(1e-4, 0.3);
    for (const double dt : {0.003, 0.0005, 0.0001, 0.004, 0.0024}) uneven->advance(dt, 0.3);
    const double move_m = 0.3 * p.gain_m_per_duty();
    EXPECT_NEAR(ticks->state().x_m, once->state().x_m, 1e-12 * move_m) << "zeta " << zeta;
    EXPECT_NEAR(uneven->state().x_m, once->state().x_m, 1e-12 * move_m) << "zeta " << zeta;
    EXPECT_NEAR(ticks->state().v_mps, once->state().v_mps, 1e-11 * move_m * 50.0) << "zeta " << zeta;
    EXPECT_NEAR(uneven->state().v_mps, once->state().v_mps, 1e-11 * move_m * 50.0) << "zeta " << zeta;
  }
}

TEST(IdealPlant, ContinuousThroughCriticalDamping) {
  // Within 1e-10 (and 1e-9, 1e-14) of zeta = 1 the response must stay next to the critical one:
  // a formulation dividing by wd or mu would lose all accuracy here.
  const double w = 50.0;
  for (const double offset : {1e-9, 1e-10, 1e-14}) {
    for (const double zeta : {1.0 - offset, 1.0 + offset}) {
      const double worst = worst_step_error(
          w, zeta, 0.15, 0.3, [&](double move_m, double t) { return step_critical(move_m, w, t); });
      // The true difference is about offset * X; allow rounding on top.
      EXPECT_LT(worst, std::max(2.0 * offset, 1e-12)) << "zeta " << zeta;
    }
  }
}

TEST(IdealPlant, ExactOnBothSidesOfTheSeriesSwitchover) {
  // Near critical damping the matrix exponential switches from a power series to cosh/sinh
  // (or cos/sin) once |beta^2| t^2 exceeds 1; with w = 1 and zeta = 1 +- 0.01 that happens
  // near t = 7 s, where the free response is still well above rounding.
  const double w = 1.0;
  for (const double zeta : {0.99, 1.01}) {
    for (const double t : {6.5, 6.9, 7.0, 7.05, 7.1, 7.2, 8.0}) {
      auto plant = make_ideal_plant(second_order(w, zeta));
      plant->reset({1.0, 0.0, 0.0});
      plant->advance(t, 0.0);
      double expected = 0.0;
      if (zeta < 1.0) {
        const double a = zeta * w;
        const double b = w * std::sqrt(1.0 - zeta * zeta);
        expected = std::exp(-a * t) * (std::cos(b * t) + a / b * std::sin(b * t));
      } else {
        expected = 1.0 - step_overdamped(1.0, w, zeta, t);  // release from 1 is 1 - step
      }
      EXPECT_NEAR(plant->state().x_m, expected, 1e-13) << "zeta " << zeta << " t " << t;
    }
  }
}

TEST(IdealPlant, LongStepsStayFinite) {
  // One step much longer than any time constant must land on rest, not overflow.
  for (const double zeta : {0.0, 0.5, 1.0, 2.0}) {
    const PlantParams p = second_order(50.0, zeta);
    auto plant = make_ideal_plant(p);
    plant->reset({0.01, 1.0, 0.0});
    plant->advance(1000.0, 0.1);
    EXPECT_TRUE(std::isfinite(plant->state().x_m));
    if (zeta > 0.0) {
      EXPECT_NEAR(plant->state().x_m, 0.1 * p.gain_m_per_duty(), 1e-15);
    }
  }
}

TEST(IdealPlant, SettlesAtGainTimesDutyWithInstantCurrent) {
  const PlantParams p = second_order(50.0, 0.7);
  auto plant = make_ideal_plant(p);
  plant->reset({});
  for (int n = 0; n < 20000; ++n) plant->advance(kTickS, 0.15);
  EXPECT_NEAR(plant->state().x_m, 0.010, 1e-12);
  EXPECT_NEAR(plant->state().v_mps, 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(plant->state().current_a, 0.15 * 12.0 / 3.6);
  EXPECT_NEAR(plant->time_s(), 2.0, 1e-9);
  plant->advance(kTickS, -0.3);
  EXPECT_DOUBLE_EQ(plant->state().current_a, -0.3 * 12.0 / 3.6);  // no inductance: at once
}

TEST(IdealPlant, ResetRestartsTimeAndState) {
  auto plant = make_ideal_plant(second_order(50.0, 0.7));
  plant->reset({});
  for (int n = 0; n < 100; ++n) plant->advance(kTickS, 0.5);
  plant->reset({0.001, -0.02, 0.25});
  EXPECT_EQ(plant->time_s(), 0.0);
  EXPECT_EQ(plant->state().x_m, 0.001);
  EXPECT_EQ(plant->state().v_mps, -0.02);
  EXPECT_EQ(plant->state().current_a, 0.25);
}

TEST(IdealPlant, IgnoresTheEndStopsByDesign) {
  // The ideal model is the paper's linear one: full duty goes to gain, past the stops.
  const PlantParams p = default_plant();
  auto plant = make_ideal_plant(p);
  plant->reset({});
  plant->advance(5.0, 1.0);
  EXPECT_GT(plant->state().x_m, p.stop_high_m);
  EXPECT_NEAR(plant->state().x_m, p.gain_m_per_duty(), 1e-12);
}

TEST(IdealPlant, RejectsBadSteps) {
  auto plant = make_ideal_plant(default_plant());
  plant->reset({});
  EXPECT_THROW(plant->advance(-1e-4, 0.0), std::invalid_argument);
  EXPECT_THROW(plant->advance(std::numeric_limits<double>::quiet_NaN(), 0.0), std::invalid_argument);
  EXPECT_THROW(plant->advance(1e-4, 1.0001), std::invalid_argument);
  EXPECT_THROW(plant->advance(1e-4, std::numeric_limits<double>::quiet_NaN()), std::invalid_argument);
  plant->advance(0.0, 0.5);  // a zero step changes nothing
  EXPECT_EQ(plant->state().x_m, 0.0);
  EXPECT_EQ(plant->time_s(), 0.0);
}

}  // namespace
}  // namespace ldm::host
