// Step-response metrics (rise, settling, overshoot, reverse movement, steady-state error) of one
// sampled move, in the conventions documented in metrics.hpp.
#include "ldm/host/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

namespace ldm::host {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Time at which the straight line between two samples reaches `level` (the samples bracket it).
double crossing_time_s(double t_a, double y_a, double t_b, double y_b, double level) {
  if (y_b == y_a) return t_b;
  return t_a + (t_b - t_a) * (level - y_a) / (y_b - y_a);
}

// The counted samples, normalised by the signed move so that a downward move looks like an
// upward one (0 at the start, 1 on target).
struct Normalised {
  std::span<const double> t_s;
  std::vector<double> y;
  std::size_t size() const { return y.size(); }
};

// First time the normalised response reaches `level`, interpolated; NaN if it never does.
double first_crossing_s(const Normalised& r, double level) {
  const double* y = r.y.data();
  for (std::size_t i = 0; i < r.size(); ++i) {
    if (y[i] >= level) {
      // The first counted sample has no predecessor to interpolate with.
      if (i == 0) return r.t_s[0];
      return crossing_time_s(r.t_s[i - 1], y[i - 1], r.t_s[i], y[i], level);
    }
  }
  return kNaN;
}

StepMetrics undefined_metrics() { return {kNaN, kNaN, kNaN, kNaN, kNaN}; }

}  // namespace

StepMetrics step_metrics(std::span<const double> t_s, std::span<const double> x_m, double t0_s,
                         double start_m, double target_m, double band) {
  const std::size_t n = std::min(t_s.size(), x_m.size());
  const double move_m = target_m - start_m;
  // Only samples at or after the command count.
  std::size_t first = 0;
  while (first < n && t_s[first] < t0_s) ++first;
  if (first == n || move_m == 0.0) return undefined_metrics();
  Normalised r{t_s.subspan(first, n - first), std::vector<double>(n - first)};
  for (std::size_t i = first; i < n; ++i) r.y[i - first] = (x_m[i] - start_m) / move_m;
  const std::size_t count = r.size();
  const double* y = r.y.data();

  StepMetrics m;
  m.rise_time_s = first_crossing_s(r, 0.9) - first_crossing_s(r, 0.1);  // NaN if never 90 %

  // Settling: the last sample outside the band, then the interpolated instant it re-enters.
  std::size_t last_out = count;
  for (std::size_t i = count; i-- > 0;) {
    if (std::abs(y[i] - 1.0) > band) {
      last_out = i;
      break;
    }
  }
  if (last_out == count) {
    m.settling_time_s = 0.0;
  } else if (last_out + 1 == count) {
    m.settling_time_s = kNaN;  // still outside the band at the end of the run
  } else {
    const double y_out = y[last_out];
    const double edge = y_out > 1.0 ? 1.0 + band : 1.0 - band;
    m.settling_time_s =
        crossing_time_s(r.t_s[last_out], y_out, r.t_s[last_out + 1], y[last_out + 1], edge) - t0_s;
  }

  double peak = -std::numeric_limits<double>::infinity();
  double reverse = 0.0;
  double furthest = 0.0;  // furthest forward point so far, starting from the start position
  for (std::size_t i = 0; i < count; ++i) {
    const double yi = y[i];
    peak = std::max(peak, yi);
    furthest = std::max(furthest, yi);
    // Backward motion only counts once the response has moved forward, and only relative to
    // the target once it has been passed (coming back from an overshoot is not a reversal).
    if (furthest > 0.0) reverse = std::max(reverse, std::min(furthest, 1.0) - yi);
  }
  m.overshoot_pct = 100.0 * std::max(0.0, peak - 1.0);
  m.reverse_pct = 100.0 * reverse;
  m.steady_state_error_pct = 100.0 * std::abs(y[count - 1] - 1.0);
  return m;
}

}  // namespace ldm::host
