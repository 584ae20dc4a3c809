// Identification of the drive's second-order model from a recorded position response (a
// commissioning run with a position sensor): natural frequency omega, damping ratio zeta and gain
// (rest position per unit duty), with standard errors and ~95 % intervals.
//
// Model: x'' + 2 zeta w x' + w^2 x = w^2 g u, the duty u held over each sample interval (a
// zero-order hold), the coil at rest before the first sample, held there by the duty before it;
// the sensor reads x + offset (its zero is arbitrary, so the offset is fitted too).
// Method: output-error nonlinear least squares on the exact ZOH discrete model (the one-interval
// matrix exponential; the Jacobian from its derivatives, Van Loan's block exponential),
// Levenberg-Marquardt over (omega, zeta, gain, offset). Starts: linear ARX fits
// x[k+1] = a1 x[k] + a2 x[k-1] + b1 u[k] + b2 u[k-1] + c on the samples and on every 2nd, 4th, ...
// sample (their discrete poles give omega and zeta), and a coarse grid over the firmware's range;
// for any (omega, zeta) the gain and the offset enter linearly and are solved for. The best few
// starts by residual are refined and the lowest residual wins.
// Uncertainty: cov = s^2 (J^T J)^-1, s^2 = RSS / (n - 4); intervals value -+ t(0.975, n - 4) x
// stderr. They assume white residuals (independent sensor noise, a model that fits); the lag-1
// autocorrelation of the residuals is reported to tell when they are not.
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
};

// One parameter: its estimate, standard error and ~95 % interval value -+ t x std_error.
struct Estimate {
  double value = 0.0;
  double std_error = 0.0;
  double low = 0.0;
  double high = 0.0;
};

// The parameters in the order of Fit::correlation.
enum Parameter : std::size_t { omega = 0, zeta = 1, gain = 2, offset = 3 };
inline constexpr std::size_t kParameters = 4;

struct Fit {
  Estimate omega_rad_s, zeta, gain_m_per_duty, offset_m;
  std::array<std::array<double, kParameters>, kParameters> correlation{};  // of the estimates
  std::size_t samples = 0;
  double sample_interval_s = 0.0;
  double rms_residual_m = 0.0;  // sqrt(RSS / n)
  double sigma_m = 0.0;         // sqrt(RSS / (n - 4)): the noise the standard errors assume
  double t_quantile = 0.0;      // Student's t(0.975, n - 4): the intervals' half-width per stderr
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
  bad_input,  // the recording cannot be identified from (columns, values, time, length, excitation)
  no_fit,     // the fit did not converge, or its result is outside the firmware's range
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
// held over [t_k, t_k+1) (duty needs at least n - 1 values).
std::vector<double> simulate(double omega_rad_s, double zeta, double gain_m_per_duty, double offset_m,
                             double h_s, double duty_before, const std::vector<double>& duty, std::size_t n);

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
