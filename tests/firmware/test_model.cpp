// The fixed-point one-tick model: its matrix and powers against the closed-form exponential,
// range checks, and the physical-parameter conversion.
#include <gtest/gtest.h>

#include <cmath>

#include "ldm/model.hpp"

namespace {

using namespace ldm;

// exp(t [[0, 1], [-1, -2 zeta]]) in closed form (t = w * time), any zeta >= 0.
struct M2 {
  double a11, a12, a21, a22;
};
M2 closed_form(double t, double zeta) {
  const double s = zeta * t;  // sigma * time
  const double d = 1.0 - zeta * zeta;
  double c, sn;  // cos-like, sin-like / frequency
  if (std::fabs(d) < 1e-12) {
    c = 1.0;
    sn = t;
  } else if (d > 0) {
    const double wd = std::sqrt(d);
    c = std::cos(wd * t);
    sn = std::sin(wd * t) / wd;
  } else {
    const double mu = std::sqrt(-d);
    c = std::cosh(mu * t);
    sn = std::sinh(mu * t) / mu;
  }
  const double e = std::exp(-s);
  // e^{-sigma t} [c I + sn (M + zeta I)], M = [[0, 1], [-1, -2 zeta]].
  return M2{e * (c + sn * zeta), e * sn, -e * sn, e * (c - sn * zeta)};
}

constexpr double kQ30 = 1073741824.0;

TEST(Model, OneTickMatrixAndPowersMatchClosedForm) {
  for (double w : {5.0, 17.0, 50.0, 200.0, 500.0}) {
    for (double zeta : {0.0, 0.1, 0.7, 1.0, 1.3, 1.5}) {
      for (std::uint32_t tick_us : {20u, 100u, 1000u}) {
        if (w * tick_us * 1e-6 > 0.5) continue;
        const ModelSpec spec{static_cast<std::uint32_t>(w * 1e6), static_cast<std::uint32_t>(zeta * 1e6),
                             66'666'667, tick_us};
        const auto m = make_model(spec);
        ASSERT_TRUE(m.ok()) << to_string(m.error());
        for (unsigned k = 0; k < Model::kPowers; ++k) {
          const double t = w * tick_us * 1e-6 * std::ldexp(1.0, static_cast<int>(k));
          if (t > 60.0) break;  // beyond any move: powers decay or rotate, exactness not needed
          const M2 ref = closed_form(t, zeta);
          const Mat2& got = m.value().power(k);
          // Phi is exact to 4 LSB of Q30 (4e-9); each squaring for the powers doubles the
          // absolute error.
          const double tol = 4e-9 * std::ldexp(1.0, static_cast<int>(k));
          EXPECT_NEAR(got.a11 / kQ30, ref.a11, tol) << "w " << w << " zeta " << zeta << " k " << k;
          EXPECT_NEAR(got.a12 / kQ30, ref.a12, tol) << "w " << w << " zeta " << zeta << " k " << k;
          EXPECT_NEAR(got.a21 / kQ30, ref.a21, tol) << "w " << w << " zeta " << zeta << " k " << k;
          EXPECT_NEAR(got.a22 / kQ30, ref.a22, tol) << "w " << w << " zeta " << zeta << " k " << k;
        }
      }
    }
  }
}

TEST(Model, AdvanceEqualsRepeatedSteps) {
  const auto m = make_model(ModelSpec{50'000'000, 300'000, 66'666'667, 100}).value();
  State a{-3'000'000, 1'000'000};
  State b = a;
  for (int i = 0; i < 777; ++i) a = m.step(a, 5'000'000, 0);
  b = m.advance(b, 5'000'000, 777);
  EXPECT_NEAR(a.x_nm, b.x_nm, 20);  // rounding differs between the two paths only
  EXPECT_NEAR(a.y_nm, b.y_nm, 20);
}

TEST(Model, RejectsOutOfRangeSpecsWithTheReason) {
  EXPECT_EQ(make_model(ModelSpec{4'999'999, 0, 1'000'000, 100}).error(), ModelError::omega_out_of_range);
  EXPECT_EQ(make_model(ModelSpec{500'000'001, 0, 1'000'000, 100}).error(), ModelError::omega_out_of_range);
  EXPECT_EQ(make_model(ModelSpec{50'000'000, 1'500'001, 1'000'000, 100}).error(),
            ModelError::zeta_out_of_range);
  EXPECT_EQ(make_model(ModelSpec{50'000'000, 0, 999, 100}).error(), ModelError::gain_out_of_range);
  EXPECT_EQ(make_model(ModelSpec{50'000'000, 0, 1'000'000, 19}).error(), ModelError::tick_out_of_range);
  EXPECT_EQ(make_model(ModelSpec{50'000'000, 0, 1'000'000, 1001}).error(), ModelError::tick_out_of_range);
  // The extreme corner of the documented range is accepted (w * tick = 0.5, zeta = 1.5).
  EXPECT_TRUE(make_model(ModelSpec{500'000'000, 1'500'000, 1 << 29, 1000}).ok());
}

TEST(Model, RestPositionIsGainTimesDuty) {
  const auto m = make_model(ModelSpec{50'000'000, 700'000, 66'666'667, 100}).value();
  EXPECT_EQ(m.rest_nm(Duty::full()), 66'666'667);
  EXPECT_NEAR(m.rest_nm(Duty::from_centi_pct(1500)), 10'000'000, 600);  // Q16 duty resolution
  EXPECT_EQ(m.rest_nm(-Duty::full()), -66'666'667);
}

TEST(Model, PhysicalConversionMatchesTheFormulas) {
  // m = 10 g, k = 25 N/m (w = 50 rad/s), c = 0.7 N s/m (zeta = 0.7), Kf = 0.5 N/A, R = 3.6, V = 12.
  const PhysicalSpec p{10'000, 700, 25'000, 500, 3'600, 12'000, 100};
  const auto s = model_spec_from_physical(p);
  ASSERT_TRUE(s.ok());
  EXPECT_NEAR(s.value().omega_urad_s, 50'000'000, 1);
  EXPECT_NEAR(s.value().zeta_ppm, 700'000, 1);
  EXPECT_NEAR(s.value().gain_nm_per_duty, 66'666'667, 1);  // 0.5 * 12 / (3.6 * 25) m
  EXPECT_EQ(s.value().tick_us, 100u);
}

TEST(Model, PhysicalConversionRejectsOutOfRange) {
  EXPECT_EQ(model_spec_from_physical(PhysicalSpec{0, 700, 25'000, 500, 3'600, 12'000, 100}).error(),
            ModelError::physical_out_of_range);
  // k/m too small: w = 1 rad/s.
  EXPECT_EQ(model_spec_from_physical(PhysicalSpec{1'000'000, 0, 1'000, 500, 3'600, 12'000, 100}).error(),
            ModelError::omega_out_of_range);
  // Heavily overdamped: zeta = 5.
  EXPECT_EQ(model_spec_from_physical(PhysicalSpec{10'000, 5'000, 25'000, 500, 3'600, 12'000, 100}).error(),
            ModelError::zeta_out_of_range);
}

}  // namespace
