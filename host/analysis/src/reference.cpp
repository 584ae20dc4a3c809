// Exact continuous-time references: the one-switch time-optimal (bang-bang) move and the paper's
// closed-form staged response. Deliberately independent of the plant library's integrator.
#include "ldm/host/reference.hpp"

#include <cmath>
#include <limits>
#include <string>

namespace ldm::host {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Below this |d t^2| the trigonometric/hyperbolic forms lose accuracy (0/0 at zeta = 1), so
// the entire power series is used instead; its truncation error there is below 1e-22.
constexpr double kSeriesLimit = 1e-3;

// Free motion about an equilibrium, e'' + 2 a e' + w2 e = 0, with d = w2 - a^2 which is
// positive when underdamped, zero when critical and negative when overdamped.
struct Dynamics {
  double w2 = 0.0;  // omega^2
  double a = 0.0;   // zeta * omega
  double d = 0.0;   // omega^2 (1 - zeta)(1 + zeta), computed without cancellation
};

Dynamics make_dynamics(const ModelParams& model) {
  const double w = model.omega_rad_s;
  const double z = model.zeta;
  return {w * w, z * w, w * w * (1.0 - z) * (1.0 + z)};
}

// e^{-a t} C(t) and e^{-a t} S(t), where C = cos(sqrt(d) t) and S = sin(sqrt(d) t)/sqrt(d)
// continued analytically through d = 0 (C = 1, S = t) into cosh and sinh/sqrt(-d).
struct Decay {
  double ec = 0.0;
  double es = 0.0;
};

Decay decay(const Dynamics& dyn, double t_s) {
  const double w = dyn.d * t_s * t_s;
  if (std::abs(w) < kSeriesLimit) {
    const double e = std::exp(-dyn.a * t_s);
    // C = sum (-w)^k/(2k)!, S = t sum (-w)^k/(2k+1)!, evaluated by Horner's rule.
    const double c =
        1.0 - w / 2.0 * (1.0 - w / 12.0 * (1.0 - w / 30.0 * (1.0 - w / 56.0 * (1.0 - w / 90.0))));
    const double s =
        t_s * (1.0 - w / 6.0 * (1.0 - w / 20.0 * (1.0 - w / 42.0 * (1.0 - w / 72.0 * (1.0 - w / 110.0)))));
    return {e * c, e * s};
  }
  if (dyn.d > 0.0) {
    const double b = std::sqrt(dyn.d);
    const double e = std::exp(-dyn.a * t_s);
    return {e * std::cos(b * t_s), e * std::sin(b * t_s) / b};
  }
  // Overdamped: combine the two real modes directly so that cosh never overflows. The slow rate
  // a - b equals w2 / (a + b), which avoids cancellation when zeta is large.
  const double b = std::sqrt(-dyn.d);
  const double slow = std::exp(-dyn.w2 / (dyn.a + b) * t_s);
  const double fast = std::exp(-(dyn.a + b) * t_s);
  return {0.5 * (slow + fast), (slow - fast) / (2.0 * b)};
}

// Position and velocity; relative to an arc's equilibrium or absolute, as each use says.
struct State {
  double x = 0.0;
  double v = 0.0;
};

State propagate(const Dynamics& dyn, State s, double t_s) {
  const Decay k = decay(dyn, t_s);
  return {k.ec * s.x + k.es * (dyn.a * s.x + s.v), k.ec * s.v - k.es * (dyn.a * s.v + dyn.w2 * s.x)};
}

// First t > 0 (or t = 0 when already at a velocity zero and about to turn back) at which the
// velocity vanishes, or infinity when the motion creeps into the equilibrium without turning.
// From v(t) = e^{-a t} (v C(t) - (a v + w2 e) S(t)): zero where S/C = v / (a v + w2 e).
double first_velocity_zero_s(const Dynamics& dyn, State s) {
  if (s.v < 0.0) s = {-s.x, -s.v};
  if (s.v == 0.0 && s.x == 0.0) return kInf;
  const double den = dyn.a * s.v + dyn.w2 * s.x;
  if (den > 0.0) {
    const double y = s.v / den;
    const double w = dyn.d * y * y;
    if (std::abs(w) < kSeriesLimit) {
      // atan(z)/z and atanh(z)/z with z^2 = w (resp. -w): sum (-w)^k / (2k + 1).
      return y * (1.0 - w * (1.0 / 3.0 - w * (1.0 / 5.0 - w * (1.0 / 7.0 - w * (1.0 / 9.0 - w / 11.0)))));
    }
    if (dyn.d > 0.0) {
      const double b = std::sqrt(dyn.d);
      return std::atan(b * y) / b;
    }
    const double b = std::sqrt(-dyn.d);
    if (b * y >= 1.0) return kInf;
    return std::atanh(b * y) / b;
  }
  // Moving away from the side the equilibrium pulls towards: only an oscillation turns back.
  if (dyn.d > 0.0) {
    const double b = std::sqrt(dyn.d);
    return std::atan2(b * s.v, den) / b;
  }
  return kInf;
}

// The one-switch problem in coordinates where the first arc pushes up: arc 1 has its
// equilibrium at +reach_m, arc 2 at -reach_m, and the target lies in between.
struct Normalised {
  Dynamics dyn;
  double reach_m = 0.0;  // gain * duty_max
  double x0_m = 0.0;
  double v0_mps = 0.0;
  double target_m = 0.0;

  State arc1(double t_s) const {
    const State s = propagate(dyn, {x0_m - reach_m, v0_mps}, t_s);
    return {s.x + reach_m, s.v};  // returned as absolute (x, v)
  }

  // Highest position reached under arc 2 from (x, v) before it moves down again; the limit
  // -reach_m when it never turns back.
  double stop_point_m(State xv) const {
    if (xv.v < 0.0) return xv.x;
    const State rel{xv.x + reach_m, xv.v};
    const double t = first_velocity_zero_s(dyn, rel);
    if (!std::isfinite(t)) return -reach_m;
    return propagate(dyn, rel, t).x - reach_m;
  }

  // Root function in t1: positive when switching at t1 overshoots the target.
  double miss_m(double t1_s) const { return stop_point_m(arc1(t1_s)) - target_m; }

  // End state after t1 on arc 1 and t2 on arc 2, as absolute (x, v).
  State end_state(double t1_s, double t2_s) const {
    const State s1 = arc1(t1_s);
    const State s2 = propagate(dyn, {s1.x + reach_m, s1.v}, t2_s);
    return {s2.x - reach_m, s2.v};
  }
};

// Polishes (t1, t2) with Newton steps on both end conditions, keeping a step only if it reduces
// the miss; the bisection has already located the root, this recovers the last few bits.
void polish(const Normalised& p, double omega, double& t1_s, double& t2_s) {
  auto miss = [&](double a_s, double b_s) {
    const State s = p.end_state(a_s, b_s);
    return std::hypot(s.x - p.target_m, s.v / omega);
  };
  double best = miss(t1_s, t2_s);
  for (int iter = 0; iter < 4 && best > 0.0; ++iter) {
    const Dynamics& dyn = p.dyn;
    const State s1 = p.arc1(t1_s);
    const State s2 = p.end_state(t1_s, t2_s);
    // d(end)/dt2 is the arc-2 vector field at the end; d(end)/dt1 is the arc-1 vector field at
    // the switch point, carried linearly through arc 2.
    const double f1_v = -dyn.w2 * (s1.x - p.reach_m) - 2.0 * dyn.a * s1.v;
    const State dt1 = propagate(dyn, {s1.v, f1_v}, t2_s);
    const double j11 = dt1.x;
    const double j21 = dt1.v;
    const double j12 = s2.v;
    const double j22 = -dyn.w2 * (s2.x + p.reach_m) - 2.0 * dyn.a * s2.v;
    const double r1 = s2.x - p.target_m;
    const double r2 = s2.v;
    const double det = j11 * j22 - j12 * j21;
    if (det == 0.0 || !std::isfinite(det)) return;
    const double n1 = t1_s - (r1 * j22 - j12 * r2) / det;
    const double n2 = t2_s - (j11 * r2 - j21 * r1) / det;
    if (!(n1 >= 0.0) || !(n2 >= 0.0)) return;
    const double m = miss(n1, n2);
    if (!(m < best)) return;
    best = m;
    t1_s = n1;
    t2_s = n2;
  }
}

}  // namespace

BangBangResult solve_bang_bang(const ModelParams& model, double duty_max, double x0_m, double v0_mps,
                               double target_m) {
  BangBangResult result;
  const double w = model.omega_rad_s;
  const double g = model.gain_m_per_duty;
  if (!(w > 0.0) || !std::isfinite(w)) {
    result.error = "omega must be positive and finite";
    return result;
  }
  if (!(model.zeta >= 0.0) || !std::isfinite(model.zeta)) {
    result.error = "zeta must be non-negative and finite";
    return result;
  }
  if (!(g > 0.0) || !std::isfinite(g)) {
    result.error = "gain must be positive and finite";
    return result;
  }
  if (!(duty_max > 0.0) || !std::isfinite(duty_max)) {
    result.error = "duty_max must be positive and finite";
    return result;
  }
  if (!std::isfinite(x0_m) || !std::isfinite(v0_mps) || !std::isfinite(target_m)) {
    result.error = "start state and target must be finite";
    return result;
  }
  const double hold = target_m / g;
  if (!(std::abs(hold) < duty_max)) {
    result.error =
        "hold duty " + std::to_string(hold) + " is not strictly inside the limit " + std::to_string(duty_max);
    return result;
  }
  if (x0_m == target_m && v0_mps == 0.0) {
    result.solution = BangBang{1, 0.0, 0.0, hold};
    return result;
  }

  const Dynamics dyn = make_dynamics(model);
  const double reach = g * duty_max;

  // First sign from the stop point under immediate full braking: push on if braking would stop
  // short of the target, otherwise brake first (possibly turning round) and approach from beyond.
  int sign = 1;
  {
    const Normalised up{dyn, reach, x0_m, v0_mps, target_m};
    const Normalised down{dyn, reach, -x0_m, -v0_mps, -target_m};
    if (v0_mps >= 0.0) {
      sign = up.stop_point_m({x0_m, v0_mps}) < target_m ? 1 : -1;
    } else {
      sign = -down.stop_point_m({-x0_m, -v0_mps}) > target_m ? -1 : 1;
    }
  }
  const double s = sign;
  const Normalised p{dyn, reach, s * x0_m, s * v0_mps, s * target_m};

  // Bracket t1 between the start of forward motion under arc 1 (after the first turn-around
  // when starting away from the target) and the next velocity zero of arc 1, where the stop
  // point is that arc's peak, beyond the target.
  double t_lo = 0.0;
  if (p.v0_mps < 0.0) {
    t_lo = first_velocity_zero_s(dyn, {p.x0_m - reach, p.v0_mps});
    if (!std::isfinite(t_lo)) {
      result.error = "no one-switch solution: the first arc never turns round";
      return result;
    }
  }
  State at_lo = p.arc1(t_lo);
  if (p.v0_mps < 0.0) at_lo.v = 0.0;  // exactly at the turn-around, whatever the rounding
  const double miss_lo = p.stop_point_m(at_lo) - p.target_m;
  if (miss_lo > 0.0) {
    result.error = "no one-switch solution: the start state has too much energy";
    return result;
  }

  double t1 = t_lo;
  if (miss_lo < 0.0) {
    double t_hi = kInf;
    const double to_peak = first_velocity_zero_s(dyn, {at_lo.x - reach, at_lo.v});
    if (std::isfinite(to_peak)) {
      t_hi = t_lo + to_peak;
      if (!(p.miss_m(t_hi) > 0.0)) t_hi = kInf;  // rounding at the peak itself; search instead
    }
    if (!std::isfinite(t_hi)) {
      double step = 1.0 / w;
      for (int i = 0; i < 200 && !std::isfinite(t_hi); ++i, step *= 2.0) {
        if (p.miss_m(t_lo + step) > 0.0) t_hi = t_lo + step;
      }
      if (!std::isfinite(t_hi)) {
        result.error = "no one-switch solution: the target is never reached";
        return result;
      }
    }
    // Plain bisection down to adjacent doubles: robust, and ~60 cheap evaluations.
    double lo = t_lo;
    double hi = t_hi;
    for (int i = 0; i < 400; ++i) {
      const double mid = 0.5 * (lo + hi);
      if (!(mid > lo && mid < hi)) break;
      (p.miss_m(mid) > 0.0 ? hi : lo) = mid;
    }
    t1 = std::abs(p.miss_m(lo)) <= std::abs(p.miss_m(hi)) ? lo : hi;
  }

  const State at_switch = p.arc1(t1);
  double t2 = at_switch.v > 0.0 ? first_velocity_zero_s(dyn, {at_switch.x + reach, at_switch.v}) : 0.0;
  if (!std::isfinite(t2)) {
    result.error = "no one-switch solution: the second arc never stops";
    return result;
  }
  polish(p, w, t1, t2);

  // The end state must be at rest on target; anything else means the bracket held no true
  // root (a discontinuity of the stop point), i.e. one switch cannot do this move.
  const State end = p.end_state(t1, t2);
  const double scale = reach + std::abs(target_m - x0_m);
  if (std::abs(end.x - p.target_m) > 1e-9 * scale || std::abs(end.v) / w > 1e-9 * scale) {
    result.error = "no one-switch solution reaches the target at rest";
    return result;
  }
  result.solution = BangBang{sign, t1, t2, hold};
  return result;
}

double staged_response_m(const ModelParams& model, std::span<const DutyStep> steps, double t_s) {
  const double w = model.omega_rad_s;
  const double z = model.zeta;
  // The paper's form divides by the damped frequency b: it exists only for 0 <= zeta < 1.
  if (!(w > 0.0) || !(z >= 0.0) || !(z < 1.0)) return kNaN;
  const double a = z * w;
  const double b = w * std::sqrt((1.0 - z) * (1.0 + z));
  double x_m = 0.0;
  double previous_duty = 0.0;
  for (const DutyStep& step : steps) {
    if (step.start_s > t_s) break;
    const double tau = t_s - step.start_s;
    // Each change of duty adds a shifted unit step response scaled by the change (eq. 6, 7).
    const double unit = 1.0 - std::exp(-a * tau) * (std::cos(b * tau) + a / b * std::sin(b * tau));
    x_m += model.gain_m_per_duty * (step.duty - previous_duty) * unit;
    previous_duty = step.duty;
  }
  return x_m;
}

}  // namespace ldm::host
