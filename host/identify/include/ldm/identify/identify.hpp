// Identification of the drive's second-order model from a recorded position response (a
// commissioning run with a position sensor): natural frequency omega, damping ratio zeta and gain
// (rest position per unit duty), with standard errors and ~95 % intervals; and, when the data
// support it, the lag tau of the coil's current behind the duty.
//
// Model: x'' + 2 zeta w x' + w^2 x = w^2 g i, tau i' = u - i (the force follows the duty u through
// the coil's first-order lag; tau = 0 is the second-order model i = u), the duty u held over each
// sample interval (a zero-order hold), the coil at rest before the first sample, held there by
// the duty before it (i = u); the sensor reads x + offset (its zero is arbitrary, so the offset is
// fitted too). For a coil, tau = L / R. The back-EMF's current, -Ke v / R through the same lag,
// is not a separate term: with it the response's transfer function has the same four
// coefficients (g and those of s, s^2, s^3), so the data cannot tell it from the lag model's
// (omega, zeta, tau); the lag model takes it up as a slightly higher omega and zeta, by about
// tau Kf Ke / (2 R m) relative (0.09 % on the default plant).
// Method: output-error nonlinear least squares on the exact ZOH discrete model (the one-interval
// matrix exponential; the Jacobian from its derivatives, Van Loan's block exponential),
// Levenberg-Marquardt over (omega, zeta, gain, offset), then over (omega, zeta, gain, offset, tau)
// from that fit with tau from 0 (bounded: 0 <= tau <= 1 / omega). Starts: linear ARX fits
// x[k+1] = a1 x[k] + a2 x[k-1] + b1 u[k] + b2 u[k-1] + c on the samples and on every 2nd, 4th, ...
// sample (their discrete poles give omega and zeta), and a coarse grid over the firmware's range;
// for any (omega, zeta) the gain and the offset enter linearly and are solved for. The best few
// starts by residual are refined and the lowest residual wins. The lag is kept when the F-test of
// the extra parameter rejects tau = 0 at 5 % (Fit::coil_lag_f), else tau = 0.
// Uncertainty: cov = s^2 (J^T J)^-1, s^2 = RSS / (n - p) for the p parameters fitted (4, or 5
// with the lag); intervals value -+ t(0.975, n - p) x stderr. They assume white residuals (independent sensor
// noise, a model that fits); the lag-1 autocorrelation of the residuals is reported to tell when they are
// not.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace ldm::identify {

// A recording at uniformly spaced times t_s[k]: the measured position x_m[k] and the duty
// duty[k] held over [t_k, t_k+1) (the last one acts after the recording: it is not used). Before
// t_0 the coil was at rest, held there by duty_before.
struct Recording {
  std::vector<double> t_s;
  std::vector<double> duty;
  std::vector<double> x_m;
  double duty_before = 0.0;
  // Read from a CSV: the file line of sample 0, so that messages name lines (0: they name samples).
  std::size_t first_line = 0;
};

// What the fit checks its input and its result against.
struct Options {
  std::size_t min_samples = 50;
  // Each t_k may be off the uniform grid t_0 + k h (h = (t_last - t_0) / (n - 1)) by this
  // fraction of the time scale max(|t_0|, |t_last|): rounding, not jitter or a gap.
  double time_tolerance = 1e-9;
  double omega_min_rad_s = 5.0;  // the firmware's model range (ldm::ModelSpec)
  double omega_max_rad_s = 500.0;
  double zeta_min = 0.0;
  double zeta_max = 1.5;
  int max_iterations = 200;  // of each Levenberg-Marquardt run
  // The half-width B of the friction's dead band, in m: stiction stops the coil anywhere within
  // +-B of the rest the model gives (B = friction / stiffness for Coulomb friction). Half the
  // difference between the rests of one duty approached from below and from above (the reversal
  // error of a bidirectional approach) measures it. The estimates' intervals then include the
  // worst shift such offsets, one per stretch of constant duty, can give (Estimate::systematic;
  // the first order of the fit's response to them). 0: the intervals are the noise's alone.
  double dead_band_m = 0.0;
  // Fit the coil's lag tau too (kept when the F-test supports it); false: the second-order
  // model only (tau = 0).
  bool fit_coil_lag = true;
};

// One parameter: its estimate, standard error and ~95 % interval value -+ (t x std_error +
// systematic).
struct Estimate {
  double value = 0.0;
  double std_error = 0.0;
  double low = 0.0;
  double high = 0.0;
  // The worst shift a friction dead band of Options::dead_band_m can give the estimate (0 without
  // one); the interval includes it.
  double systematic = 0.0;
};

// The parameters in the order of Fit::correlation.
enum Parameter : std::size_t { omega = 0, zeta = 1, gain = 2, offset = 3, coil_tau = 4 };
inline constexpr std::size_t kParameters = 5;

struct Fit {
  Estimate omega_rad_s, zeta, gain_m_per_duty, offset_m;
  // The coil's lag: with coil_lag its estimate (> 0); else 0 with a 0 standard error (not fitted).
  Estimate coil_tau_s;
  bool coil_lag = false;
  std::size_t parameters = 4;  // fitted: 4, or 5 with the lag
  // The F-test of the lag: (RSS_2 - RSS_3) / (RSS_3 / (n - 5)) and its 5 % limit t(0.975, n - 5)^2
  // (both 0 when the lag fit left tau at 0 or found no lower residual), and the tau it tested.
  double coil_lag_f = 0.0;
  double coil_lag_f_limit = 0.0;
  double coil_lag_tested_s = 0.0;
  double second_order_rms_residual_m = 0.0;  // sqrt(RSS / n) of the fit without the lag
  // Of the estimates; tau's row and column are 0 when the lag is not kept.
  std::array<std::array<double, kParameters>, kParameters> correlation{};
  std::size_t samples = 0;
  double sample_interval_s = 0.0;
  double rms_residual_m = 0.0;  // sqrt(RSS / n)
  double sigma_m = 0.0;         // sqrt(RSS / (n - p)): the noise the standard errors assume
  double t_quantile = 0.0;      // Student's t(0.975, n - p): the intervals' half-width per stderr
  // Lag-1 autocorrelation of the residuals: about 0 -+ 1/sqrt(n) when they are white; far from 0
  // the model misses part of the response (or the noise is coloured) and the intervals are too
  // narrow, by about sqrt((1 + r) / (1 - r)) for residuals like an AR(1) process.
  double residual_lag1 = 0.0;
  // 100 (1 - |residuals| / |x - mean x|): how much of the response the model explains (100 %
  // for a perfect fit), as MATLAB's compare() reports it.
  double fit_pct = 0.0;
  int iterations = 0;  // of the winning Levenberg-Marquardt run
  std::string start;   // where the winning run started: "ARX on every 4th sample" or "grid"
  // The ARX fit of the best residual among its decimations: its omega, zeta and decimation
  // (0 when no decimation gave stable poles in range).
  double arx_omega_rad_s = 0.0;
  double arx_zeta = 0.0;
  std::size_t arx_decimation = 0;
};

enum class Failure {
  none,
  bad_input,          // the recording cannot be identified from (columns, values, time, length, excitation)
  no_fit,             // the fit did not converge, or its result is outside the firmware's range
  too_little_signal,  // the current: the back-EMF too small to pin the resonance down (current.hpp)
};

struct Result {
  Fit fit;
  Failure failure = Failure::none;
  std::string error;  // one line naming the problem
  bool ok() const { return failure == Failure::none; }
};

// The recording's problem (sizes, non-finite values, time not increasing or not uniform, too
// few samples, constant duty), or an empty string.
std::string check(const Recording& recording, const Options& options = {});

// Identifies the model from the recording (check() first: a bad input is Failure::bad_input).
Result identify(const Recording& recording, const Options& options = {});

// The model's response at n samples h apart: at rest at offset + gain duty_before, then duty[k]
// held over [t_k, t_k+1) (duty needs at least n - 1 values), the force lagging by coil_tau_s >= 0.
std::vector<double> simulate(double omega_rad_s, double zeta, double gain_m_per_duty, double offset_m,
                             double h_s, double duty_before, const std::vector<double>& duty, std::size_t n,
                             double coil_tau_s = 0.0);

// ldm-sim's CSV (as `ldm-sim --csv` writes it): a header naming the columns, t_s, x_m and duty
// located by name (others, such as v_mps and current_a, ignored), one sample per line. The duty
// of a line is the one applied during the interval ending at its t_s, so the first line's is the
// duty that held the coil before the recording, and line k + 1's is the Recording's duty[k].
// Returns an empty string, or the problem naming the line (missing column, a field that is not
// a finite number, a line with another number of fields than the header).
std::string parse_csv(std::string_view text, Recording& out);

// Student's t quantile t(0.975, dof) (two-sided 95 %), within 1e-5 for dof >= 10.
double t975(double dof);

}  // namespace ldm::identify
