// Fits (omega, zeta, first-stage duty) of the ideal second-order plant to the paper's Table 1
// by a deterministic Nelder-Mead search, simulating every row with the stated stage timings.
#include "ldm/host/fit.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>
#include <vector>

#include "ldm/host/plant.hpp"

namespace ldm::host {
namespace {

// 15 % duty holds the coil at 10 mm (the paper's Figure 7), so the gain is not fitted.
constexpr double kHoldDuty = 0.15;
constexpr double kTargetM = 0.010;
constexpr double kGainMPerDuty = kTargetM / kHoldDuty;
// Physical values used only to express (omega, zeta, gain) as plant parameters; the ideal
// plant's response depends on nothing else. They match the default plant.
constexpr double kMassKg = 0.010;
constexpr double kResistanceOhm = 3.6;
constexpr double kSupplyV = 12.0;

// Simulation grid: the firmware's 100 us tick, long enough for the slowest row to settle.
constexpr double kTickS = 1e-4;
constexpr int kRunTicks = 2500;  // 0.25 s
constexpr double kRunS = kRunTicks * kTickS;

// Search box. duty_high must exceed the hold duty (else the "high" stage is not high) and
// cannot exceed 100 %.
constexpr double kOmegaMin = 5.0, kOmegaMax = 500.0;
constexpr double kZetaMin = 0.0, kZetaMax = 1.5;
constexpr double kDutyMin = 0.1501, kDutyMax = 1.0;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

PlantParams plant_for(double omega_rad_s, double zeta) {
  return plant_from_dynamics(omega_rad_s, zeta, kGainMPerDuty, kMassKg, kResistanceOhm, kSupplyV);
}

// A row's input on the tick grid: +high for t1, -high for t2, +high for t3, then the hold;
// stages of zero duration vanish, which yields the single/dual/triple/quadruple shapes.
struct Schedule {
  int end1_ticks, end2_ticks, end3_ticks;

  explicit Schedule(const PaperRow& row)
      : end1_ticks(ticks(row.t1_ms)),
        end2_ticks(end1_ticks + ticks(row.t2_ms)),
        end3_ticks(end2_ticks + ticks(row.t3_ms)) {}

  double duty(int tick, double duty_high) const {
    if (tick < end1_ticks) return duty_high;
    if (tick < end2_ticks) return -duty_high;
    if (tick < end3_ticks) return duty_high;
    return kHoldDuty;
  }

  static int ticks(double ms) { return static_cast<int>(std::lround(ms * 1e-3 / kTickS)); }
};

StepMetrics simulate_row(const PaperRow& row, double omega_rad_s, double zeta, double duty_high,
                         std::vector<double>& t_s, std::vector<double>& x_m) {
  const Schedule schedule(row);
  const auto plant = make_ideal_plant(plant_for(omega_rad_s, zeta));
  plant->reset({});
  t_s.resize(kRunTicks + 1);
  x_m.resize(kRunTicks + 1);
  t_s[0] = 0.0;
  x_m[0] = 0.0;
  for (int k = 0; k < kRunTicks; ++k) {
    plant->advance(kTickS, schedule.duty(k, duty_high));
    const auto i = static_cast<std::size_t>(k + 1);
    t_s[i] = (k + 1) * kTickS;
    x_m[i] = plant->state().x_m;
  }
  return step_metrics(t_s, x_m, 0.0, 0.0, kTargetM);
}

// Residuals: timings relative to the paper's, percentages in points / 100. A figure the run
// does not define (never reached 90 %, never settled) counts as the whole run length.
double row_cost(const PaperRow& row, const StepMetrics& m) {
  const auto defined = [](double value_s) { return std::isfinite(value_s) ? value_s : kRunS; };
  const double rise = (defined(m.rise_time_s) * 1e3 - row.rise_ms) / row.rise_ms;
  const double settle = (defined(m.settling_time_s) * 1e3 - row.settle_ms) / row.settle_ms;
  const double overshoot = (m.overshoot_pct - row.overshoot_pct) / 100.0;
  double cost = rise * rise + settle * settle + overshoot * overshoot;
  if (std::isfinite(row.reverse_pct)) {
    const double reverse = (m.reverse_pct - row.reverse_pct) / 100.0;
    cost += reverse * reverse;
  }
  return cost;
}

struct Evaluation {
  double cost = 0.0;
  std::array<StepMetrics, 4> metrics{};
};

// Cost at a point of the search space (log omega, zeta, duty_high). Points outside the box are
// evaluated at the nearest point inside plus a penalty, so the simplex is pushed back smoothly.
// Counts the parameter sets simulated.
Evaluation evaluate(const std::array<double, 3>& p, int& evaluations) {
  ++evaluations;
  const double omega = std::clamp(std::exp(p[0]), kOmegaMin, kOmegaMax);
  const double zeta = std::clamp(p[1], kZetaMin, kZetaMax);
  const double duty = std::clamp(p[2], kDutyMin, kDutyMax);
  const double d_omega = std::log(omega) - p[0];
  const double d_zeta = zeta - p[1];
  const double d_duty = duty - p[2];
  Evaluation e;
  e.cost = 1e3 * (d_omega * d_omega + d_zeta * d_zeta + d_duty * d_duty);
  std::vector<double> t_s;
  std::vector<double> x_m;
  const auto& rows = paper_table1();
  for (std::size_t i = 0; i < rows.size(); ++i) {
    e.metrics[i] = simulate_row(rows[i], omega, zeta, duty, t_s, x_m);
    e.cost += row_cost(rows[i], e.metrics[i]);
  }
  return e;
}

using Point = std::array<double, 3>;

// The criterion minimised: the worst cost over the point and its six neighbours at +-1 % in
// omega, +-0.01 in zeta and +-0.01 in duty_high. Settling times jump where an excursion just
// touches the 2 % band, and the plain cost's minimum is a needle on such coincidences (the
// single row's overshoot and the quadruple row's undershoot both at exactly 2 %: its figures
// flip from 33 to 70 ms under a 0.1 % change). A default plant must not hang on that.
double worst_nearby_cost(const Point& p, int& evaluations) {
  constexpr std::array<double, 3> kDelta{0.00995033085, 0.01, 0.01};  // log(1.01) for omega
  double worst = evaluate(p, evaluations).cost;
  for (std::size_t axis = 0; axis < 3; ++axis) {
    for (const double sign : {-1.0, 1.0}) {
      Point q = p;
      q[axis] += sign * kDelta[axis];
      worst = std::max(worst, evaluate(q, evaluations).cost);
    }
  }
  return worst;
}

// Nelder-Mead on worst_nearby_cost with the standard coefficients; deterministic (fixed start,
// no randomness) and bounded in iterations so the fit's run time in the test suite is known.
// Returns the best vertex and its criterion.
std::pair<Point, double> nelder_mead(const Point& start, const Point& step, int max_iterations,
                                     int& evaluations) {
  std::array<Point, 4> x{};
  std::array<double, 4> f{};
  auto cost = [&](const Point& p) { return worst_nearby_cost(p, evaluations); };
  x[0] = start;
  for (std::size_t i = 0; i < 3; ++i) {
    x[i + 1] = start;
    x[i + 1][i] += step[i];
  }
  for (std::size_t i = 0; i < 4; ++i) f[i] = cost(x[i]);

  auto combine = [](const Point& a, const Point& b, double t) {
    Point r{};
    for (std::size_t i = 0; i < 3; ++i) r[i] = a[i] + t * (b[i] - a[i]);
    return r;
  };
  for (int iter = 0; iter < max_iterations; ++iter) {
    std::array<std::size_t, 4> order{0, 1, 2, 3};
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return f[a] < f[b]; });
    std::array<Point, 4> xs{};
    std::array<double, 4> fs{};
    for (std::size_t i = 0; i < 4; ++i) {
      xs[i] = x[order[i]];
      fs[i] = f[order[i]];
    }
    x = xs;
    f = fs;
    double size = 0.0;
    for (std::size_t i = 1; i < 4; ++i) {
      for (std::size_t j = 0; j < 3; ++j) size = std::max(size, std::abs(x[i][j] - x[0][j]));
    }
    if (size < 1e-9) break;

    Point centroid{};
    for (std::size_t i = 0; i < 3; ++i) {
      for (std::size_t j = 0; j < 3; ++j) centroid[j] += x[i][j] / 3.0;
    }
    const Point reflected = combine(centroid, x[3], -1.0);
    const double f_reflected = cost(reflected);
    if (f_reflected < f[0]) {
      const Point expanded = combine(centroid, x[3], -2.0);
      const double f_expanded = cost(expanded);
      if (f_expanded < f_reflected) {
        x[3] = expanded;
        f[3] = f_expanded;
      } else {
        x[3] = reflected;
        f[3] = f_reflected;
      }
      continue;
    }
    if (f_reflected < f[2]) {
      x[3] = reflected;
      f[3] = f_reflected;
      continue;
    }
    // Contract towards the better of the worst point and its reflection.
    const bool outside = f_reflected < f[3];
    const Point contracted = combine(centroid, outside ? reflected : x[3], 0.5);
    const double f_contracted = cost(contracted);
    if (f_contracted < std::min(f_reflected, f[3])) {
      x[3] = contracted;
      f[3] = f_contracted;
      continue;
    }
    for (std::size_t i = 1; i < 4; ++i) {
      x[i] = combine(x[0], x[i], 0.5);
      f[i] = cost(x[i]);
    }
  }
  std::size_t best = 0;
  for (std::size_t i = 1; i < 4; ++i) {
    if (f[i] < f[best]) best = i;
  }
  return {x[best], f[best]};
}

}  // namespace

const std::array<PaperRow, 4>& paper_table1() {
  // Table 1 with the timings stated in the text. The single stage's overshoot is the table's 0
  // (the text says "about 2 %"). Reverse movement: 8 % for the triple stage, none for the
  // quadruple (its purpose) nor for the single stage (no overshoot, so nothing to come back
  // from); the dual stage's is not stated (NaN) and not fitted.
  static const std::array<PaperRow, 4> rows{{
      {"single", 0.0, 0.0, 0.0, 50.0, 70.0, 0.0, 0.0},
      {"dual", 20.0, 0.0, 0.0, 20.0, 100.0, 80.0, kNaN},
      {"triple", 20.0, 8.0, 0.0, 18.0, 75.0, 0.0, 8.0},
      {"quadruple", 20.0, 8.0, 2.0, 18.0, 32.0, 0.0, 0.0},
  }};
  return rows;
}

FitResult fit_table1() {
  int evaluations = 0;
  // Start from the best point of a coarse fixed grid (plain cost): Nelder-Mead started by hand
  // near omega 50 rad/s, zeta 0.7 falls into a poor basin (omega ~ 88 rad/s, low duty).
  Point start{};
  double start_cost = std::numeric_limits<double>::infinity();
  for (const double omega : {25.0, 35.0, 50.0, 70.0, 100.0}) {
    for (const double zeta : {0.5, 0.7, 0.9}) {
      for (const double duty : {0.3, 0.5, 0.7, 0.9}) {
        const Point p{std::log(omega), zeta, duty};
        const double c = evaluate(p, evaluations).cost;
        if (c < start_cost) {
          start_cost = c;
          start = p;
        }
      }
    }
  }
  // Then refine, and restart once with a fresh small simplex (frees a collapsed one). The
  // iteration counts are where the criterion stops improving (to 1e-4) in this problem.
  auto best = nelder_mead(start, {0.1, 0.05, 0.05}, 100, evaluations);
  best = nelder_mead(best.first, {0.05, 0.025, 0.025}, 30, evaluations);

  const Point& p = best.first;
  const Evaluation e = evaluate(p, evaluations);
  FitResult r;
  r.omega_rad_s = std::clamp(std::exp(p[0]), kOmegaMin, kOmegaMax);
  r.zeta = std::clamp(p[1], kZetaMin, kZetaMax);
  r.duty_high = std::clamp(p[2], kDutyMin, kDutyMax);
  r.gain_m_per_duty = kGainMPerDuty;
  r.model_metrics = e.metrics;
  r.cost = e.cost;
  r.worst_nearby_cost = best.second;
  r.evaluations = evaluations;
  return r;
}

}  // namespace ldm::host
