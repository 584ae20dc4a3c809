// The plant file of an identification: host/identify's fit as a plant and an [identified] table.
#include "identified_plant.hpp"

#include <algorithm>

namespace ldm::sim::cli {

host::PlantParams identified_plant(const identify::Fit& fit, const identify::Recording& recording) {
  const host::PlantParams def = host::default_plant();
  host::PlantParams plant =
      host::plant_from_dynamics(fit.omega_rad_s.value, fit.zeta.value, fit.gain_m_per_duty.value, def.mass_kg,
                                def.resistance_ohm, def.supply_v);
  plant.stop_low_m = def.stop_low_m;
  plant.stop_high_m = def.stop_high_m;
  if (!recording.x_m.empty()) {
    const auto [lo, hi] = std::minmax_element(recording.x_m.begin(), recording.x_m.end());
    plant.stop_low_m = std::min(def.stop_low_m, *lo - fit.offset_m.value);
    plant.stop_high_m = std::max(def.stop_high_m, *hi - fit.offset_m.value);
  }
  return plant;
}

IdentifiedModel identified_table(const identify::Fit& fit, const std::string& source_csv,
                                 double dead_band_m) {
  IdentifiedModel id;
  id.source_csv = source_csv;
  id.method = "output-error least squares on the exact ZOH model (ldm-sim identify)";
  id.omega_rad_s = fit.omega_rad_s.value;
  id.omega_rad_s_stderr = fit.omega_rad_s.std_error;
  id.zeta = fit.zeta.value;
  id.zeta_stderr = fit.zeta.std_error;
  id.gain_m_per_duty = fit.gain_m_per_duty.value;
  id.gain_m_per_duty_stderr = fit.gain_m_per_duty.std_error;
  id.offset_m = fit.offset_m.value;
  id.offset_m_stderr = fit.offset_m.std_error;
  id.dead_band_m = dead_band_m;
  id.omega_rad_s_systematic = fit.omega_rad_s.systematic;
  id.zeta_systematic = fit.zeta.systematic;
  id.gain_m_per_duty_systematic = fit.gain_m_per_duty.systematic;
  id.coil_tau_s = fit.coil_tau_s.value;
  id.coil_tau_s_stderr = fit.coil_tau_s.std_error;
  id.correlation_omega_zeta = fit.correlation[identify::omega][identify::zeta];
  id.correlation_omega_gain = fit.correlation[identify::omega][identify::gain];
  id.correlation_zeta_gain = fit.correlation[identify::zeta][identify::gain];
  id.t_quantile = fit.t_quantile;
  id.rms_residual_m = fit.rms_residual_m;
  id.residual_lag1 = fit.residual_lag1;
  id.samples = static_cast<double>(fit.samples);
  id.sample_interval_s = fit.sample_interval_s;
  return id;
}

host::PlantParams identified_coil(const identify::CurrentFit& fit, double mass_kg, double supply_v) {
  host::PlantParams plant = host::default_plant();
  const double w = fit.omega_rad_s.value;
  plant.mass_kg = mass_kg;
  plant.stiffness_n_per_m = mass_kg * w * w;
  plant.damping_ns_per_m = 2.0 * fit.zeta_mechanical.value * w * mass_kg;
  plant.force_constant_n_per_a = fit.force_constant_n_per_a.value;
  plant.back_emf_v_s_per_m = fit.force_constant_n_per_a.value;
  plant.resistance_ohm = fit.resistance_ohm.value;
  plant.inductance_h = fit.inductance_h.value;
  plant.supply_v = supply_v;
  plant.friction_n = 0.0;
  return plant;
}

IdentifiedModel identified_table(const identify::CurrentFit& fit, const std::string& source_csv) {
  IdentifiedModel id;
  id.source_csv = source_csv;
  id.method =
      "sensorless: output-error least squares on the coil current's exact ZOH model (ldm-sim identify "
      "--signal "
      "current)";
  id.omega_rad_s = fit.omega_rad_s.value;
  id.omega_rad_s_stderr = fit.omega_rad_s.std_error;
  id.zeta = fit.zeta.value;
  id.zeta_stderr = fit.zeta.std_error;
  id.gain_m_per_duty = fit.gain_m_per_duty.value;
  id.gain_m_per_duty_stderr = fit.gain_m_per_duty.std_error;
  id.coil_tau_s = fit.inductance_h.value / fit.resistance_ohm.value;
  id.t_quantile = fit.t_quantile;
  id.residual_lag1 = fit.residual_lag1;
  id.samples = static_cast<double>(fit.samples);
  id.sample_interval_s = fit.sample_interval_s;
  return id;
}

}  // namespace ldm::sim::cli
