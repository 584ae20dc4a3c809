// The fixed-point one-tick model: its matrix and powers against the closed-form exponential,
// range checks, and the physical-parameter conversion.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>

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

// The closed form in long double, for the exact theta = w * tick of the spec.
struct M2L {
  long double a11, a12, a21, a22;
};
M2L closed_form_l(long double t, long double zeta) {
  const long double d = 1.0L - zeta * zeta;
  long double ec, es;  // e^{-zeta t} times cos-like and sin-like / frequency
  if (std::fabs(d) < 1e-15L) {
    ec = std::exp(-zeta * t);
    es = ec * t;
  } else if (d > 0) {
    const long double wd = std::sqrt(d);
    ec = std::exp(-zeta * t) * std::cos(wd * t);
    es = std::exp(-zeta * t) * std::sin(wd * t) / wd;
  } else {
    // The two real modes combined so nothing overflows: slow rate zeta - mu = 1 / (zeta + mu).
    const long double mu = std::sqrt(-d);
    const long double slow = std::exp(-t / (zeta + mu)), fast = std::exp(-(zeta + mu) * t);
    ec = 0.5L * (slow + fast);
    es = (slow - fast) / (2.0L * mu);
  }
  return M2L{ec + es * zeta, es, -es, ec - es * zeta};
}

// Every stored power is the exact exponential rounded to Q30 (within 1 LSB), so an n-tick arc
// carries at most popcount(n) LSB of matrix error. Squaring in Q30 doubled the error at each
// power: up to 26000 LSB at Phi^(2^15) for w = 5 rad/s on 20 us ticks, a relative error of
// 2.4e-5 in the long arcs of slow plants (more than the Q16 duty resolution).
TEST(Model, EveryPowerIsTheExactExponentialWithinOneLsb) {
  double worst = 0;
  for (std::uint32_t w : {5'000'000u, 7'300'000u, 41'265'760u, 150'000'000u, 500'000'000u}) {
    for (std::uint32_t zeta : {0u, 50'000u, 300'000u, 999'999u, 1'000'000u, 1'000'001u, 1'500'000u}) {
      for (std::uint32_t tick : {20u, 53u, 100u, 1000u}) {
        if (std::uint64_t{w} * tick > 500'000'000'000u) continue;
        const auto m = make_model(ModelSpec{w, zeta, 66'666'667, tick});
        ASSERT_TRUE(m.ok());
        for (unsigned k = 0; k < Model::kPowers; ++k) {
          const long double t =
              static_cast<long double>(w) * tick * 1e-12L * std::ldexp(1.0L, static_cast<int>(k));
          const M2L ref = closed_form_l(t, zeta * 1e-6L);
          const Mat2& got = m.value().power(k);
          const long double q = std::ldexp(1.0L, 30);
          const long double err =
              std::fmax(std::fmax(std::fabs(got.a11 - ref.a11 * q), std::fabs(got.a12 - ref.a12 * q)),
                        std::fmax(std::fabs(got.a21 - ref.a21 * q), std::fabs(got.a22 - ref.a22 * q)));
          EXPECT_LE(err, 1.0L) << "w " << w << " zeta " << zeta << " tick " << tick << " k " << k;
          worst = std::fmax(worst, static_cast<double>(err));
        }
      }
    }
  }
  std::printf("figure model_power_worst_error %.2f lsb (limit 1)\n", worst);
}

// Model::step's stated range: exact (the int64 result of the Q30 products, rounded, plus eq)
// whenever |eq| + |(x - eq, y)| <= kStepReach, tested on that boundary in 64 directions with
// the largest rests, for every power of plants that rotate (zeta 0) and that do not.
TEST(Model, StepIsExactOnTheEdgeOfItsStatedRange) {
  for (std::uint32_t zeta : {0u, 700'000u, 1'500'000u}) {
    const Model m = make_model(ModelSpec{500'000'000, zeta, 1 << 29, 1000}).value();
    for (std::int32_t eq : {1 << 29, -(1 << 29), 0, 12'345}) {
      const long double room =
          static_cast<long double>(Model::kStepReach - (eq < 0 ? -std::int64_t{eq} : eq));
      for (int i = 0; i < 64; ++i) {
        const long double phi = 2.0L * 3.14159265358979323846L * i / 64;
        // Just inside the circle of radius `room` about (eq, 0).
        State s{static_cast<std::int32_t>(eq + std::trunc((room - 2) * std::cos(phi))),
                static_cast<std::int32_t>(std::trunc((room - 2) * std::sin(phi)))};
        ASSERT_TRUE(Model::in_step_range(s, eq)) << i;
        for (unsigned k = 0; k < Model::kPowers; ++k) {
          const Mat2& p = m.power(k);
          const std::int64_t dx = std::int64_t{s.x_nm} - eq, dy = s.y_nm;
          const std::int64_t half = std::int64_t{1} << 29;
          const std::int64_t ex = ((std::int64_t{p.a11} * dx + std::int64_t{p.a12} * dy + half) >> 30) + eq;
          const std::int64_t ey = (std::int64_t{p.a21} * dx + std::int64_t{p.a22} * dy + half) >> 30;
          ASSERT_TRUE(ex >= INT32_MIN && ex <= INT32_MAX && ey >= INT32_MIN && ey <= INT32_MAX)
              << i << " k " << k;
          const State got = m.step(s, eq, k);
          EXPECT_EQ(got.x_nm, ex) << "zeta " << zeta << " eq " << eq << " dir " << i << " k " << k;
          EXPECT_EQ(got.y_nm, ey) << "zeta " << zeta << " eq " << eq << " dir " << i << " k " << k;
        }
      }
      // Just outside, in_step_range says so.
      EXPECT_FALSE(
          Model::in_step_range(
              State{static_cast<std::int32_t>(eq + room + 2 > INT32_MAX ? INT32_MAX : eq + room + 2), 0},
              eq) &&
          eq + room + 2 <= INT32_MAX);
    }
  }
  // The simple corollary the comment states: |x|, |y| <= 3 * 2^28 with any duty's rest.
  static_assert(Model::in_step_range(State{3 << 28, 3 << 28}, -(1 << 29)));
  static_assert(Model::in_step_range(State{-(3 << 28), 3 << 28}, 1 << 29));
}

// Issue item 3: from (2^30 - 1, 2^30 - 1) nm with eq = -2^29, inside the range the old comment
// claimed safe, step overflowed a signed int (undefined behaviour; UBSan aborts there). The state
// is outside the stated range, which in_step_range reports, and step stays defined (it wraps).
TEST(Model, StepOutsideItsRangeIsReportedAndDefined) {
  const Model m = make_model(ModelSpec{5'000'000, 0, 1 << 29, 20}).value();
  volatile std::int32_t big = (1 << 30) - 1;
  const State s{big, big};
  const std::int32_t eq = -(1 << 29);
  EXPECT_FALSE(Model::in_step_range(s, eq));
  volatile std::int32_t sink = 0;
  for (unsigned k = 0; k < Model::kPowers; ++k) {
    const State r = m.step(s, eq, k);
    sink = sink + (r.x_nm & 1) + (r.y_nm & 1);
  }
  static_assert(!Model::in_step_range(State{(1 << 30) - 1, (1 << 30) - 1}, -(1 << 29)));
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
