// The firmware's own calibrated plant model in fixed point: the exact zero-order-hold matrix of
// one tick and its powers, the common currency of planner, estimator and scheduler.
#pragma once

#include <array>
#include <cstdint>

#include "ldm/expected.hpp"
#include "ldm/fixed.hpp"
#include "ldm/units.hpp"

namespace ldm {

// The plant in normalised form: x'' + 2 zeta w x' + w^2 x = w^2 gain u, u the signed duty.
// Documented ranges (checked by make_model):
struct ModelSpec {
  std::uint32_t omega_urad_s = 0;     // natural frequency w, 5e6 .. 5e8 urad/s (5 .. 500 rad/s)
  std::uint32_t zeta_ppm = 0;         // damping ratio in millionths, 0 .. 1'500'000
  std::int32_t gain_nm_per_duty = 0;  // rest position at 100 % duty, 1e3 .. 2^29 nm
  std::uint32_t tick_us = 100;        // scheduler tick, 20 .. 1000 us (so w * tick <= 0.5)
};

// The physical parameters in integer milli-units, for a board calibrated in SI values.
// Ranges: mass 1 mg .. 100 kg; damping 0 .. 1e3 N s/m; stiffness 1e-3 .. 1e6 N/m;
// force constant 1e-3 .. 100 N/A; resistance 1e-3 .. 1e3 ohm; supply 1e-3 .. 100 V.
struct PhysicalSpec {
  std::uint32_t mass_mg = 0;
  std::uint32_t damping_mns_per_m = 0;
  std::uint32_t stiffness_mn_per_m = 0;
  std::uint32_t force_constant_mn_per_a = 0;
  std::uint32_t resistance_mohm = 0;
  std::uint32_t supply_mv = 0;
  std::uint32_t tick_us = 100;
};

enum class ModelError : std::uint8_t {
  omega_out_of_range,
  zeta_out_of_range,
  gain_out_of_range,
  tick_out_of_range,
  physical_out_of_range,
  matrix_out_of_range,
};

constexpr const char* to_string(ModelError e) {
  switch (e) {
    case ModelError::omega_out_of_range: return "natural frequency outside 5..500 rad/s";
    case ModelError::zeta_out_of_range: return "damping ratio outside 0..1.5";
    case ModelError::gain_out_of_range: return "position gain outside 1 um..0.53 m per full duty";
    case ModelError::tick_out_of_range: return "tick outside 20..1000 us";
    case ModelError::physical_out_of_range: return "physical parameter outside its documented range";
    case ModelError::matrix_out_of_range: return "one-tick matrix outside the Q30 range";
  }
  return "unknown model error";
}

// A plant state: position x in nm and normalised velocity y = v / w in nm (so that the one-tick
// matrix has entries of order one for every plant in range).
struct State {
  std::int32_t x_nm = 0;
  std::int32_t y_nm = 0;
  friend constexpr bool operator==(State, State) = default;
};

// 2x2 matrix in Q30 (entries in (-2, 2)).
struct Mat2 {
  std::int32_t a11, a12, a21, a22;
};

class Model {
 public:
  static constexpr unsigned kFrac = 30;
  static constexpr unsigned kPowers = 16;  // Phi^(2^k) for k < 16: arcs up to 65535 ticks
  static constexpr std::uint32_t kMaxArcTicks = (std::uint32_t{1} << kPowers) - 1;

  const ModelSpec& spec() const { return spec_; }
  const Mat2& power(unsigned k) const { return powers_[k]; }  // Phi^(2^k)
  // State reached from s after one step of 2^k ticks under a constant duty whose rest position
  // is eq_nm: s' = Phi^(2^k) (s - eq) + eq.
  [[gnu::always_inline]] constexpr State step(State s, std::int32_t eq_nm, unsigned k) const {
    // Products round half up (add 2^29, shift): branch-free, which the tick ISR wants. Over the
    // documented ranges (|x|, |eq|, |y| < 2^30, |entries| < 2) nothing overflows 64 bits and
    // the results fit int32.
    constexpr std::int64_t half = std::int64_t{1} << (kFrac - 1);
    const Mat2& m = powers_[k];
    // 32 x 32 -> 64-bit products (one smull/smlal each on a Cortex-M3).
    const std::int32_t dx = s.x_nm - eq_nm;
    const std::int32_t dy = s.y_nm;
    const std::int32_t nx =
        static_cast<std::int32_t>((std::int64_t{m.a11} * dx + std::int64_t{m.a12} * dy + half) >> kFrac) +
        eq_nm;
    const std::int32_t ny =
        static_cast<std::int32_t>((std::int64_t{m.a21} * dx + std::int64_t{m.a22} * dy + half) >> kFrac);
    return State{nx, ny};
  }
  // State after n <= kMaxArcTicks ticks under the duty whose rest position is eq_nm;
  // popcount(n) matrix-vector products.
  constexpr State advance(State s, std::int32_t eq_nm, std::uint32_t n) const {
    for (unsigned k = 0; n != 0 && k < kPowers; ++k, n >>= 1) {
      if ((n & 1u) != 0) s = step(s, eq_nm, k);
    }
    return s;
  }
  // Rest position held by a duty: gain * duty.
  constexpr std::int32_t rest_nm(Duty d) const {
    return static_cast<std::int32_t>(fx::mul_q(spec_.gain_nm_per_duty, d.q16(), 16));
  }
  // Response to a unit duty held for one tick from rest, in nm * 2^12 per full duty:
  // gamma = (I - Phi) (gain, 0).
  constexpr std::int64_t gamma_x_q12() const { return gamma_x_q12_; }
  constexpr std::int64_t gamma_y_q12() const { return gamma_y_q12_; }

  friend constexpr Expected<Model, ModelError> make_model(const ModelSpec& spec);

 private:
  ModelSpec spec_{};
  std::array<Mat2, kPowers> powers_{};
  std::int64_t gamma_x_q12_ = 0;
  std::int64_t gamma_y_q12_ = 0;
};

namespace detail {

struct WideMat {
  std::int64_t a11, a12, a21, a22;
};

constexpr WideMat mul(const WideMat& p, const WideMat& q) {
  constexpr unsigned f = Model::kFrac;
  return WideMat{fx::mul_q(p.a11, q.a11, f) + fx::mul_q(p.a12, q.a21, f),
                 fx::mul_q(p.a11, q.a12, f) + fx::mul_q(p.a12, q.a22, f),
                 fx::mul_q(p.a21, q.a11, f) + fx::mul_q(p.a22, q.a21, f),
                 fx::mul_q(p.a21, q.a12, f) + fx::mul_q(p.a22, q.a22, f)};
}

constexpr bool fits_q30(const WideMat& m) {
  constexpr std::int64_t lim = std::int64_t{1} << 31;
  return fx::abs64(m.a11) < lim && fx::abs64(m.a12) < lim && fx::abs64(m.a21) < lim && fx::abs64(m.a22) < lim;
}

}  // namespace detail

// Builds the one-tick matrix Phi = exp(theta [[0, 1], [-1, -2 zeta]]), theta = w * tick, by its
// Taylor series, then its powers Phi^(2^k) by squaring.
constexpr Expected<Model, ModelError> make_model(const ModelSpec& spec) {
  using R = Expected<Model, ModelError>;
  if (spec.omega_urad_s < 5'000'000u || spec.omega_urad_s > 500'000'000u)
    return R::failure(ModelError::omega_out_of_range);
  if (spec.zeta_ppm > 1'500'000u) return R::failure(ModelError::zeta_out_of_range);
  if (spec.gain_nm_per_duty < 1000 || spec.gain_nm_per_duty > (1 << 29))
    return R::failure(ModelError::gain_out_of_range);
  if (spec.tick_us < 20 || spec.tick_us > 1000) return R::failure(ModelError::tick_out_of_range);
  // theta in Q30 = w[urad/s] * tick[us] * 2^30 / 1e12 = w * tick * 2^18 / 5^12.
  const std::uint64_t w_tick = std::uint64_t{spec.omega_urad_s} * spec.tick_us;  // < 2^39
  const std::int64_t theta = static_cast<std::int64_t>((w_tick * (1u << 18) + 122'070'312u) / 244'140'625u);
  if (theta > (std::int64_t{1} << 29)) return R::failure(ModelError::tick_out_of_range);
  const std::int64_t two_zeta_theta = fx::div_round(theta * 2 * spec.zeta_ppm, 1'000'000);

  // |x| <= 0.5 * (1 + 3) = 2 over the documented range: 26 terms reach 2^26/26! < 2^-60, and
  // summing directly (no scaling and squaring) keeps the error within a few LSB of Q30.
  const detail::WideMat x{0, theta, -theta, -two_zeta_theta};
  constexpr std::int64_t one = std::int64_t{1} << Model::kFrac;
  detail::WideMat sum{one, 0, 0, one};
  detail::WideMat term{one, 0, 0, one};
  for (std::int64_t n = 1; n <= 26; ++n) {
    term = detail::mul(term, x);
    term = detail::WideMat{fx::div_round(term.a11, n), fx::div_round(term.a12, n), fx::div_round(term.a21, n),
                           fx::div_round(term.a22, n)};
    sum = detail::WideMat{sum.a11 + term.a11, sum.a12 + term.a12, sum.a21 + term.a21, sum.a22 + term.a22};
  }

  Model m;
  m.spec_ = spec;
  detail::WideMat p = sum;
  for (unsigned k = 0; k < Model::kPowers; ++k) {
    if (!detail::fits_q30(p)) return R::failure(ModelError::matrix_out_of_range);
    m.powers_[k] = Mat2{static_cast<std::int32_t>(p.a11), static_cast<std::int32_t>(p.a12),
                        static_cast<std::int32_t>(p.a21), static_cast<std::int32_t>(p.a22)};
    p = detail::mul(p, p);
  }
  // gamma = (I - Phi)(gain, 0): (1 - a11) gain, -a21 gain, kept with 12 fractional bits of nm.
  const Mat2& phi = m.powers_[0];
  m.gamma_x_q12_ = fx::shift_round((one - phi.a11) * spec.gain_nm_per_duty, Model::kFrac - 12);
  m.gamma_y_q12_ = fx::shift_round(-std::int64_t{phi.a21} * spec.gain_nm_per_duty, Model::kFrac - 12);
  return m;
}

// Converts physical milli-unit parameters: w = sqrt(k/m), zeta = c / (2 m w),
// gain = Kf V / (R k). All intermediates stay within 64 bits over the documented ranges.
constexpr Expected<ModelSpec, ModelError> model_spec_from_physical(const PhysicalSpec& p) {
  using R = Expected<ModelSpec, ModelError>;
  const bool in_range = p.mass_mg >= 1 && p.mass_mg <= 100'000'000u && p.damping_mns_per_m <= 1'000'000u &&
                        p.stiffness_mn_per_m >= 1 && p.stiffness_mn_per_m <= 1'000'000'000u &&
                        p.force_constant_mn_per_a >= 1 && p.force_constant_mn_per_a <= 100'000u &&
                        p.resistance_mohm >= 1 && p.resistance_mohm <= 1'000'000u && p.supply_mv >= 1 &&
                        p.supply_mv <= 100'000u;
  if (!in_range) return R::failure(ModelError::physical_out_of_range);
  // w^2 [rad^2/s^2] = 1e3 k / m, so w [urad/s] = sqrt(1e15 k / m); split to stay within 64 bits.
  const std::uint64_t w2_q = std::uint64_t{p.stiffness_mn_per_m} * 1'000'000'000u / p.mass_mg;  // 1e6 w^2
  if (w2_q > (std::uint64_t{1} << 62) / 1'000'000u) return R::failure(ModelError::omega_out_of_range);
  const std::uint64_t w_urad = fx::isqrt(w2_q * 1'000'000u);  // sqrt(1e12 w^2) = 1e6 w
  if (w_urad < 5'000'000u || w_urad > 500'000'000u) return R::failure(ModelError::omega_out_of_range);
  // c/m [1/s] = 1e3 c / m; zeta = (c/m) / (2 w); zeta_ppm = 1e6 (c/m) * 1e6 / (2 w_urad).
  const std::uint64_t c_over_m_u =
      std::uint64_t{p.damping_mns_per_m} * 1'000'000'000u / p.mass_mg;  // 1e6 c/m
  if (c_over_m_u > (std::uint64_t{1} << 43)) return R::failure(ModelError::zeta_out_of_range);
  const std::uint64_t zeta_ppm = (c_over_m_u * 1'000'000u + w_urad) / (2 * w_urad);
  if (zeta_ppm > 1'500'000u) return R::failure(ModelError::zeta_out_of_range);
  const std::uint64_t num = std::uint64_t{p.force_constant_mn_per_a} * p.supply_mv;  // <= 1e10
  const std::uint64_t den = std::uint64_t{p.resistance_mohm} * p.stiffness_mn_per_m;
  const std::uint64_t gain_nm = (num * 1'000'000'000u + den / 2) / den;
  if (gain_nm < 1000 || gain_nm > (1u << 29)) return R::failure(ModelError::gain_out_of_range);
  return ModelSpec{static_cast<std::uint32_t>(w_urad), static_cast<std::uint32_t>(zeta_ppm),
                   static_cast<std::int32_t>(gain_nm), p.tick_us};
}

}  // namespace ldm
