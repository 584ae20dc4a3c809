// The plant's static duty-to-position curve: exactly (the force balance at rest) and as a user
// measures it (the full model held at each duty until it stops moving).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "ldm/host/plant.hpp"
#include "plant_checks.hpp"

namespace ldm::host {
namespace {

std::string format_value(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", value);
  return text;
}

void require_duty(double duty) {
  if (!std::isfinite(duty) || duty < -1.0 || duty > 1.0)
    throw std::invalid_argument("static curve: duty must be in [-1, 1] (got " + format_value(duty) + ")");
}

}  // namespace

double static_rest_m(const PlantParams& p, double duty) {
  detail::require_valid(p);
  require_duty(duty);
  const double linear_m = p.gain_m_per_duty() * duty;
  if (p.linear_in_x()) return std::clamp(linear_m, p.stop_low_m, p.stop_high_m);
  // The net force at rest, F(x) = Kf(x) i - k x - k3 x^3, has the sign of the duty at 0 and the
  // opposite one at gain * u (Kf(x) <= Kf, the spring at least k x): one root between, unless a
  // stop comes first.
  const double current_a = duty * p.supply_v / p.resistance_ohm;
  const auto force = [&](double x) { return p.force_constant_at(x) * current_a - p.spring_force_n(x); };
  if (duty == 0.0) return std::clamp(0.0, p.stop_low_m, p.stop_high_m);
  double lo = 0.0;  // force has the duty's sign here
  double hi = std::clamp(linear_m, p.stop_low_m, p.stop_high_m);
  const double sign = duty > 0.0 ? 1.0 : -1.0;
  if (sign * force(hi) > 0.0) return hi;  // pressed against the stop
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (mid == lo || mid == hi) break;
    (sign * force(mid) > 0.0 ? lo : hi) = mid;
  }
  return std::fabs(force(lo)) <= std::fabs(force(hi)) ? lo : hi;
}

std::vector<StaticCurvePoint> measure_static_curve(const PlantParams& params, const FullModelOptions& model,
                                                   std::span<const double> duties,
                                                   const StaticCurveOptions& options) {
  detail::require_valid(params);
  if (!(std::isfinite(options.tick_s) && options.tick_s > 0.0) ||
      !(std::isfinite(options.window_s) && options.window_s >= options.tick_s) ||
      !(std::isfinite(options.tolerance_m) && options.tolerance_m > 0.0) ||
      !(std::isfinite(options.max_s) && options.max_s >= options.window_s))
    throw std::invalid_argument(
        "static curve: the options need tick_s > 0, window_s >= tick_s, tolerance_m > 0 and max_s >= "
        "window_s");
  for (const double duty : duties) require_duty(duty);
  const auto window_ticks = static_cast<long>(std::lround(options.window_s / options.tick_s));
  const auto max_windows = static_cast<long>(std::ceil(options.max_s / options.window_s));
  std::vector<StaticCurvePoint> out;
  out.reserve(duties.size());
  const auto plant = make_full_plant(params, model);
  for (const double duty : duties) {
    plant->reset(PlantState{std::clamp(0.0, params.stop_low_m, params.stop_high_m), 0.0, 0.0});
    bool settled = false;
    for (long w = 0; w < max_windows && !settled; ++w) {
      double lo = plant->state().x_m, hi = lo, sum = 0.0;
      for (long k = 0; k < window_ticks; ++k) {
        plant->advance(options.tick_s, duty);
        const double x = plant->state().x_m;
        lo = std::min(lo, x);
        hi = std::max(hi, x);
        sum += x;
      }
      if (hi - lo <= options.tolerance_m) {
        settled = true;
        out.push_back(StaticCurvePoint{duty, sum / static_cast<double>(window_ticks), plant->time_s()});
      }
    }
    if (!settled)
      throw std::runtime_error("static curve: duty " + format_value(duty * 100.0) +
                               " % still moves by more than " + format_value(options.tolerance_m * 1e9) +
                               " nm per " + format_value(options.window_s * 1e3) + " ms after " +
                               format_value(options.max_s) + " s");
  }
  return out;
}

}  // namespace ldm::host
