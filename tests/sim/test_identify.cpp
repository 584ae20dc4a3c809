// `ldm-sim identify` and host/identify: omega, zeta and the gain from a recorded position
// response, checked on recordings the simulator makes (ldm-sim --csv), with Gaussian noise of 1 %
// of the move added to x_m here (fixed seeds):
// - the discrete model is the ideal plant's, to rounding; noise-free recordings give the
//   parameters to rounding;
// - ideal default plant and lightly damped plant: omega within 0.5 %, zeta within 0.02, gain within
//   0.5 %, the ~95 % intervals cover the truth; over 200 noise draws they cover it about 95 % of
//   the time (the claim itself, which one draw cannot check);
// - the model with the coil's lag is the full plant without back-EMF and friction, to the
//   integrator's tolerance; noise-free recordings of it give omega, zeta, gain and tau to
//   rounding, and those of the ideal plants tau = 0 (the lag not kept);
// - full default plant (inductance, back-EMF, friction): the truth is the firmware's calibration
//   (model_spec_for, zeta with the back-EMF damping); with the coil's lag fitted omega is within
//   0.5 % and zeta within 0.02, tau near L / R; friction still biases the gain by about -0.5 %
//   on a 5 mm move (the limit there is named as measured) and the noise's intervals do not cover
//   the truth (figures printed, not claimed); recorded across the stroke the gain is within
//   0.5 %, and with the friction's dead band given (--dead-band-mm) the intervals, widened by its
//   worst first-order shift, cover the truth;
// - that share bounds the shift of rest offsets of +-B, one per stretch of constant duty;
// - the plant file of --out runs `ldm-sim --plant` with the identified calibration;
// - bad input exits 2 with one line naming the problem and writes nothing; a fit outside the
//   firmware's range exits 1.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "gauss.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/identify/identify.hpp"
#include "ldm/sim/runner.hpp"
#include "plant_file.hpp"
#include "sim_cli.hpp"

namespace ldm::sim::test {
namespace {

void figure(const std::string& name, double value, const char* unit, double limit) {
  std::printf("figure %s %.6g %s (limit %.6g)\n", name.c_str(), value, unit, limit);
}
void figure(const std::string& name, double value, const char* unit) {
  std::printf("figure %s %.6g %s (limit NONE)\n", name.c_str(), value, unit);
}

// The flags of the plants (README: the lightly damped plant of `ldm-sim robustness`).
const std::vector<std::string> kIdealFlags{"--inductance", "0", "--back-emf", "0", "--friction", "0"};
const std::vector<std::string> kLightFlags{
    "--mass",           "0.01", "--stiffness",  "100", "--damping",  "0.1",
    "--force-constant", "0.3",  "--resistance", "3.6", "--supply",   "12",
    "--inductance",     "0",    "--back-emf",   "0",   "--friction", "0"};

host::PlantParams ideal_default() {
  host::PlantParams p = host::default_plant();
  p.inductance_h = 0.0;
  p.back_emf_v_s_per_m = 0.0;
  p.friction_n = 0.0;
  return p;
}

host::PlantParams light_plant() { return host::light_plant(); }

// The truth the firmware would be calibrated to: model_spec_for (zeta with the back-EMF damping).
struct Truth {
  double omega_rad_s, zeta, gain_m_per_duty;
};
Truth truth_of(const host::PlantParams& plant) {
  ModelSpec spec;
  EXPECT_EQ(model_spec_for(plant, 100e-6, spec), "");
  return Truth{spec.omega_urad_s * 1e-6, spec.zeta_ppm * 1e-6, spec.gain_nm_per_duty * 1e-9};
}

// A recording of sim::run in the library's convention: sample k + 1's duty was applied over
// [t_k, t_k+1), sample 0's held the coil before.
identify::Recording recording_of(const RunResult& run) {
  identify::Recording r;
  for (const Sample& s : run.samples) {
    r.t_s.push_back(s.t_s);
    r.x_m.push_back(s.x_m);
  }
  r.duty_before = run.samples.front().duty;
  for (std::size_t k = 1; k < run.samples.size(); ++k) r.duty.push_back(run.samples[k].duty);
  r.duty.push_back(run.samples.back().duty);
  return r;
}

RunResult run_move(const host::PlantParams& plant, double from_m, double target_m, double duration_s) {
  RunConfig c;
  c.plant = plant;
  c.duty_max = host::default_duty_max();
  c.tick_s = 100e-6;
  c.from_m = from_m;
  c.moves = {MoveCommand{0.0, target_m}};
  c.duration_s = duration_s;
  RunResult r = run(c);
  EXPECT_TRUE(r.ok()) << r.error;
  return r;
}

// sigma = 1 % of the recorded range (the move).
double noise_sigma(const std::vector<double>& x) {
  const auto [lo, hi] = std::minmax_element(x.begin(), x.end());
  return 0.01 * (*hi - *lo);
}

void add_noise(std::vector<double>& x, double sigma, std::uint64_t seed) {
  Gauss g(seed);
  for (double& v : x) v += sigma * g.next();
}

// ---- The model and the quantile ---------------------------------------------------------------

TEST(IdentifyModel, SimulateIsTheIdealPlantsZeroOrderHold) {
  // Plants under, near and over critical damping, and a staircase of duties.
  const host::PlantParams plants[] = {ideal_default(), light_plant(),
                                      host::plant_from_dynamics(200.0, 1.3, 0.02),
                                      host::plant_from_dynamics(7.0, 0.0, 0.1)};
  std::vector<double> duty;
  for (int k = 0; k < 3000; ++k) duty.push_back(0.1 * ((k / 137) % 7) - 0.3);
  const double h = 100e-6, before = 0.05;
  double worst = 0.0;
  for (const host::PlantParams& p : plants) {
    auto plant = host::make_ideal_plant(p);
    const double g = p.gain_m_per_duty();
    plant->reset(host::PlantState{g * before, 0.0, 0.0});
    const auto x = identify::simulate(p.natural_frequency_rad_s(), p.damping_ratio(), g, 0.0, h, before, duty,
                                      duty.size());
    for (std::size_t k = 0; k < duty.size(); ++k) {
      worst = std::max(worst, std::fabs(x[k] - plant->state().x_m) / g);
      plant->advance(h, duty[k]);
    }
  }
  figure("simulate_vs_ideal_plant_per_duty", worst, "m/(m per duty)", 1e-10);
  EXPECT_LE(worst, 1e-10);
}

// The model with the lag against the full plant with only the inductance (back-EMF and friction
// 0): its current obeys tau i' = V u / R - i exactly, tau = L / R. Coils of 2 mH (tau rho(A) =
// 0.02: the closed form) and 50 mH (0.57: the block exponential); and the two forms agree where
// they meet (tau rho(A) = 1/2).
TEST(IdentifyModel, SimulateWithLagIsTheInductivePlant) {
  std::vector<double> duty;
  for (int k = 0; k < 3000; ++k) duty.push_back(0.1 * ((k / 137) % 7) - 0.3);
  const double h = 100e-6, before = 0.05;
  for (const double inductance : {2e-3, 50e-3}) {
    host::PlantParams p = ideal_default();
    p.inductance_h = inductance;
    host::FullModelOptions options;
    options.rel_tol = 1e-11;
    options.abs_tol_m = 1e-14;
    auto plant = host::make_full_plant(p, options);
    const double g = p.gain_m_per_duty();
    plant->reset(host::PlantState{g * before, 0.0, before * p.supply_v / p.resistance_ohm});
    const double tau = inductance / p.resistance_ohm;
    const auto x = identify::simulate(p.natural_frequency_rad_s(), p.damping_ratio(), g, 0.0, h, before, duty,
                                      duty.size(), tau);
    double worst = 0.0;
    for (std::size_t k = 0; k < duty.size(); ++k) {
      worst = std::max(worst, std::fabs(x[k] - plant->state().x_m) / g);
      plant->advance(h, duty[k]);
    }
    figure(
        "simulate_vs_inductive_plant_per_duty_L" + std::to_string(static_cast<int>(inductance * 1e3)) + "mH",
        worst, "m/(m per duty)", 1e-8);
    EXPECT_LE(worst, 1e-8);
  }
  // At the switch: w = 41.27 rad/s, zeta 0.79 < 1, so rho(A) = w and tau rho = 1/2 at 0.5 / w.
  const host::PlantParams p = ideal_default();
  const double w = p.natural_frequency_rad_s(), tau = 0.5 / w;
  const auto below = identify::simulate(w, p.damping_ratio(), 1.0, 0.0, h, before, duty, duty.size(), tau);
  const auto above =
      identify::simulate(w, p.damping_ratio(), 1.0, 0.0, h, before, duty, duty.size(), tau * (1.0 + 1e-12));
  double jump = 0.0;
  for (std::size_t k = 0; k < duty.size(); ++k) jump = std::max(jump, std::fabs(below[k] - above[k]));
  figure("simulate_lag_forms_disagree_per_duty", jump, "m/(m per duty)", 1e-10);
  EXPECT_LE(jump, 1e-10);
}

TEST(IdentifyModel, StudentQuantile) {
  // t(0.975, dof) from the tables.
  const std::pair<double, double> table[] = {
      {10, 2.228139}, {46, 2.012896}, {100, 1.983972}, {1000, 1.962339}};
  for (const auto& [dof, t] : table) EXPECT_NEAR(identify::t975(dof), t, 1e-5) << dof;
}

// ---- The library on in-process runs -------------------------------------------------------------

TEST(IdentifyLibrary, NoiseFreeRecordingGivesTheParameters) {
  for (const host::PlantParams& p : {ideal_default(), light_plant()}) {
    const identify::Recording rec = recording_of(run_move(p, 0.0, 0.005, 0.25));
    const identify::Result r = identify::identify(rec);
    ASSERT_TRUE(r.ok()) << r.error;
    const Truth t = truth_of(p);
    EXPECT_NEAR(r.fit.omega_rad_s.value / p.natural_frequency_rad_s(), 1.0, 1e-9);
    EXPECT_NEAR(r.fit.zeta.value, p.damping_ratio(), 1e-9);
    EXPECT_NEAR(r.fit.gain_m_per_duty.value / p.gain_m_per_duty(), 1.0, 1e-9);
    EXPECT_NEAR(r.fit.offset_m.value, 0.0, 1e-12);
    EXPECT_NEAR(r.fit.omega_rad_s.value / t.omega_rad_s, 1.0, 1e-6);
    // No lag to find: tau 0 to rounding (the F-test compares residuals of rounding here, so the
    // lag may be kept, at a tau of rounding).
    figure("noise_free_ideal_coil_tau", r.fit.coil_tau_s.value, "s", 1e-12);
    EXPECT_LE(r.fit.coil_tau_s.value, 1e-12);
  }
  // The coil's lag alone (the full plant without back-EMF and friction): the lag model exactly.
  host::PlantParams p = ideal_default();
  p.inductance_h = host::default_plant().inductance_h;
  const identify::Recording rec = recording_of(run_move(p, 0.0, 0.005, 0.25));
  const identify::Result r = identify::identify(rec);
  ASSERT_TRUE(r.ok()) << r.error;
  const double tau = p.inductance_h / p.resistance_ohm;
  const double tau_err = std::fabs(r.fit.coil_tau_s.value / tau - 1.0);
  figure("inductive_noise_free_tau_err", tau_err, "", 1e-7);
  EXPECT_TRUE(r.fit.coil_lag);
  EXPECT_EQ(r.fit.parameters, 5u);
  EXPECT_LE(tau_err, 1e-7);
  EXPECT_NEAR(r.fit.omega_rad_s.value / p.natural_frequency_rad_s(), 1.0, 1e-8);
  EXPECT_NEAR(r.fit.zeta.value, p.damping_ratio(), 1e-8);
  EXPECT_NEAR(r.fit.gain_m_per_duty.value / p.gain_m_per_duty(), 1.0, 1e-8);
}

// The full default plant without noise: what the lag model leaves of the inductance's bias. The
// back-EMF's current through the inductance is taken up as omega and zeta slightly high (about
// tau Kf Ke / (2 R m) = 0.09 %: the data cannot tell it apart, see identify.hpp); friction biases
// the gain by about -0.5 % (stiction stops the coil short).
TEST(IdentifyLibrary, NoiseFreeFullDefaultPlant) {
  const host::PlantParams p = host::default_plant();
  const identify::Recording rec = recording_of(run_move(p, 0.0, 0.005, 0.25));
  const identify::Result r = identify::identify(rec);
  ASSERT_TRUE(r.ok()) << r.error;
  const Truth t = truth_of(p);
  const double omega_err = 100.0 * (r.fit.omega_rad_s.value / t.omega_rad_s - 1.0);
  const double zeta_err = r.fit.zeta.value - t.zeta;
  const double gain_err = 100.0 * (r.fit.gain_m_per_duty.value / t.gain_m_per_duty - 1.0);
  const double tau_err = 100.0 * (r.fit.coil_tau_s.value / (p.inductance_h / p.resistance_ohm) - 1.0);
  figure("full_noise_free_omega_err", std::fabs(omega_err), "%", 0.5);
  figure("full_noise_free_zeta_err", std::fabs(zeta_err), "", 0.02);
  // Measured: -0.50 % (friction); the limit is that with a margin, not the claim of 0.5 %.
  figure("full_noise_free_gain_err", std::fabs(gain_err), "%", 0.7);
  figure("full_noise_free_tau_err", std::fabs(tau_err), "%", 10.0);
  EXPECT_TRUE(r.fit.coil_lag);
  EXPECT_LE(std::fabs(omega_err), 0.5);
  EXPECT_LE(std::fabs(zeta_err), 0.02);
  EXPECT_LE(std::fabs(gain_err), 0.7);
  EXPECT_LE(std::fabs(tau_err), 10.0);
}

// The claim of the intervals: over many noise draws they cover the truth about 95 % of the time,
// and the errors in units of the stated standard errors have a spread of about 1.
TEST(IdentifyLibrary, IntervalsCoverAbout95PercentOverNoiseDraws) {
  constexpr int kDraws = 200;
  const std::pair<const char*, host::PlantParams> plants[] = {{"ideal", ideal_default()},
                                                              {"light", light_plant()}};
  for (const auto& [name, plant] : plants) {
    const identify::Recording clean = recording_of(run_move(plant, 0.0, 0.005, 0.25));
    const double sigma = noise_sigma(clean.x_m);
    const Truth t = truth_of(plant);
    const double truths[3] = {t.omega_rad_s, t.zeta, t.gain_m_per_duty};
    const char* names[3] = {"omega", "zeta", "gain"};
    int covered[3] = {0, 0, 0};
    double z2[3] = {0, 0, 0};
    int lag_kept = 0;
    for (int draw = 0; draw < kDraws; ++draw) {
      identify::Recording rec = clean;
      add_noise(rec.x_m, sigma, 1000u + static_cast<std::uint64_t>(draw));
      const identify::Result r = identify::identify(rec);
      ASSERT_TRUE(r.ok()) << r.error;
      lag_kept += r.fit.coil_lag;
      const identify::Estimate* e[3] = {&r.fit.omega_rad_s, &r.fit.zeta, &r.fit.gain_m_per_duty};
      for (int i = 0; i < 3; ++i) {
        covered[i] += e[i]->low <= truths[i] && truths[i] <= e[i]->high;
        const double z = (e[i]->value - truths[i]) / e[i]->std_error;
        z2[i] += z * z;
      }
    }
    for (int i = 0; i < 3; ++i) {
      const double coverage = 100.0 * covered[i] / kDraws;
      const double spread = std::sqrt(z2[i] / kDraws);
      // 95 % of 200 draws: 190 -+ 3.1 (binomial); 88 % is more than 4 of its deviations below.
      figure(std::string(name) + "_" + names[i] + "_coverage_of_200_draws", coverage, "%", 88.0);
      figure(std::string(name) + "_" + names[i] + "_rms_error_in_stderrs", spread, "", 1.25);
      EXPECT_GE(coverage, 88.0) << name << " " << names[i];
      EXPECT_LE(coverage, 99.5) << name << " " << names[i];
      EXPECT_LE(spread, 1.25) << name << " " << names[i];
      EXPECT_GE(spread, 0.8) << name << " " << names[i];
    }
    // No coil: the 5 % F-test keeps a lag in about 2.5 % of the draws (tau > 0 in half of them).
    const double kept = 100.0 * lag_kept / kDraws;
    figure(std::string(name) + "_coil_lag_kept_of_200_draws", kept, "%", 8.0);
    EXPECT_LE(kept, 8.0) << name;
  }
}

// The dead band's share (Options::dead_band_m) is the worst first-order shift offsets of +-B,
// one per stretch of constant duty, give the estimates: moving the samples of one stretch by B
// moves a noise-free fit by at most it; the worst signs at once reach it (to first order); the
// intervals widen by it; without a band it is 0.
TEST(IdentifyLibrary, DeadBandShareBoundsTheShiftOfRestOffsets) {
  const host::PlantParams p = ideal_default();
  const identify::Recording clean = recording_of(run_move(p, 0.0, 0.005, 0.25));
  const double band = 20e-6;  // 0.4 % of the 5 mm move
  // The second-order model throughout: a shifted noise-free recording no longer fits exactly, and
  // the F-test would keep a coil lag for it, another model than the bound's.
  identify::Options plain_options;
  plain_options.fit_coil_lag = false;
  identify::Options with_band = plain_options;
  with_band.dead_band_m = band;
  const identify::Result base = identify::identify(clean, with_band);
  ASSERT_TRUE(base.ok()) << base.error;
  const identify::Result plain = identify::identify(clean, plain_options);
  ASSERT_TRUE(plain.ok()) << plain.error;
  const identify::Estimate* b[3] = {&base.fit.omega_rad_s, &base.fit.zeta, &base.fit.gain_m_per_duty};
  const identify::Estimate* q[3] = {&plain.fit.omega_rad_s, &plain.fit.zeta, &plain.fit.gain_m_per_duty};
  const char* names[3] = {"omega", "zeta", "gain"};
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(q[i]->systematic, 0.0) << names[i];
    EXPECT_GT(b[i]->systematic, 0.0) << names[i];
    EXPECT_NEAR(b[i]->high - b[i]->low, q[i]->high - q[i]->low + 2.0 * b[i]->systematic,
                1e-9 * std::fabs(b[i]->value))
        << names[i];
  }
  // The stretches: sample k ends duty[k - 1] (sample 0: the duty before).
  std::vector<std::size_t> starts{0};
  for (std::size_t k = 1; k < clean.x_m.size(); ++k) {
    const double ends = clean.duty[k - 1], before = k == 1 ? clean.duty_before : clean.duty[k - 2];
    if (ends != before) starts.push_back(k);
  }
  starts.push_back(clean.x_m.size());
  ASSERT_GE(starts.size(), 4u);  // the start's rest, the move's stages, the final hold
  double worst_ratio[3] = {0, 0, 0};
  double sum_shift[3] = {0, 0, 0};
  for (std::size_t s = 0; s + 1 < starts.size(); ++s) {
    identify::Recording shifted = clean;
    for (std::size_t k = starts[s]; k < starts[s + 1]; ++k) shifted.x_m[k] += band;
    const identify::Result r = identify::identify(shifted, plain_options);
    ASSERT_TRUE(r.ok()) << r.error;
    const identify::Estimate* e[3] = {&r.fit.omega_rad_s, &r.fit.zeta, &r.fit.gain_m_per_duty};
    for (int i = 0; i < 3; ++i) {
      const double shift = std::fabs(e[i]->value - q[i]->value);
      worst_ratio[i] = std::max(worst_ratio[i], shift / b[i]->systematic);
      sum_shift[i] += shift;
    }
  }
  for (int i = 0; i < 3; ++i) {
    // One stretch alone stays inside; all of them with their worst signs add up to the bound
    // (first order: to within the fit's curvature over such small shifts).
    figure(std::string("dead_band_one_stretch_") + names[i] + "_shift_of_bound", worst_ratio[i], "", 1.0);
    figure(std::string("dead_band_all_stretches_") + names[i] + "_shift_of_bound",
           sum_shift[i] / b[i]->systematic, "", 1.02);
    EXPECT_LE(worst_ratio[i], 1.0) << names[i];
    EXPECT_NEAR(sum_shift[i] / b[i]->systematic, 1.0, 0.02) << names[i];
  }
  // The gain's share: rests off by up to B on a move of 5 mm move the gain by about 2 B / 5 mm.
  const double gain_share = b[2]->systematic / b[2]->value;
  figure("dead_band_gain_share_of_gain", 100.0 * gain_share, "%", 100.0 * 4.0 * band / 0.005);
  EXPECT_GT(gain_share, 0.5 * band / 0.005);
  EXPECT_LT(gain_share, 4.0 * band / 0.005);
}

// At rest away from 0 (held by its duty), and a sensor whose zero is elsewhere: the offset is
// the sensor's, the gain the drive's.
TEST(IdentifyLibrary, StartAwayFromZeroAndSensorOffset) {
  const host::PlantParams p = ideal_default();
  identify::Recording rec = recording_of(run_move(p, 0.002, 0.007, 0.25));
  const double sigma = noise_sigma(rec.x_m);
  add_noise(rec.x_m, sigma, 7);
  for (double& x : rec.x_m) x += 0.003;  // the sensor reads 3 mm more
  const identify::Result r = identify::identify(rec);
  ASSERT_TRUE(r.ok()) << r.error;
  const Truth t = truth_of(p);
  const double omega_err = 100.0 * std::fabs(r.fit.omega_rad_s.value / t.omega_rad_s - 1.0);
  const double gain_err = 100.0 * std::fabs(r.fit.gain_m_per_duty.value / t.gain_m_per_duty - 1.0);
  const double offset_err = std::fabs(r.fit.offset_m.value - 0.003);
  figure("from_2mm_omega_err", omega_err, "%", 0.5);
  figure("from_2mm_gain_err", gain_err, "%", 0.5);
  figure("from_2mm_offset_err", offset_err * 1e3, "mm", 4.0 * r.fit.offset_m.std_error * 1e3);
  EXPECT_LE(omega_err, 0.5);
  EXPECT_LE(gain_err, 0.5);
  EXPECT_LE(offset_err, 4.0 * r.fit.offset_m.std_error);
}

TEST(IdentifyLibrary, ChecksTheRecording) {
  identify::Recording ok = recording_of(run_move(ideal_default(), 0.0, 0.005, 0.05));
  EXPECT_EQ(identify::check(ok), "");
  identify::Recording r = ok;
  r.x_m.pop_back();
  EXPECT_NE(identify::check(r).find("differ in length"), std::string::npos);
  r = ok;
  r.x_m[10] = std::nan("");
  EXPECT_NE(identify::check(r).find("sample 10: x_m is not a finite number"), std::string::npos);
  r = ok;
  r.t_s[20] = r.t_s[19];
  EXPECT_NE(identify::check(r).find("time must increase"), std::string::npos);
  r = ok;
  r.t_s[20] += 1e-6;
  EXPECT_NE(identify::check(r).find("uniform"), std::string::npos);
  r = ok;
  r.t_s[20] += 1e-13;  // rounding: accepted
  EXPECT_EQ(identify::check(r), "");
  r = ok;
  std::fill(r.duty.begin(), r.duty.end(), r.duty_before);
  EXPECT_NE(identify::check(r).find("no excitation"), std::string::npos);
  r = ok;
  r.duty.back() = 0.3;  // after the last sample: still no excitation
  std::fill(r.duty.begin(), r.duty.end() - 1, r.duty_before);
  EXPECT_NE(identify::check(r).find("no excitation"), std::string::npos);
}

// ---- The command line ---------------------------------------------------------------------------

// Writes ldm-sim's CSV `text` with noise of sigma on x_m (12 significant digits, as ldm-sim).
std::string with_noise(const std::string& text, double sigma, std::uint64_t seed) {
  std::istringstream in(text);
  std::string line, out;
  std::getline(in, line);
  out += line + "\n";
  Gauss g(seed);
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    double t, x, v, d, i;
    EXPECT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf", &t, &x, &v, &d, &i), 5) << line;
    char row[200];
    std::snprintf(row, sizeof row, "%.12g,%.12g,%.12g,%.12g,%.12g\n", t, x + sigma * g.next(), v, d, i);
    out += row;
  }
  return out;
}

double recorded_range(const std::string& csv) {
  identify::Recording r;
  EXPECT_EQ(identify::parse_csv(csv, r), "");
  const auto [lo, hi] = std::minmax_element(r.x_m.begin(), r.x_m.end());
  return *hi - *lo;
}

nlohmann::json identify_json(const std::filesystem::path& csv, std::vector<std::string> extra = {}) {
  std::vector<std::string> args{"identify", csv.string(), "--json"};
  args.insert(args.end(), extra.begin(), extra.end());
  const CliResult r = run_sim(args);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");
  const auto j = nlohmann::json::parse(r.out, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << r.out;
  return j;
}

struct Errors {
  double omega_pct, zeta_abs, gain_pct;
  bool omega_covered, zeta_covered, gain_covered;
};

// coverage_claimed: the case's intervals must cover the truth (its figures' limit 1), else
// they are reported only.
Errors report(const std::string& name, const nlohmann::json& j, const Truth& t, bool coverage_claimed) {
  Errors e{};
  const auto covered = [&](const char* key, double truth) {
    return j[key][0].get<double>() <= truth && truth <= j[key][1].get<double>();
  };
  e.omega_pct = 100.0 * (j["omega_rad_s"].get<double>() / t.omega_rad_s - 1.0);
  e.zeta_abs = j["zeta"].get<double>() - t.zeta;
  e.gain_pct = 100.0 * (j["gain_m_per_duty"].get<double>() / t.gain_m_per_duty - 1.0);
  e.omega_covered = covered("omega_rad_s_interval", t.omega_rad_s);
  e.zeta_covered = covered("zeta_interval", t.zeta);
  e.gain_covered = covered("gain_m_per_duty_interval", t.gain_m_per_duty);
  const std::pair<const char*, bool> covers[] = {{"_omega_covered", e.omega_covered},
                                                 {"_zeta_covered", e.zeta_covered},
                                                 {"_gain_covered", e.gain_covered}};
  for (const auto& [suffix, value] : covers) {
    if (coverage_claimed) {
      figure(name + suffix, value, "", 1.0);
      EXPECT_TRUE(value) << name << suffix;
    } else {
      figure(name + suffix, value, "");
    }
  }
  std::printf(
      "%s: omega %.6g rad/s (true %.6g, stderr %.3g, interval %.6g..%.6g), zeta %.6g (true %.6g, stderr "
      "%.3g, "
      "interval %.6g..%.6g), gain %.6g m/duty (true %.6g, stderr %.3g, interval %.6g..%.6g), offset %.3g m, "
      "rms residual %.3g m, lag-1 %.3f, n %d, coil tau %.4g s (stderr %.3g, kept %d, F %.4g)\n",
      name.c_str(), j["omega_rad_s"].get<double>(), t.omega_rad_s, j["omega_rad_s_stderr"].get<double>(),
      j["omega_rad_s_interval"][0].get<double>(), j["omega_rad_s_interval"][1].get<double>(),
      j["zeta"].get<double>(), t.zeta, j["zeta_stderr"].get<double>(), j["zeta_interval"][0].get<double>(),
      j["zeta_interval"][1].get<double>(), j["gain_m_per_duty"].get<double>(), t.gain_m_per_duty,
      j["gain_m_per_duty_stderr"].get<double>(), j["gain_m_per_duty_interval"][0].get<double>(),
      j["gain_m_per_duty_interval"][1].get<double>(), j["offset_m"].get<double>(),
      j["rms_residual_m"].get<double>(), j["residual_lag1"].get<double>(), j["n"].get<int>(),
      j["coil_tau_s"].get<double>(), j["coil_tau_s_stderr"].get<double>(), j["coil_lag"].get<bool>() ? 1 : 0,
      j["coil_lag_f"].get<double>());
  return e;
}

// Records `flags` with ldm-sim --csv, adds the noise, identifies; the figures against the truth.
struct CliCase {
  const char* name;
  std::vector<std::string> flags;
  host::PlantParams plant;
  std::uint64_t seed;  // of the noise: one per case, so that the cases are independent draws
  bool coverage_claimed;
};

Errors run_case(const CliCase& c, TempDir& dir, nlohmann::json& j) {
  std::vector<std::string> args = c.flags;
  args.insert(args.end(), {"--csv", (dir / "clean.csv").string()});
  const CliResult rec = run_sim(args);
  EXPECT_EQ(rec.status, 0) << rec.err;
  const std::string clean = read_text(dir / "clean.csv");
  const double range = recorded_range(clean);
  write_text(dir / "noisy.csv", with_noise(clean, 0.01 * range, c.seed));
  j = identify_json(dir / "noisy.csv");
  return report(c.name, j, truth_of(c.plant), c.coverage_claimed);
}

std::vector<std::string> concat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

TEST(IdentifyCli, IdealDefaultPlant) {
  TempDir dir;
  nlohmann::json j;
  const Errors e =
      run_case({"ideal", concat({"--target-mm", "5"}, kIdealFlags), ideal_default(), 1, true}, dir, j);
  figure("ideal_omega_err", std::fabs(e.omega_pct), "%", 0.5);
  figure("ideal_zeta_err", std::fabs(e.zeta_abs), "", 0.02);
  figure("ideal_gain_err", std::fabs(e.gain_pct), "%", 0.5);
  EXPECT_LE(std::fabs(e.omega_pct), 0.5);
  EXPECT_LE(std::fabs(e.zeta_abs), 0.02);
  EXPECT_LE(std::fabs(e.gain_pct), 0.5);
  EXPECT_TRUE(j["residuals_white"].get<bool>());
  // No coil: no lag kept (tau 0), or one far below the default coil's L / R = 0.56 ms.
  figure("ideal_coil_tau", j["coil_tau_s"].get<double>(), "s", 5e-5);
  EXPECT_LE(j["coil_tau_s"].get<double>(), 5e-5);
}

TEST(IdentifyCli, LightlyDampedPlant) {
  TempDir dir;
  nlohmann::json j;
  // A step and a step back, each left to ring (zeta 0.05 rings for about 0.2 s).
  const Errors e = run_case({"light", concat(kLightFlags, {"--stages", "50:250,25", "--duration-ms", "500"}),
                             light_plant(), 2, true},
                            dir, j);
  figure("light_omega_err", std::fabs(e.omega_pct), "%", 0.5);
  figure("light_zeta_err", std::fabs(e.zeta_abs), "", 0.02);
  figure("light_gain_err", std::fabs(e.gain_pct), "%", 0.5);
  EXPECT_LE(std::fabs(e.omega_pct), 0.5);
  EXPECT_LE(std::fabs(e.zeta_abs), 0.02);
  EXPECT_LE(std::fabs(e.gain_pct), 0.5);
  EXPECT_TRUE(j["residuals_white"].get<bool>());
  figure("light_coil_tau", j["coil_tau_s"].get<double>(), "s", 5e-5);
  EXPECT_LE(j["coil_tau_s"].get<double>(), 5e-5);
  // The optimal move of the firmware (which leaves no ringing) identifies it too.
  nlohmann::json jm;
  const Errors m =
      run_case({"light_move", concat(kLightFlags, {"--target-mm", "5"}), light_plant(), 3, false}, dir, jm);
  figure("light_move_omega_err", std::fabs(m.omega_pct), "%", 0.5);
  figure("light_move_zeta_err", std::fabs(m.zeta_abs), "", 0.02);
  figure("light_move_gain_err", std::fabs(m.gain_pct), "%", 0.5);
  EXPECT_LE(std::fabs(m.omega_pct), 0.5);
  EXPECT_LE(std::fabs(m.zeta_abs), 0.02);
  EXPECT_LE(std::fabs(m.gain_pct), 0.5);
}

// The full model the simulator runs by default: the coil's inductance (L/R = 0.56 ms) lags the
// force, which the fitted lag takes up (a second-order model could only take it up in omega and,
// with the offset, the gain: -1.4 % and +1.7 % before the lag was fitted); the back-EMF's current
// through the inductance leaves omega and zeta slightly high (+0.09 %, +0.0008: not identifiable,
// see identify.hpp). Stiction holds the coil up to friction / k = 0.12 mm off its rest position,
// which biases the gain by about -0.5 % (noise-free -0.50 %; over 40 noise draws -0.51 % +- 0.16
// %, at most 0.87 %): the claim of 0.5 % holds for omega and zeta, not for the gain, whose limit
// below is the measured bias with a margin, named as such. The intervals do not cover the truth
// (over 40 draws about 70 % for omega, 88 % for zeta, 8 % for the gain), and the residuals are
// white at this noise, so the whiteness check does not see the friction's bias: figures
// printed, not claimed.
TEST(IdentifyCli, FullDefaultPlant) {
  TempDir dir;
  nlohmann::json j;
  const Errors e = run_case({"full", {"--target-mm", "5"}, host::default_plant(), 4, false}, dir, j);
  figure("full_omega_err", std::fabs(e.omega_pct), "%", 0.5);
  figure("full_zeta_err", std::fabs(e.zeta_abs), "", 0.02);
  figure("full_gain_err", std::fabs(e.gain_pct), "%", 1.0);  // measured (friction), not the claim
  EXPECT_LE(std::fabs(e.omega_pct), 0.5);
  EXPECT_LE(std::fabs(e.zeta_abs), 0.02);
  EXPECT_LE(std::fabs(e.gain_pct), 1.0);
  // The lag is kept, near the coil's L / R.
  const host::PlantParams p = host::default_plant();
  const double tau = p.inductance_h / p.resistance_ohm;
  const double tau_err = 100.0 * std::fabs(j["coil_tau_s"].get<double>() / tau - 1.0);
  figure("full_coil_tau_err", tau_err, "%", 10.0);
  figure("full_coil_tau_stderr", j["coil_tau_s_stderr"].get<double>(), "s");
  figure("full_coil_lag_f", j["coil_lag_f"].get<double>(), "", j["coil_lag_f_limit"].get<double>());
  EXPECT_TRUE(j["coil_lag"].get<bool>());
  EXPECT_LE(tau_err, 10.0);
  figure("full_residual_lag1", j["residual_lag1"].get<double>(), "");
  // The same without the inductance: what is left is the friction's (the lag kept or not).
  nlohmann::json jl;
  host::PlantParams no_l = host::default_plant();
  no_l.inductance_h = 0.0;
  const Errors l = run_case(
      {"full_without_inductance", {"--target-mm", "5", "--inductance", "0"}, no_l, 5, false}, dir, jl);
  figure("full_without_inductance_omega_err", std::fabs(l.omega_pct), "%", 0.5);
  figure("full_without_inductance_zeta_err", std::fabs(l.zeta_abs), "", 0.02);
  figure("full_without_inductance_gain_err", std::fabs(l.gain_pct), "%", 1.0);
  EXPECT_LE(std::fabs(l.omega_pct), 0.5);
  EXPECT_LE(std::fabs(l.zeta_abs), 0.02);
  EXPECT_LE(std::fabs(l.gain_pct), 1.0);
}

// The same plant recorded across the stroke (the optimal move -15 -> +15 mm, 1 % noise of its
// 30 mm): friction's shortfall is then a smaller part of the move, and the claim holds for all
// three: omega within 0.5 %, zeta within 0.02 and the gain within 0.5 % over 10 noise draws. The
// intervals of omega and zeta cover the truth in 9 and 10 of the 10, the gain's in 5: its
// shortfall (about -0.25 %, 2 stderr) is friction's, which the model leaves out. At 1 % noise the dead band
// is not identifiable from such a recording (the model with friction at the true band fits it no
// better than the linear model with the gain taken down), so the tool cannot widen the interval
// by it either: figures printed, not claimed.
TEST(IdentifyCli, FullDefaultPlantAcrossTheStroke) {
  TempDir dir;
  const CliResult rec = run_sim({"--from-mm", "-15", "--target-mm", "15", "--duration-ms", "400", "--csv",
                                 (dir / "clean.csv").string()});
  ASSERT_EQ(rec.status, 0) << rec.err;
  const std::string clean = read_text(dir / "clean.csv");
  const double range = recorded_range(clean);
  const host::PlantParams plant = host::default_plant();
  const Truth t = truth_of(plant);
  // Stiction stops the coil anywhere within friction / stiffness of its rest: the dead band the
  // user measures as half the reversal of a bidirectional approach, here the plant's own.
  const double band_mm = 1e3 * plant.friction_n / plant.stiffness_n_per_m;
  double worst_w = 0.0, worst_z = 0.0, worst_g = 0.0;
  int covered_w = 0, covered_z = 0, covered_g = 0;
  int noise_only_w = 0, noise_only_z = 0, noise_only_g = 0;
  double worst_share_g = 0.0;
  const int draws = 10;
  for (int k = 0; k < draws; ++k) {
    write_text(dir / "noisy.csv", with_noise(clean, 0.01 * range, 100 + static_cast<std::uint64_t>(k)));
    const nlohmann::json j = identify_json(dir / "noisy.csv", {"--dead-band-mm", std::to_string(band_mm)});
    const Errors e = report("full_stroke", j, t, false);
    worst_w = std::max(worst_w, std::fabs(e.omega_pct));
    worst_z = std::max(worst_z, std::fabs(e.zeta_abs));
    worst_g = std::max(worst_g, std::fabs(e.gain_pct));
    covered_w += e.omega_covered;
    covered_z += e.zeta_covered;
    covered_g += e.gain_covered;
    // The intervals without the band's share: the noise's alone.
    const double tq = j["t_quantile"].get<double>();
    const auto noise_covers = [&](const char* key, double truth) {
      return std::fabs(j[key].get<double>() - truth) <= tq * j[std::string(key) + "_stderr"].get<double>();
    };
    noise_only_w += noise_covers("omega_rad_s", t.omega_rad_s);
    noise_only_z += noise_covers("zeta", t.zeta);
    noise_only_g += noise_covers("gain_m_per_duty", t.gain_m_per_duty);
    worst_share_g = std::max(worst_share_g, 100.0 * j["gain_m_per_duty_systematic"].get<double>() /
                                                j["gain_m_per_duty"].get<double>());
    EXPECT_NEAR(j["dead_band_m"].get<double>(), band_mm * 1e-3, 1e-9);
  }
  figure("full_stroke_worst_omega_err", worst_w, "%", 0.5);
  figure("full_stroke_worst_zeta_err", worst_z, "", 0.02);
  figure("full_stroke_worst_gain_err", worst_g, "%", 0.5);
  // With the dead band's share the intervals cover the truth; the noise's alone miss the gain's
  // friction bias about half the time (printed, not claimed).
  figure("full_stroke_omega_covered_draws", covered_w, "of 10", 9);
  figure("full_stroke_zeta_covered_draws", covered_z, "of 10", 9);
  figure("full_stroke_gain_covered_draws", covered_g, "of 10", 9);
  figure("full_stroke_omega_covered_by_the_noise_alone", noise_only_w, "of 10");
  figure("full_stroke_zeta_covered_by_the_noise_alone", noise_only_z, "of 10");
  figure("full_stroke_gain_covered_by_the_noise_alone", noise_only_g, "of 10");
  figure("full_stroke_gain_dead_band_share", worst_share_g, "%", 1.0);
  EXPECT_LE(worst_w, 0.5);
  EXPECT_LE(worst_z, 0.02);
  EXPECT_LE(worst_g, 0.5);
  EXPECT_GE(covered_w, 9);
  EXPECT_GE(covered_z, 9);
  EXPECT_GE(covered_g, 9);
  // The share is what it must be, not a blanket: under 1 % of the gain for a 30 mm recording.
  EXPECT_LE(worst_share_g, 1.0);
}

TEST(IdentifyCli, TextOutput) {
  TempDir dir;
  ASSERT_EQ(run_sim(concat({"--target-mm", "5", "--csv", (dir / "rec.csv").string()}, kIdealFlags)).status,
            0);
  const CliResult r = run_sim({"identify", (dir / "rec.csv").string()});
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* text : {"omega ", "zeta ", "gain ", "offset ", "stderr", "95 % interval", "RMS residual",
                           "2501 samples every 100 us", "firmware calibration at 100 us ticks"})
    EXPECT_NE(r.out.find(text), std::string::npos) << "lacks '" << text << "':\n" << r.out;
  // The full model: the note that the intervals assume white residuals.
  ASSERT_EQ(run_sim({"--target-mm", "5", "--csv", (dir / "full.csv").string()}).status, 0);
  const CliResult f = run_sim({"identify", (dir / "full.csv").string()});
  ASSERT_EQ(f.status, 0) << f.err;
  EXPECT_NE(f.out.find("note: the residuals are correlated"), std::string::npos) << f.out;
  // Without --dead-band-mm the intervals say they leave friction out; with it, its share.
  EXPECT_NE(f.out.find("note: the intervals are the noise's alone"), std::string::npos) << f.out;
  const CliResult b = run_sim({"identify", (dir / "full.csv").string(), "--dead-band-mm", "0.117"});
  ASSERT_EQ(b.status, 0) << b.err;
  EXPECT_EQ(b.out.find("note: the intervals are the noise's alone"), std::string::npos) << b.out;
  EXPECT_NE(b.out.find("+ the worst shift of a 0.117 mm dead band"), std::string::npos) << b.out;
}

// --out: a plant file ldm-sim --plant runs, calibrated as identified.
TEST(IdentifyCli, PlantFileRoundTrip) {
  TempDir dir;
  ASSERT_EQ(run_sim(concat(kLightFlags, {"--stages", "50:250,25", "--duration-ms", "500", "--csv",
                                         (dir / "clean.csv").string()}))
                .status,
            0);
  const std::string clean = read_text(dir / "clean.csv");
  write_text(dir / "rec.csv", with_noise(clean, 0.01 * recorded_range(clean), 2));
  const nlohmann::json id = identify_json(dir / "rec.csv", {"--out", (dir / "plant.toml").string()});
  const std::string toml = read_text(dir / "plant.toml");
  for (const char* text : {"[plant]", "inductance_h = 0.0", "back_emf_v_s_per_m = 0.0", "friction_n = 0.0",
                           "mass_kg = 0.01", "[identified]", "source_csv = \"rec.csv\"",
                           "omega_rad_s_stderr = ", "coil_tau_s = ", "coil_tau_s_stderr = "})
    EXPECT_NE(toml.find(text), std::string::npos) << "lacks '" << text << "':\n" << toml;
  const CliResult r = run_sim({"--plant", (dir / "plant.toml").string(), "--target-mm", "5", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  const auto& plant = j["plant"];
  const double w = plant["natural_frequency_rad_s"].get<double>();
  const double z = plant["damping_ratio"].get<double>();
  const double g = plant["gain_m_per_duty"].get<double>();
  const double worst =
      std::max({std::fabs(w / id["omega_rad_s"].get<double>() - 1.0), std::fabs(z - id["zeta"].get<double>()),
                std::fabs(g / id["gain_m_per_duty"].get<double>() - 1.0)});
  figure("round_trip_calibration_mismatch", worst, "", 1e-12);
  EXPECT_LE(worst, 1e-12);
  // The calibration the firmware holds for it: identify's report, in the firmware's units.
  ModelSpec spec;
  host::PlantParams p = host::plant_from_dynamics(w, z, g);
  ASSERT_EQ(model_spec_for(p, 100e-6, spec), "");
  EXPECT_EQ(spec.omega_urad_s, id["calibration"]["omega_urad_s"].get<std::uint32_t>());
  EXPECT_EQ(spec.zeta_ppm, id["calibration"]["zeta_ppm"].get<std::uint32_t>());
  EXPECT_EQ(spec.gain_nm_per_duty, id["calibration"]["gain_nm_per_duty"].get<std::int32_t>());
  // The move plays and settles on it (the ideal model: inductance, back-EMF and friction 0).
  EXPECT_TRUE(j["settling_time_s"].is_number()) << r.out;
  // The [identified] table reads back as written, to the bit.
  host::PlantParams read = host::default_plant();
  std::optional<cli::IdentifiedModel> model;
  ASSERT_EQ(cli::read_plant_file((dir / "plant.toml").string(), read, &model), std::nullopt);
  ASSERT_TRUE(model.has_value());
  EXPECT_EQ(model->source_csv, "rec.csv");
  EXPECT_EQ(model->omega_rad_s, id["omega_rad_s"].get<double>());
  EXPECT_EQ(model->omega_rad_s_stderr, id["omega_rad_s_stderr"].get<double>());
  EXPECT_EQ(model->zeta, id["zeta"].get<double>());
  EXPECT_EQ(model->zeta_stderr, id["zeta_stderr"].get<double>());
  EXPECT_EQ(model->gain_m_per_duty, id["gain_m_per_duty"].get<double>());
  EXPECT_EQ(model->gain_m_per_duty_stderr, id["gain_m_per_duty_stderr"].get<double>());
  EXPECT_EQ(model->correlation_omega_zeta, id["correlation"]["omega_zeta"].get<double>());
  EXPECT_EQ(model->samples, id["n"].get<double>());
  EXPECT_EQ(model->coil_tau_s, id["coil_tau_s"].get<double>());
  EXPECT_EQ(model->coil_tau_s_stderr, id["coil_tau_s_stderr"].get<double>());
  EXPECT_EQ(read.natural_frequency_rad_s(), w);
  EXPECT_EQ(read.inductance_h, 0.0);
  EXPECT_EQ(read.friction_n, 0.0);
}

TEST(IdentifyCli, PlantFileIdentifiedTableIsChecked) {
  TempDir dir;
  write_text(dir / "typo.toml", "[plant]\nmass_kg = 0.01\n[identified]\nomega_rad_s = 40\nomgea = 1\n");
  CliResult r = run_sim({"--plant", (dir / "typo.toml").string(), "--target-mm", "5"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("unknown key identified.omgea"), std::string::npos) << r.err;
  write_text(dir / "partial.toml", "[plant]\nmass_kg = 0.01\n[identified]\nomega_rad_s = 40\n");
  r = run_sim({"--plant", (dir / "partial.toml").string(), "--target-mm", "5"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("[identified] lacks omega_rad_s_stderr"), std::string::npos) << r.err;
  // A file written before the coil's lag was identified: no coil_tau_s keys, read as tau 0.
  write_text(dir / "old.toml",
             "[plant]\nmass_kg = 0.01\n[identified]\nomega_rad_s = 40\nomega_rad_s_stderr = 0.1\nzeta = 0.5\n"
             "zeta_stderr = 0.01\ngain_m_per_duty = 0.01\ngain_m_per_duty_stderr = 1e-5\n");
  host::PlantParams old_plant = host::default_plant();
  std::optional<cli::IdentifiedModel> old;
  ASSERT_EQ(cli::read_plant_file((dir / "old.toml").string(), old_plant, &old), std::nullopt);
  ASSERT_TRUE(old.has_value());
  EXPECT_EQ(old->coil_tau_s, 0.0);
  EXPECT_EQ(old->coil_tau_s_stderr, 0.0);
  write_text(dir / "negative.toml", "[plant]\nmass_kg = 0.01\n[identified]\ncoil_tau_s = -1\n");
  r = run_sim({"--plant", (dir / "negative.toml").string(), "--target-mm", "5"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("identified.coil_tau_s: must be a finite number >= 0"), std::string::npos) << r.err;
  // omega and zeta are > 0: the robust set is a percentage of them.
  for (const char* key : {"omega_rad_s", "zeta"}) {
    write_text(dir / "zero.toml", std::string("[plant]\nmass_kg = 0.01\n[identified]\n") + key + " = 0.0\n");
    r = run_sim({"--plant", (dir / "zero.toml").string(), "--target-mm", "5"});
    EXPECT_EQ(r.status, 2);
    EXPECT_NE(r.err.find(std::string("identified.") + key + ": must be a finite number > 0 (got 0)"),
              std::string::npos)
        << r.err;
  }
  write_text(dir / "other.toml", "[plant]\nmass_kg = 0.01\n[other]\nx = 1\n");
  r = run_sim({"--plant", (dir / "other.toml").string(), "--target-mm", "5"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("unknown top-level key 'other'"), std::string::npos) << r.err;
}

TEST(IdentifyCli, Help) {
  const CliResult r = run_sim({"identify", "--help"});
  EXPECT_EQ(r.status, 0) << r.err;
  for (const char* text : {"Levenberg-Marquardt", "t_s,x_m,v_mps,duty,current_a", "ARX", "(J^T J)^-1",
                           "interval ending at its t_s", "--out", "--tick-us", "--json"})
    EXPECT_NE(r.out.find(text), std::string::npos) << "lacks '" << text << "':\n" << r.out;
  EXPECT_NE(run_sim({"--help"}).out.find("identify"), std::string::npos);
}

// ---- Bad input and failed fits ------------------------------------------------------------------

struct BadCsv {
  const char* name;
  const char* mentions;
  int status;
};

// A valid recording's text, edited by each case.
std::string good_csv() {
  std::string out = "t_s,x_m,v_mps,duty,current_a\n";
  const std::vector<double> duty(200, 0.3);
  const auto x = identify::simulate(40.0, 0.5, 0.05, 0.0, 1e-3, 0.0, duty, 200);
  for (std::size_t k = 0; k < 200; ++k) {
    char row[160];
    std::snprintf(row, sizeof row, "%.12g,%.12g,0,%.12g,0\n", static_cast<double>(k) * 1e-3, x[k],
                  k == 0 ? 0.0 : 0.3);
    out += row;
  }
  return out;
}

std::string replace_line(const std::string& text, std::size_t line, const std::string& with) {
  std::istringstream in(text);
  std::string l, out;
  for (std::size_t n = 1; std::getline(in, l); ++n) out += (n == line ? with : l) + "\n";
  return out;
}

std::string first_lines(const std::string& text, std::size_t lines) {
  std::size_t end = 0;
  for (std::size_t n = 0; n < lines && end != std::string::npos; ++n) {
    end = text.find('\n', end);
    if (end != std::string::npos) ++end;
  }
  return text.substr(0, end);
}

std::string edited(const std::string& name) {
  const std::string good = good_csv();
  if (name == "MissingColumn") return replace_line(good, 1, "t_s,position,v_mps,duty,current_a");
  if (name == "NaN") return replace_line(good, 30, "0.028,nan,0,0.3,0");
  if (name == "Infinite") return replace_line(good, 30, "0.028,0.001,0,inf,0");
  if (name == "NotANumber") return replace_line(good, 30, "0.028,abc,0,0.3,0");
  if (name == "NonIncreasingTime") return replace_line(good, 30, "0.027,0.001,0,0.3,0");
  if (name == "NonUniformTime") return replace_line(good, 30, "0.0281,0.001,0,0.3,0");
  if (name == "FieldCount") return replace_line(good, 30, "0.028,0.001,0,0.3");
  if (name == "OneField") return replace_line(good, 30, "0.028");
  if (name == "TooShort") return first_lines(good, 41);  // the header and 40 samples
  if (name == "ConstantDuty") {
    std::string out = "t_s,x_m,duty\n";
    for (int k = 0; k < 100; ++k) out += std::to_string(k * 1e-3) + ",0.001,0.2\n";
    return out;
  }
  if (name == "Empty") return "";
  return good;
}

class RejectsBadRecording : public testing::TestWithParam<BadCsv> {};

TEST_P(RejectsBadRecording, OneLineAndNothingWritten) {
  const BadCsv& c = GetParam();
  TempDir dir;
  write_text(dir / "rec.csv", edited(c.name));
  const CliResult r =
      run_sim({"identify", (dir / "rec.csv").string(), "--out", (dir / "plant.toml").string()});
  EXPECT_EQ(r.status, c.status) << r.err;
  EXPECT_EQ(line_count(r.err), 1) << r.err;
  EXPECT_EQ(r.err.rfind("ldm-sim: identify: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find(c.mentions), std::string::npos) << "should mention '" << c.mentions << "': " << r.err;
  EXPECT_EQ(r.out, "");
  EXPECT_FALSE(std::filesystem::exists(dir / "plant.toml"));
}

const BadCsv kBadCsvs[] = {
    {"MissingColumn", "no column 'x_m'", 2},
    {"NaN", "line 30: x_m 'nan' is not a finite number", 2},
    {"Infinite", "line 30: duty 'inf' is not a finite number", 2},
    {"NotANumber", "line 30: x_m 'abc' is not a number", 2},
    {"NonIncreasingTime", "line 30: t_s 0.027 is not after", 2},
    {"NonUniformTime", "line 30: t_s 0.0281 is off the uniform grid", 2},
    {"FieldCount", "line 30: 4 fields, the header has 5", 2},
    {"OneField", "line 30: 1 field, the header has 5", 2},
    {"TooShort", "40 samples, at least 50 needed", 2},
    {"ConstantDuty", "the duty is constant", 2},
    {"Empty", "empty file", 2},
};

std::string bad_csv_name(const testing::TestParamInfo<BadCsv>& param) { return param.param.name; }

INSTANTIATE_TEST_SUITE_P(IdentifyCli, RejectsBadRecording, testing::ValuesIn(kBadCsvs), bad_csv_name);

TEST(IdentifyCli, GoodCsvOfTheBadInputTestsIsAccepted) {
  TempDir dir;
  write_text(dir / "rec.csv", good_csv());
  const nlohmann::json j = identify_json(dir / "rec.csv");
  EXPECT_NEAR(j["omega_rad_s"].get<double>(), 40.0, 1e-6);
  EXPECT_NEAR(j["zeta"].get<double>(), 0.5, 1e-8);
  // Samples 1 ms apart: a valid tick, so the calibration is checked and reported at 1000 us.
  EXPECT_EQ(j["calibration"]["tick_us"].get<int>(), 1000);
}

TEST(IdentifyCli, FileProblemsAndOptions) {
  TempDir dir;
  CliResult r = run_sim({"identify", (dir / "missing.csv").string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("cannot open"), std::string::npos) << r.err;
  r = run_sim({"identify", dir.path().string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("is a directory"), std::string::npos) << r.err;
  r = run_sim({"identify"});
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(line_count(r.err), 1) << r.err;
  write_text(dir / "rec.csv", good_csv());
  r = run_sim({"identify", (dir / "rec.csv").string(), "--tick-us", "12.5"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--tick-us"), std::string::npos) << r.err;
  r = run_sim({"--mass", "1", "identify", (dir / "rec.csv").string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("identify: --mass does not apply"), std::string::npos) << r.err;
  r = run_sim({"identify", (dir / "rec.csv").string(), "--out", (dir / "no-such-dir" / "p.toml").string()});
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("--out: cannot write"), std::string::npos) << r.err;
  for (const char* bad : {"-0.1", "nan", "x", "2000"}) {
    r = run_sim({"identify", (dir / "rec.csv").string(), "--dead-band-mm", bad});
    EXPECT_EQ(r.status, 2) << bad;
    EXPECT_EQ(line_count(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("--dead-band-mm"), std::string::npos) << r.err;
  }
  r = run_sim({"identify", (dir / "rec.csv").string(), "--signal", "current", "--supply", "12",
               "--dead-band-mm", "0.1"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--dead-band-mm applies to --signal position only"), std::string::npos) << r.err;
}

// --dead-band-mm goes into --out's [identified] table, and --profile robust's set takes it in.
TEST(IdentifyCli, DeadBandInThePlantFileAndTheRobustSet) {
  TempDir dir;
  write_text(dir / "rec.csv", good_csv());
  const nlohmann::json plain = identify_json(dir / "rec.csv", {"--out", (dir / "plain.toml").string()});
  const nlohmann::json banded =
      identify_json(dir / "rec.csv", {"--dead-band-mm", "0.05", "--out", (dir / "banded.toml").string()});
  EXPECT_EQ(plain["gain_m_per_duty_systematic"].get<double>(), 0.0);
  EXPECT_GT(banded["gain_m_per_duty_systematic"].get<double>(), 0.0);
  EXPECT_EQ(plain["omega_rad_s"].get<double>(), banded["omega_rad_s"].get<double>());  // the fit is the same
  const std::string toml = read_text(dir / "banded.toml");
  for (const char* text : {"dead_band_m = 5", "gain_m_per_duty_systematic = ", "omega_rad_s_systematic = "})
    EXPECT_NE(toml.find(text), std::string::npos) << "lacks '" << text << "':\n" << toml;
  // The robust set: the plant file's intervals with the band's share, relative, in %.
  const CliResult r = run_sim(
      {"--plant", (dir / "banded.toml").string(), "--profile", "robust", "--target-mm", "5", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  const double pct = j["robust"]["omega_pct"].get<double>();
  const double w = banded["omega_rad_s"].get<double>();
  const double noise_pct =
      100.0 * banded["t_quantile"].get<double>() * banded["omega_rad_s_stderr"].get<double>() / w;
  const double expected = noise_pct + 100.0 * banded["omega_rad_s_systematic"].get<double>() / w;
  figure("robust_set_omega_pct_noise_alone", noise_pct, "%");
  figure("robust_set_omega_pct_with_band", pct, "%", expected);
  EXPECT_NEAR(pct, expected, 1e-9 * expected);
  EXPECT_GT(pct, 2.0 * noise_pct);
}

// A fit outside the firmware's range (omega 5..500 rad/s): exit 1 with the reason.
TEST(IdentifyCli, FitOutsideTheFirmwaresRange) {
  TempDir dir;
  std::string csv = "t_s,x_m,duty\n";
  std::vector<double> duty(3000, 0.3);
  const auto x = identify::simulate(2.0, 0.3, 0.05, 0.0, 1e-3, 0.0, duty, duty.size());
  for (std::size_t k = 0; k < duty.size(); ++k) {
    char row[120];
    std::snprintf(row, sizeof row, "%.12g,%.12g,%.12g\n", static_cast<double>(k) * 1e-3, x[k],
                  k == 0 ? 0.0 : 0.3);
    csv += row;
  }
  write_text(dir / "slow.csv", csv);
  const CliResult r =
      run_sim({"identify", (dir / "slow.csv").string(), "--out", (dir / "plant.toml").string()});
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_EQ(line_count(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("outside the firmware's 5..500 rad/s"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "plant.toml"));
}

}  // namespace
}  // namespace ldm::sim::test