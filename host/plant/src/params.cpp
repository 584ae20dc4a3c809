// PlantParams: the quantities derived from the physical parameters, and their validation.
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
  return std::nullopt;
}

}  // namespace ldm::host
