// `ldm-sim identify`: reads the recording, runs host/identify's fit, checks the result against
// the firmware's calibration range, prints it and writes the plant file.
#include "identify.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "identified_plant.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/identify/current.hpp"
#include "ldm/identify/identify.hpp"
#include "ldm/sim/runner.hpp"
#include "plant_file.hpp"

namespace ldm::sim::cli {
namespace {

std::string format(const char* pattern, double value) {
  char text[512];
  std::snprintf(text, sizeof text, pattern, value);
  return text;
}

// A recording of 2e6 ticks (ldm-sim's longest run) is about 200 MB of CSV.
constexpr std::size_t kMaxCsvBytes = std::size_t{1} << 30;

// Writes `text` to `path` through a temporary file next to it, renamed over it: a failed write
// leaves no partial plant file. The reason on failure.
std::string write_file(const std::filesystem::path& path, const std::string& text) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  std::FILE* file = std::fopen(tmp.c_str(), "w");
  if (file == nullptr) return "cannot write " + path.string() + ": " + std::strerror(errno);
  const bool written = std::fwrite(text.data(), 1, text.size(), file) == text.size();
  const int saved = errno;
  const bool closed = std::fclose(file) == 0;
  if (!written || !closed) {
    const int err = !written ? saved : errno;
    std::remove(tmp.c_str());
    return "cannot write " + path.string() + ": " + std::strerror(err);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp.c_str());
    return "cannot write " + path.string() + ": " + std::strerror(err);
  }
  return {};
}

nlohmann::json interval(const identify::Estimate& e) { return nlohmann::json::array({e.low, e.high}); }

std::string estimate_line(const char* name, const identify::Estimate& e, const char* unit) {
  char text[200];
  std::snprintf(text, sizeof text, "%-7s %-14.7g %-11s stderr %-10.3g 95 %% interval %.7g .. %.7g\n", name,
                e.value, unit, e.std_error, e.low, e.high);
  return text;
}

// Lag-1 autocorrelation beyond this many standard deviations of a white sequence's (1 / sqrt(n))
// is noted: the intervals then claim more than the data give.
constexpr double kWhiteLimit = 3.0;

// One line on stderr naming the recording and the problem; the exit status.
int report(const std::string& path, const std::string& why, int status) {
  std::cerr << "ldm-sim: identify: " << path << ": " << why << "\n";
  return status;
}

// The recording's whole text, or why it cannot be read.
std::optional<std::string> read_recording(const std::string& path, std::string& text) {
  return read_text_file(path, {"a CSV file", "a CSV text file", kMaxCsvBytes, "1 GiB"}, text);
}

// The firmware tick a calibration is checked at: --tick-us, else the recording's sample interval
// when it is a valid tick, else 100 us.
double tick_for(const IdentifyOptions& options, double sample_interval_s) {
  if (options.tick_s != 0.0) return options.tick_s;
  const double us = sample_interval_s * 1e6;
  return us >= 20.0 && us <= 1000.0 && std::fabs(us - std::round(us)) <= 1e-6 * us ? std::round(us) * 1e-6
                                                                                   : 100e-6;
}

// `--signal current`: the sensorless identification (host/identify/current.hpp).
int run_identify_current(const IdentifyOptions& options) {
  const std::string& path = options.csv_path;
  const auto bad_input = [&](const std::string& why) { return report(path, why, 2); };
  const auto failed = [&](const std::string& why) { return report(path, why, 1); };
  std::string text;
  if (auto bad = read_recording(path, text)) return bad_input(*bad);
  // ldm-sim --current-sense writes the ADC's reading as sensed_current_a beside the plant's exact
  // current_a: the reading is what a drive has.
  const std::string_view header = std::string_view(text).substr(0, text.find('\n'));
  const char* column = "current_a";
  for (std::size_t at = header.find("sensed_current_a"); at != std::string_view::npos;
       at = header.find("sensed_current_a", at + 1)) {
    const std::size_t end = at + std::strlen("sensed_current_a");
    const bool starts = at == 0 || header[at - 1] == ',' || header[at - 1] == ' ';
    const bool ends = end == header.size() || header[end] == ',' || header[end] == ' ' || header[end] == '\r';
    if (starts && ends) column = "sensed_current_a";
  }
  identify::CurrentRecording recording;
  if (std::string bad = identify::parse_current_csv(text, recording, column); !bad.empty())
    return bad_input(bad);
  text.clear();
  text.shrink_to_fit();
  identify::CurrentOptions copt;
  copt.supply_v = options.supply_v;
  copt.mass_kg = options.mass_kg;
  const identify::CurrentResult result = identify::identify_current(recording, copt);
  if (result.failure == identify::Failure::bad_input) return bad_input(result.error);
  if (!result.ok()) return failed(result.error);
  const identify::CurrentFit& fit = result.fit;
  const bool weighed = options.mass_kg > 0.0;

  // With the mass: the whole coil as a full-model plant (its calibration is the drive's); without,
  // omega and zeta only.
  host::PlantParams plant = host::default_plant();
  ModelSpec spec;
  const double tick_s = tick_for(options, fit.sample_interval_s);
  if (weighed) {
    plant = identified_coil(fit, options.mass_kg, options.supply_v);
    if (auto bad = plant.validate()) return failed("the identified plant: " + *bad);
    if (std::string bad = model_spec_for(plant, tick_s, spec); !bad.empty())
      return failed("the identified model is outside the firmware's range: " + bad);
  }
  const std::string csv_name = std::filesystem::path(path).filename().string();
  if (!options.out_path.empty()) {
    const IdentifiedModel id = identified_table(fit, csv_name);
    const std::string comment = "Identified by `ldm-sim identify --signal current` from " + csv_name +
                                " (the coil current alone).\n[plant] is the full coil: mass as given "
                                "(--mass-kg), stiffness m w^2, damping "
                                "2 zeta_m w m,\nforce constant = back-EMF constant = sqrt(beta m) (SI units: "
                                "the same coil), the fitted "
                                "resistance and inductance,\nthe supply given; friction 0 and the default "
                                "plant's end stops: set them to the "
                                "drive's.\n[identified] holds the estimates and standard errors (intervals: "
                                "value +- t_quantile x stderr); "
                                "zeta is the\ndrive's (with the back-EMF damping), as the firmware is "
                                "calibrated; the gain's stderr leaves "
                                "the mass's error out.";
    if (std::string bad = write_file(options.out_path, plant_file_text(plant, &id, comment)); !bad.empty())
      return failed("--out: " + bad);
  }
  const double n = static_cast<double>(fit.samples);
  const bool white = std::fabs(fit.residual_lag1) <= kWhiteLimit / std::sqrt(n);
  if (options.json) {
    nlohmann::json j;
    j["csv"] = path;
    j["signal"] = "current";
    j["column"] = column;
    j["n"] = fit.samples;
    j["sample_interval_s"] = fit.sample_interval_s;
    j["supply_v"] = options.supply_v;
    std::vector<std::pair<const char*, const identify::Estimate*>> estimates = {
        {"omega_rad_s", &fit.omega_rad_s},
        {"zeta", &fit.zeta},
        {"zeta_mechanical", &fit.zeta_mechanical},
        {"beta", &fit.beta},
        {"resistance_ohm", &fit.resistance_ohm},
        {"inductance_h", &fit.inductance_h},
        {"offset_a", &fit.offset_a}};
    if (weighed) {
      estimates.push_back({"gain_m_per_duty", &fit.gain_m_per_duty});
      estimates.push_back({"force_constant_n_per_a", &fit.force_constant_n_per_a});
      j["mass_kg"] = options.mass_kg;
    }
    for (const auto& [name, e] : estimates) {
      j[name] = e->value;
      j[std::string(name) + "_stderr"] = e->std_error;
      j[std::string(name) + "_interval"] = interval(*e);
    }
    j["motional_ohm"] = fit.motional_ohm;
    j["motional_ratio"] = fit.motional_ratio;
    j["motional_current_a"] = fit.motional_current_a;
    j["confidence"] = 0.95;
    j["t_quantile"] = fit.t_quantile;
    j["rms_residual_a"] = fit.rms_residual_a;
    j["sigma_a"] = fit.sigma_a;
    j["residual_lag1"] = fit.residual_lag1;
    j["residuals_white"] = white;
    j["iterations"] = fit.iterations;
    j["start"] = fit.start;
    if (weighed)
      j["calibration"] = {{"tick_us", spec.tick_us},
                          {"omega_urad_s", spec.omega_urad_s},
                          {"zeta_ppm", spec.zeta_ppm},
                          {"gain_nm_per_duty", spec.gain_nm_per_duty}};
    if (!options.out_path.empty()) j["out"] = options.out_path;
    std::cout << j.dump() << "\n";
    return 0;
  }
  std::string out = "identified from " + path + " (the coil current, column " + column +
                    format(", supply %.6g V): ", options.supply_v) + std::to_string(fit.samples) +
                    " samples every " + format("%.6g us", fit.sample_interval_s * 1e6) +
                    format(" (%.6g ms)\n", (n - 1.0) * fit.sample_interval_s * 1e3);
  out += estimate_line("omega", fit.omega_rad_s, "rad/s");
  out += estimate_line("zeta", fit.zeta, "");
  out += estimate_line("zeta_m", fit.zeta_mechanical, "");
  out += estimate_line("R", fit.resistance_ohm, "ohm");
  out += estimate_line("L", fit.inductance_h, "H");
  out += estimate_line("beta", fit.beta, "V/(A s)");
  out += estimate_line("offset", fit.offset_a, "A");
  if (weighed) {
    out += estimate_line("gain", fit.gain_m_per_duty, "m per duty");
    out += estimate_line("Kf", fit.force_constant_n_per_a, "N/A");
  }
  out +=
      "zeta is the drive's (with the back-EMF damping Kf Ke / R, as the firmware is calibrated); zeta_m the "
      "coil's with its terminals open; beta = Ke Kf / m\n";
  out += format("back-EMF: motional resistance %.4g ohm at the resonance", fit.motional_ohm) +
         format(" (%.3g %% of R)", fit.motional_ratio * 100.0) +
         format("; its share of the current %.4g mA rms", fit.motional_current_a * 1e3) +
         format(" against %.4g mA rms of residual noise\n", fit.sigma_a * 1e3);
  out += format("intervals: value +- t(0.975, n - 6) = %.4f x stderr, assuming white residuals",
                fit.t_quantile) +
         format("; RMS residual %.4g A", fit.rms_residual_a) +
         format(", residuals' lag-1 autocorrelation %.3f", fit.residual_lag1) +
         format(" (white: 0 +- %.3f)\n", 1.0 / std::sqrt(n));
  if (!white)
    out += format(
        "note: the residuals are correlated (lag-1 autocorrelation %.3f): the model misses part of the "
        "response "
        "(friction, PWM ripple), or the noise is coloured, so the intervals are too narrow\n",
        fit.residual_lag1);
  if (weighed)
    out += format("firmware calibration at %g us ticks: ", static_cast<double>(spec.tick_us)) +
           format("omega %.0f urad/s, ", static_cast<double>(spec.omega_urad_s)) +
           format("zeta %.0f ppm, ", static_cast<double>(spec.zeta_ppm)) +
           format("gain %.0f nm per duty\n", static_cast<double>(spec.gain_nm_per_duty));
  else
    out += "gain: not observable from the current alone (give --mass-kg, or identify a position recording)\n";
  if (!options.out_path.empty())
    out += "wrote " + options.out_path + ": the full coil, with an [identified] table\n";
  std::cout << out;
  return 0;
}

}  // namespace

int run_identify(const IdentifyOptions& options) {
  if (options.signal == IdentifyOptions::Signal::current) return run_identify_current(options);
  const std::string& path = options.csv_path;
  const auto bad_input = [&](const std::string& why) { return report(path, why, 2); };
  const auto failed = [&](const std::string& why) { return report(path, why, 1); };
  std::string text;
  if (auto bad = read_recording(path, text)) return bad_input(*bad);
  identify::Recording recording;
  if (std::string bad = identify::parse_csv(text, recording); !bad.empty()) return bad_input(bad);
  text.clear();
  text.shrink_to_fit();
  identify::Options fit_options;
  fit_options.dead_band_m = options.dead_band_m;
  const identify::Result result = identify::identify(recording, fit_options);
  if (result.failure == identify::Failure::bad_input) return bad_input(result.error);
  if (!result.ok()) return failed(result.error);
  const identify::Fit& fit = result.fit;

  // The ideal plant of the identified dynamics, on the default plant's coil; its end stops
  // widened to the positions recorded (in the plant's coordinates, without the sensor's offset).
  const host::PlantParams plant = identified_plant(fit, recording);
  if (auto bad = plant.validate()) return failed("the identified plant: " + *bad);

  // The firmware's calibration of that plant (model_spec_for: its range and units).
  const double tick_s = tick_for(options, fit.sample_interval_s);
  ModelSpec spec;
  if (std::string bad = model_spec_for(plant, tick_s, spec); !bad.empty())
    return failed("the identified model is outside the firmware's range: " + bad);

  const std::string csv_name = std::filesystem::path(path).filename().string();
  if (!options.out_path.empty()) {
    const IdentifiedModel id = identified_table(fit, csv_name, options.dead_band_m);
    const std::string comment =
        "Identified by `ldm-sim identify` from " + csv_name +
        ".\n[plant] is the ideal plant (inductance, back-EMF and friction 0) with the identified omega, zeta "
        "and gain\non the default plant's mass, resistance and supply (the ideal model's response does not "
        "depend on\nthem): stiffness = m w^2, damping = 2 zeta sqrt(k m), force constant = g k R / V. The "
        "end "
        "stops are\nthe default plant's, widened to the positions recorded: set them to the drive's stroke.\n"
        "[identified] holds the estimates and their standard errors (intervals: value +- (t_quantile x "
        "stderr + systematic),\nthe systematic share that of the friction's dead band given, dead_band_m); "
        "coil_tau_s is the lag of the coil's current behind the duty (0: not kept), which "
        "[plant] leaves out.";
    if (std::string bad = write_file(options.out_path, plant_file_text(plant, &id, comment)); !bad.empty())
      return failed("--out: " + bad);
  }

  const double n = static_cast<double>(fit.samples);
  const bool white = std::fabs(fit.residual_lag1) <= kWhiteLimit / std::sqrt(n);
  if (options.json) {
    nlohmann::json j;
    j["csv"] = path;
    j["n"] = fit.samples;
    j["sample_interval_s"] = fit.sample_interval_s;
    const std::pair<const char*, const identify::Estimate*> estimates[] = {
        {"omega_rad_s", &fit.omega_rad_s},
        {"zeta", &fit.zeta},
        {"gain_m_per_duty", &fit.gain_m_per_duty},
        {"offset_m", &fit.offset_m},
        {"coil_tau_s", &fit.coil_tau_s}};
    for (const auto& [name, e] : estimates) {
      j[name] = e->value;
      j[std::string(name) + "_stderr"] = e->std_error;
      j[std::string(name) + "_systematic"] = e->systematic;
      j[std::string(name) + "_interval"] = interval(*e);
    }
    j["dead_band_m"] = options.dead_band_m;
    j["coil_lag"] = fit.coil_lag;
    j["coil_lag_f"] = fit.coil_lag_f;
    j["coil_lag_f_limit"] = fit.coil_lag_f_limit;
    j["coil_lag_tested_s"] = fit.coil_lag_tested_s;
    j["second_order_rms_residual_m"] = fit.second_order_rms_residual_m;
    j["parameters"] = fit.parameters;
    j["confidence"] = 0.95;
    j["t_quantile"] = fit.t_quantile;
    j["correlation"] = {{"omega_zeta", fit.correlation[identify::omega][identify::zeta]},
                        {"omega_gain", fit.correlation[identify::omega][identify::gain]},
                        {"zeta_gain", fit.correlation[identify::zeta][identify::gain]}};
    j["rms_residual_m"] = fit.rms_residual_m;
    j["sigma_m"] = fit.sigma_m;
    j["fit_pct"] = fit.fit_pct;
    j["residual_lag1"] = fit.residual_lag1;
    j["residuals_white"] = white;
    j["iterations"] = fit.iterations;
    j["start"] = fit.start;
    j["arx"] = {
        {"omega_rad_s", fit.arx_omega_rad_s}, {"zeta", fit.arx_zeta}, {"decimation", fit.arx_decimation}};
    j["calibration"] = {{"tick_us", spec.tick_us},
                        {"omega_urad_s", spec.omega_urad_s},
                        {"zeta_ppm", spec.zeta_ppm},
                        {"gain_nm_per_duty", spec.gain_nm_per_duty}};
    if (!options.out_path.empty()) j["out"] = options.out_path;
    std::cout << j.dump() << "\n";
    return 0;
  }
  std::string out = "identified from " + path + ": " + std::to_string(fit.samples) + " samples every " +
                    format("%.6g us", fit.sample_interval_s * 1e6) +
                    format(" (%.6g ms)\n", (n - 1.0) * fit.sample_interval_s * 1e3);
  out += estimate_line("omega", fit.omega_rad_s, "rad/s");
  out += estimate_line("zeta", fit.zeta, "");
  out += estimate_line("gain", fit.gain_m_per_duty, "m per duty");
  out += estimate_line("offset", fit.offset_m, "m");
  if (fit.coil_lag) {
    out += estimate_line("tau", fit.coil_tau_s, "s");
    out += format("coil lag tau kept: F = %.4g", fit.coil_lag_f) +
           format(" > %.4g (5 %% F-test against tau = 0)", fit.coil_lag_f_limit) +
           format("; without it the RMS residual is %.4g m\n", fit.second_order_rms_residual_m);
  } else if (fit.coil_lag_f > 0.0) {
    out += format("coil lag tau: not kept (tau %.3g s", fit.coil_lag_tested_s) +
           format(", F = %.4g", fit.coil_lag_f) +
           format(" <= %.4g, the 5 %% F-test): tau = 0\n", fit.coil_lag_f_limit);
  } else {
    out += "coil lag tau: not kept (the fit leaves it at 0): tau = 0\n";
  }
  out += format("intervals: value +- t(0.975, n - %g)", static_cast<double>(fit.parameters)) +
         format(" = %.4f x stderr, assuming white residuals", fit.t_quantile) +
         (options.dead_band_m > 0.0
              ? format(", + the worst shift of a %.4g mm dead band", options.dead_band_m * 1e3) +
                    format(" (omega %.3g rad/s", fit.omega_rad_s.systematic) +
                    format(", zeta %.3g", fit.zeta.systematic) +
                    format(", gain %.3g m per duty)", fit.gain_m_per_duty.systematic)
              : std::string()) +
         format("; correlation omega-zeta %.3f", fit.correlation[identify::omega][identify::zeta]) +
         format(", omega-gain %.3f", fit.correlation[identify::omega][identify::gain]) +
         format(", zeta-gain %.3f\n", fit.correlation[identify::zeta][identify::gain]);
  out += format("RMS residual %.4g m", fit.rms_residual_m) + format(" (fit %.2f %%)", fit.fit_pct) +
         format(", residuals' lag-1 autocorrelation %.3f", fit.residual_lag1) +
         format(" (white: 0 +- %.3f)\n", 1.0 / std::sqrt(n));
  if (!white) {
    out += format(
        "note: the residuals are correlated (lag-1 autocorrelation %.3f): the model misses part of the "
        "response, or the sensor's noise is coloured, so the intervals are too narrow ",
        fit.residual_lag1);
    out += format("(by about %.2f x for AR(1) residuals)\n",
                  std::sqrt((1.0 + fit.residual_lag1) / std::max(1e-9, 1.0 - fit.residual_lag1)));
  }
  if (options.dead_band_m == 0.0)
    out +=
        "note: the intervals are the noise's alone; friction's dead band (stiction: the coil rests anywhere "
        "within +-friction / stiffness) biases the gain and is not in them: give --dead-band-mm\n";
  out += "start of the fit: " + fit.start +
         format(", then %g Levenberg-Marquardt iterations", static_cast<double>(fit.iterations));
  if (fit.arx_decimation > 0)
    out += format("; the ARX fit of lowest residual (decimation %g): ",
                  static_cast<double>(fit.arx_decimation)) +
           format("omega %.4g rad/s", fit.arx_omega_rad_s) + format(", zeta %.3g", fit.arx_zeta);
  out += "\n";
  out += format("firmware calibration at %g us ticks: ", static_cast<double>(spec.tick_us)) +
         format("omega %.0f urad/s, ", static_cast<double>(spec.omega_urad_s)) +
         format("zeta %.0f ppm, ", static_cast<double>(spec.zeta_ppm)) +
         format("gain %.0f nm per duty\n", static_cast<double>(spec.gain_nm_per_duty));
  if (!options.out_path.empty())
    out += "wrote " + options.out_path + format(": the ideal plant on mass %g kg", plant.mass_kg) +
           format(", resistance %g ohm", plant.resistance_ohm) + format(", supply %g V", plant.supply_v) +
           " (the default plant's), with an [identified] table\n";
  std::cout << out;
  return 0;
}

}  // namespace ldm::sim::cli
