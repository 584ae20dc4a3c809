// The documented default plant. Only the named numbers below are meant to change when the
// fit to the paper's Table 1 (host/analysis) is updated; k, c and Kf follow from them.
#include "ldm/host/plant.hpp"

namespace ldm::host {
namespace {

constexpr double kMassKg = 0.010;
// Fitted to Table 1 by ldm::host::fit_table1() (tests/host/test_fit.cpp checks they agree).
constexpr double kNaturalFrequencyRadS = 41.26575965;
constexpr double kDampingRatio = 0.7897546646;
constexpr double kDutyHigh = 0.5796697557;  // the first-stage duty of the same fit
constexpr double kResistanceOhm = 3.6;
constexpr double kSupplyV = 12.0;
constexpr double kInductanceH = 2e-3;
constexpr double kFrictionN = 0.002;
constexpr double kStopLowM = -0.020;
constexpr double kStopHighM = 0.020;
// The paper: 15 % duty (0.5 A at 12 V / 3.6 ohm) holds the coil at 10 mm.
constexpr double kGainMPerDuty = 0.010 / 0.15;

}  // namespace

PlantParams default_plant() {
  PlantParams p = plant_from_dynamics(kNaturalFrequencyRadS, kDampingRatio, kGainMPerDuty, kMassKg,
                                      kResistanceOhm, kSupplyV);
  p.inductance_h = kInductanceH;
  // In SI units the back-EMF constant (V s/m) equals the force constant (N/A) of the same coil.
  p.back_emf_v_s_per_m = p.force_constant_n_per_a;
  p.friction_n = kFrictionN;
  p.stop_low_m = kStopLowM;
  p.stop_high_m = kStopHighM;
  return p;
}

double default_duty_max() { return kDutyHigh; }

PlantParams light_plant() {
  PlantParams p = default_plant();
  p.mass_kg = 0.01;
  p.stiffness_n_per_m = 100.0;
  p.damping_ns_per_m = 0.1;
  p.force_constant_n_per_a = 0.3;
  p.resistance_ohm = 3.6;
  p.supply_v = 12.0;
  p.inductance_h = 0.0;
  p.back_emf_v_s_per_m = 0.0;
  p.friction_n = 0.0;
  return p;
}

}  // namespace ldm::host
