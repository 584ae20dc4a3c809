// Tests of step_metrics against synthetic signals whose figures are known analytically.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <vector>

#include "ldm/host/metrics.hpp"

namespace ldm::host {
namespace {

struct Signal {
  std::vector<double> t_s;
  std::vector<double> x_m;
};

// Samples f on [0, end_s] every dt_s.
Signal sample(const std::function<double(double)>& f, double end_s, double dt_s) {
  Signal s;
  const auto n = static_cast<int>(std::lround(end_s / dt_s));
  for (int k = 0; k <= n; ++k) {
    const double t = k * dt_s;
    s.t_s.push_back(t);
    s.x_m.push_back(f(t));
  }
  return s;
}

// Piecewise-linear signal through the given (t, y) corners.
double corners(const std::vector<std::pair<double, double>>& c, double t) {
  if (t <= c.front().first) return c.front().second;
  for (std::size_t i = 1; i < c.size(); ++i) {
    if (t <= c[i].first) {
      const double f = (t - c[i - 1].first) / (c[i].first - c[i - 1].first);
      return c[i - 1].second + f * (c[i].second - c[i - 1].second);
    }
  }
  return c.back().second;
}

TEST(StepMetrics, RampIsExactUnderLinearInterpolation) {
  // 0 -> 10 mm in 100 ms, then held: rise 80 ms, enters the 2 % band at 98 ms.
  const auto s = sample([](double t) { return 0.010 * std::min(t / 0.1, 1.0); }, 0.3, 1e-3 / 3.0);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, 0.010);
  EXPECT_NEAR(m.rise_time_s, 0.080, 1e-12);
  EXPECT_NEAR(m.settling_time_s, 0.098, 1e-12);
  EXPECT_DOUBLE_EQ(m.overshoot_pct, 0.0);
  EXPECT_DOUBLE_EQ(m.reverse_pct, 0.0);
  EXPECT_NEAR(m.steady_state_error_pct, 0.0, 1e-12);
}

TEST(StepMetrics, FirstOrderExponential) {
  // y = 1 - exp(-t/tau): 10 % at tau ln(10/9), 90 % at tau ln 10, 98 % at tau ln 50.
  const double tau_s = 0.02;
  const auto s = sample([&](double t) { return 0.004 * (1.0 - std::exp(-t / tau_s)); }, 0.3, 1e-5);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, 0.004);
  // Linear interpolation of a smooth curve: error ~ dt^2 / tau.
  EXPECT_NEAR(m.rise_time_s, std::log(9.0) * tau_s, 1e-8);
  EXPECT_NEAR(m.settling_time_s, std::log(50.0) * tau_s, 1e-8);
  EXPECT_DOUBLE_EQ(m.overshoot_pct, 0.0);
  EXPECT_DOUBLE_EQ(m.reverse_pct, 0.0);
  EXPECT_NEAR(m.steady_state_error_pct, 100.0 * std::exp(-0.3 / tau_s), 1e-9);
}

TEST(StepMetrics, DownwardMoveIsNormalised) {
  // The same exponential, from 20 mm down to 12 mm.
  const double tau_s = 0.01;
  const auto s = sample([&](double t) { return 0.020 - 0.008 * (1.0 - std::exp(-t / tau_s)); }, 0.2, 1e-5);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.020, 0.012);
  EXPECT_NEAR(m.rise_time_s, std::log(9.0) * tau_s, 1e-8);
  EXPECT_NEAR(m.settling_time_s, std::log(50.0) * tau_s, 1e-8);
  EXPECT_DOUBLE_EQ(m.overshoot_pct, 0.0);
  EXPECT_DOUBLE_EQ(m.reverse_pct, 0.0);
}

TEST(StepMetrics, UnderdampedSecondOrderOvershoot) {
  // Unit step of an underdamped pair: overshoot exp(-pi zeta / sqrt(1 - zeta^2)); the first peak
  // is at pi / wd, so a fine grid finds it to ~(dt wd)^2.
  const double w = 60.0;
  const double zeta = 0.3;
  const double a = zeta * w;
  const double b = w * std::sqrt(1.0 - zeta * zeta);
  const auto s = sample(
      [&](double t) { return 0.01 * (1.0 - std::exp(-a * t) * (std::cos(b * t) + a / b * std::sin(b * t))); },
      1.0, 1e-6);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, 0.01);
  EXPECT_NEAR(m.overshoot_pct, 100.0 * std::exp(-std::numbers::pi * zeta / std::sqrt(1 - zeta * zeta)), 1e-6);
  // Undershoot after the overshoot counts as reverse movement, from the target: the first
  // trough is at 2 pi / wd, 1 - OS^2 of the way.
  const double os = std::exp(-std::numbers::pi * zeta / std::sqrt(1 - zeta * zeta));
  EXPECT_NEAR(m.reverse_pct, 100.0 * os * os, 1e-6);
}

TEST(StepMetrics, DipBeforeTheTargetIsReverseMovement) {
  // Up to 70 %, back to 60 %, then on to the target: 10 % reverse, no overshoot.
  const std::vector<std::pair<double, double>> c{{0.0, 0.0}, {0.010, 0.7}, {0.014, 0.6}, {0.030, 1.0}};
  const auto s = sample([&](double t) { return 0.005 * corners(c, t); }, 0.1, 1e-4);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, 0.005);
  EXPECT_NEAR(m.reverse_pct, 10.0, 1e-9);
  EXPECT_DOUBLE_EQ(m.overshoot_pct, 0.0);
  // 10 % at 1/7 of the first segment; 90 % three quarters of the way up the last one.
  EXPECT_NEAR(m.rise_time_s, 0.014 + 0.016 * 0.75 - 0.010 / 7.0, 1e-12);
  EXPECT_NEAR(m.settling_time_s, 0.014 + 0.016 * 0.95, 1e-12);
}

TEST(StepMetrics, ReturnFromOvershootIsNotReverseButUndershootIs) {
  // Overshoot to 120 %, back through the target to 95 %, then settle on it.
  const std::vector<std::pair<double, double>> c{{0.0, 0.0}, {0.010, 1.2}, {0.020, 0.95}, {0.030, 1.0}};
  const auto s = sample([&](double t) { return -0.002 * corners(c, t); }, 0.1, 1e-4);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, -0.002);  // a downward move
  EXPECT_NEAR(m.overshoot_pct, 20.0, 1e-9);
  EXPECT_NEAR(m.reverse_pct, 5.0, 1e-9);
  // Last exit from the band: rising through 98 % on the last segment.
  EXPECT_NEAR(m.settling_time_s, 0.020 + 0.010 * 0.6, 1e-12);
}

TEST(StepMetrics, InitialBackwardMotionIsNotReverse) {
  const std::vector<std::pair<double, double>> c{{0.0, 0.0}, {0.005, -0.05}, {0.020, 1.0}};
  const auto s = sample([&](double t) { return 0.01 * corners(c, t); }, 0.1, 1e-4);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, 0.01);
  EXPECT_DOUBLE_EQ(m.reverse_pct, 0.0);
}

TEST(StepMetrics, OnlySamplesAfterTheCommandCount) {
  // Garbage before t0 = 50 ms (a big excursion), then an exponential from the command.
  const double t0_s = 0.05;
  const double tau_s = 0.01;
  const auto s = sample(
      [&](double t) {
        if (t < t0_s) return 0.03;
        return 0.01 * (1.0 - std::exp(-(t - t0_s) / tau_s));
      },
      0.3, 1e-5);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, t0_s, 0.0, 0.01);
  EXPECT_NEAR(m.rise_time_s, std::log(9.0) * tau_s, 1e-8);
  EXPECT_NEAR(m.settling_time_s, std::log(50.0) * tau_s, 1e-8);  // measured from t0
  EXPECT_DOUBLE_EQ(m.overshoot_pct, 0.0);
}

TEST(StepMetrics, UndefinedFiguresAreNaN) {
  // Stops at 85 %: never rises to 90 %, never settles, 15 % steady-state error.
  const auto s = sample([](double t) { return 0.0085 * std::min(t / 0.01, 1.0); }, 0.1, 1e-4);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, 0.01);
  EXPECT_TRUE(std::isnan(m.rise_time_s));
  EXPECT_TRUE(std::isnan(m.settling_time_s));
  EXPECT_NEAR(m.steady_state_error_pct, 15.0, 1e-9);
}

TEST(StepMetrics, NeverLeavingTheBandSettlesAtZero) {
  const auto s = sample([](double) { return 0.0100; }, 0.1, 1e-3);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, 0.0100);
  EXPECT_DOUBLE_EQ(m.settling_time_s, 0.0);
  EXPECT_DOUBLE_EQ(m.rise_time_s, 0.0);
}

TEST(StepMetrics, BandIsAParameter) {
  const double tau_s = 0.02;
  const auto s = sample([&](double t) { return 1.0 - std::exp(-t / tau_s); }, 0.5, 1e-5);
  const StepMetrics m = step_metrics(s.t_s, s.x_m, 0.0, 0.0, 1.0, 0.05);
  EXPECT_NEAR(m.settling_time_s, std::log(20.0) * tau_s, 1e-8);
}

}  // namespace
}  // namespace ldm::host
