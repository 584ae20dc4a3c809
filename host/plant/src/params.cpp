// PlantParams: the quantities derived from the physical parameters, and their validation.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "ldm/host/plant.hpp"

namespace ldm::host {
namespace {

// "%g" keeps messages short and prints -1 as "-1", inf as "inf", NaN as "nan".
std::string format_value(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", value);
  return text;
}

std::optional<std::string> require_positive(const char* name, double value, const char* unit) {
  if (std::isfinite(value) && value > 0.0) return std::nullopt;
  return std::string(name) + " must be > 0 " + unit + " (got " + format_value(value) + ")";
}

std::optional<std::string> require_non_negative(const char* name, double value, const char* unit) {
  if (std::isfinite(value) && value >= 0.0) return std::nullopt;
  return std::string(name) + " must be >= 0 " + unit + " (got " + format_value(value) + ")";
}

}  // namespace

double PlantParams::natural_frequency_rad_s() const { return std::sqrt(stiffness_n_per_m / mass_kg); }

bool PlantParams::linear_in_x() const {
  return cubic_stiffness_n_per_m3 == 0.0 && force_constant_falloff == 0.0;
}

namespace {
// 1 - a (x / x_ref)^2; exactly 1 without a falloff (x_ref may then be 0).
double falloff_factor(const PlantParams& p, double x_m) {
  if (p.force_constant_falloff == 0.0) return 1.0;
  const double r = x_m / p.force_constant_falloff_m;
  return 1.0 - p.force_constant_falloff * r * r;
}
}  // namespace

double PlantParams::force_constant_at(double x_m) const {
  return force_constant_falloff == 0.0 ? force_constant_n_per_a
                                       : force_constant_n_per_a * falloff_factor(*this, x_m);
}

double PlantParams::back_emf_at(double x_m) const {
  return force_constant_falloff == 0.0 ? back_emf_v_s_per_m : back_emf_v_s_per_m * falloff_factor(*this, x_m);
}

double PlantParams::spring_force_n(double x_m) const {
  if (cubic_stiffness_n_per_m3 == 0.0) return stiffness_n_per_m * x_m;
  return stiffness_n_per_m * x_m + cubic_stiffness_n_per_m3 * x_m * x_m * x_m;
}

std::optional<std::string> PlantParams::ideal_refusal() const {
  if (cubic_stiffness_n_per_m3 != 0.0)
    return "the cubic spring (" + format_value(cubic_stiffness_n_per_m3) +
           " N/m^3) needs the full model: the ideal model is linear in x";
  if (force_constant_falloff != 0.0)
    return "the falling force constant (falloff " + format_value(force_constant_falloff) +
           ") needs the full model: the ideal model is linear in x";
  return std::nullopt;
}

double PlantParams::damping_ratio() const {
  return damping_ns_per_m / (2.0 * std::sqrt(stiffness_n_per_m * mass_kg));
}

double PlantParams::gain_m_per_duty() const {
  return force_constant_n_per_a * supply_v / (resistance_ohm * stiffness_n_per_m);
}

PlantParams plant_from_dynamics(double omega_rad_s, double zeta, double gain_m_per_duty, double mass_kg,
                                double resistance_ohm, double supply_v) {
  PlantParams p;
  p.mass_kg = mass_kg;
  p.stiffness_n_per_m = mass_kg * omega_rad_s * omega_rad_s;
  p.damping_ns_per_m = 2.0 * zeta * omega_rad_s * mass_kg;
  p.resistance_ohm = resistance_ohm;
  p.supply_v = supply_v;
  // gain = Kf V / (R k), solved for Kf.
  p.force_constant_n_per_a = gain_m_per_duty * resistance_ohm * p.stiffness_n_per_m / supply_v;
  return p;
}

std::optional<std::string> PlantParams::validate() const {
  // Checked in the order of the struct's documentation: the parameters without which the
  // model has no meaning first, then those that may be zero, then the stroke.
  const std::optional<std::string> checks[] = {
      require_positive("mass", mass_kg, "kg"),
      require_positive("stiffness", stiffness_n_per_m, "N/m"),
      require_positive("resistance", resistance_ohm, "ohm"),
      require_positive("supply", supply_v, "V"),
      require_positive("force constant", force_constant_n_per_a, "N/A"),
      require_non_negative("damping", damping_ns_per_m, "N s/m"),
      require_non_negative("inductance", inductance_h, "H"),
      require_non_negative("back-EMF constant", back_emf_v_s_per_m, "V s/m"),
      require_non_negative("friction", friction_n, "N"),
  };
  for (const auto& message : checks) {
    if (message) return message;
  }
  if (!std::isfinite(stop_low_m)) return "stop_low must be finite (got " + format_value(stop_low_m) + ")";
  if (!std::isfinite(stop_high_m)) return "stop_high must be finite (got " + format_value(stop_high_m) + ")";
  if (!(stop_low_m < stop_high_m)) {
    return "stop_low must be < stop_high (got " + format_value(stop_low_m) +
           " m >= " + format_value(stop_high_m) + " m)";
  }
  if (auto message = require_non_negative("cubic stiffness", cubic_stiffness_n_per_m3, "N/m^3"))
    return message;
  if (!(std::isfinite(force_constant_falloff) && force_constant_falloff >= 0.0 &&
        force_constant_falloff < 1.0))
    return "force constant falloff must be in [0, 1) (got " + format_value(force_constant_falloff) + ")";
  if (force_constant_falloff > 0.0) {
    if (auto message = require_positive("force constant falloff distance", force_constant_falloff_m, "m"))
      return message;
    // Kf(x) > 0 over the stroke: a (x / x_ref)^2 < 1 at the farther stop.
    const double reach_m = std::max(std::fabs(stop_low_m), std::fabs(stop_high_m));
    if (!(falloff_factor(*this, reach_m) > 0.0))
      return "the force constant falls to 0 within the stroke (falloff " +
             format_value(force_constant_falloff) + " at " + format_value(force_constant_falloff_m) +
             " m reaches 1 before the stop at " + format_value(reach_m) +
             " m): narrow the stops or lower the falloff";
  }
  return std::nullopt;
}

}  // namespace ldm::host
