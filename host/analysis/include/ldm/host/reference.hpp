// Double-precision references the firmware is judged against: the exact continuous-time
// bang-bang optimum and the paper's closed-form staged responses (eqs 7, 9, 11, 13).
#pragma once

#include <optional>
#include <span>
#include <string>

namespace ldm::host {

// Second-order model in normalised form: x'' + 2 zeta w x' + w^2 x = w^2 gain u.
struct ModelParams {
  double omega_rad_s = 0.0;
  double zeta = 0.0;
  double gain_m_per_duty = 0.0;
};

// Time-optimal rest-to-rest (or moving-to-rest) move with |u| <= duty_max: u = first_sign *
// duty_max for t1_s, then -first_sign * duty_max for t2_s, then the hold duty target/gain.
struct BangBang {
  int first_sign = 1;
  double t1_s = 0.0;
  double t2_s = 0.0;
  double hold_duty = 0.0;
  double total_s() const { return t1_s + t2_s; }
};

// Solves the switch times exactly (to ~1e-12 s) from state (x0_m, v0_mps) to rest at target_m.
// Fails with a reason when the hold duty is not strictly inside the limit or no one-switch
// solution exists.
// The first sign comes from the stop point under immediate full braking: push on when braking
// would stop short of the target, else brake first (turning round if need be). Starts with so
// much energy that they need more than one switch (far beyond the reach gain * duty_max, or
// moving fast) are reported as errors, never answered with a wrong solution.
struct BangBangResult {
  std::optional<BangBang> solution;
  std::string error;
};
BangBangResult solve_bang_bang(const ModelParams& model, double duty_max, double x0_m, double v0_mps,
                               double target_m);

// One step of a staged input: the duty that applies from start_s on.
struct DutyStep {
  double start_s = 0.0;
  double duty = 0.0;
};

// The paper's closed form: position at t_s of an underdamped plant (0 <= zeta < 1) starting at
// rest at its equilibrium for duty 0, driven by the piecewise-constant duty given as steps
// (sorted by start_s, first at 0). Sum of shifted step responses, eqs 7, 9, 11, 13.
// NaN when zeta >= 1 or omega <= 0: the paper's form divides by the damped frequency.
double staged_response_m(const ModelParams& model, std::span<const DutyStep> steps, double t_s);

}  // namespace ldm::host
