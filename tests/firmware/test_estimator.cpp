// The sensorless estimate: the firmware's fixed-point model propagated tick by tick tracks the
// exact double-precision solution of the same ideal plant.
#include <gtest/gtest.h>

#include <cmath>

#include "ldm/estimator.hpp"
#include "ldm/profile.hpp"

namespace {

using namespace ldm;

// Exact undamped/underdamped step response from rest at 0 to duty u held: x = g u (1 - e(...)).
double step_response(double w, double zeta, double t) {
  const double wd = w * std::sqrt(1 - zeta * zeta);
  const double a = zeta * w;
  return 1.0 - std::exp(-a * t) * (std::cos(wd * t) + a / wd * std::sin(wd * t));
}

TEST(Estimator, TracksTheExactSolutionOverAThreeStageProfile) {
  const double w = 50.0, zeta = 0.3, gain_nm = 66'666'667.0;
  const auto m = make_model(ModelSpec{50'000'000, 300'000, 66'666'667, 100}).value();
  Estimator est{m};
  const Duty d1 = Duty::from_centi_pct(6000), d2 = Duty::from_centi_pct(-6000),
             d3 = Duty::from_centi_pct(1500);
  const int t1 = 120, t2 = 80, n = 3000;
  double worst = 0;
  for (int k = 1; k <= n; ++k) {
    const Duty d = k <= t1 ? d1 : (k <= t1 + t2 ? d2 : d3);
    est.advance(d);
    const double t = k * 1e-4;
    const auto u = [](Duty x) { return x.q16() / 65536.0; };
    double x = u(d1) * step_response(w, zeta, t);
    if (t > t1 * 1e-4) x += (u(d2) - u(d1)) * step_response(w, zeta, t - t1 * 1e-4);
    if (t > (t1 + t2) * 1e-4) x += (u(d3) - u(d2)) * step_response(w, zeta, t - (t1 + t2) * 1e-4);
    worst = std::fmax(worst, std::fabs(est.state().x_nm - x * gain_nm));
  }
  EXPECT_LT(worst, 200.0) << "nm";  // 0.2 um over a 10 mm move and 0.3 s
}

TEST(Estimator, DecaysToRestWithTheBridgeOff) {
  const auto m = make_model(ModelSpec{50'000'000, 700'000, 66'666'667, 100}).value();
  Estimator est{m, State{5'000'000, 0}};
  for (int k = 0; k < 5000; ++k) est.advance(Duty{});
  // Rounding each tick leaves a limit cycle of a few tens of nm around rest, never drift.
  EXPECT_NEAR(est.state().x_nm, 0, 100);
  EXPECT_NEAR(est.state().y_nm, 0, 200);
}

}  // namespace
