// Step-response metrics in the conventions of MATLAB's stepinfo, for one move.
#pragma once

#include <span>

namespace ldm::host {

// All percentages are of the move |target - start|.
//  rise_time_s: from the first 10 % crossing to the first 90 % crossing (linear interpolation).
//  settling_time_s: from the move's command time to the last exit from the +-2 % band around
//    the target (so the response stays inside to the end of the run); 0 if it never leaves.
//  overshoot_pct: largest excursion beyond the target.
//  reverse_pct: largest backward excursion after the first forward motion, measured from the
//    furthest point reached so far (capped at the target, so returning from an overshoot to the
//    target does not count, but undershooting after it does).
//  steady_state_error_pct: |x(end) - target| at the last sample.
// A figure that the run does not define is NaN: rise when 90 % is never reached, settling when
// the last sample is still outside the band (all of them when no sample is at or after t0).
struct StepMetrics {
  double rise_time_s = 0.0;
  double settling_time_s = 0.0;
  double overshoot_pct = 0.0;
  double reverse_pct = 0.0;
  double steady_state_error_pct = 0.0;
};

// t_s and x_m are samples of one run; only samples at t >= t0_s count. start_m is the position
// at the command time, target_m the commanded target (start != target).
StepMetrics step_metrics(std::span<const double> t_s, std::span<const double> x_m, double t0_s,
                         double start_m, double target_m, double band = 0.02);

}  // namespace ldm::host
