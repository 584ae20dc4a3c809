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
  // step() is exact when |eq| + |(x - eq, y)| <= kStepReach (Euclidean norm, nm).
  static constexpr std::int64_t kStepReach = (std::int64_t{1} << 31) - (std::int64_t{1} << 10);

  constexpr const ModelSpec& spec() const { return spec_; }
  constexpr const Mat2& power(unsigned k) const { return powers_[k]; }  // Phi^(2^k)
  // State reached from s after one step of 2^k ticks under a constant duty whose rest position
  // is eq_nm: s' = Phi^(2^k) (s - eq) + eq, each coordinate rounded to the nearest nm.
  //
  // Range: exact whenever in_step_range(s, eq_nm), that is |eq| + |(x - eq, y)| <= kStepReach
  // (2^31 - 2^10, Euclidean norm), for every k: every stored power is within 1 LSB of the exact
  // matrix, which never lengthens a vector (d/dt |(x - eq, y)|^2 = -4 zeta w y^2 <= 0), so
  // |Phi d| <= |d| + 5 and nothing leaves int32; the 64-bit sums stay below 2^63. In particular
  // it is exact for |x|, |y| <= 3 * 2^28 with any duty's rest (|eq| <= gain <= 2^29). Outside
  // the range the result is wrong (it wraps), never undefined behaviour: check in_step_range
  // where the inputs are not known to be in range (the planner's frame keeps its own states
  // within 2^30 + 2^30 / 3 by construction).
  [[gnu::always_inline]] constexpr State step(State s, std::int32_t eq_nm, unsigned k) const {
    // Products round half up (add 2^29, shift): branch-free, which the tick ISR wants.
    constexpr std::int64_t half = std::int64_t{1} << (kFrac - 1);
    const Mat2& m = powers_[k];
    // Differences and sums wrap (unsigned) instead of overflowing; in range they are exact.
    const std::int32_t dx = wrap(static_cast<std::uint32_t>(s.x_nm) - static_cast<std::uint32_t>(eq_nm));
    const std::int32_t dy = s.y_nm;
    // 32 x 32 -> 64-bit products (one smull/smlal each on a Cortex-M3).
    const auto px =
        static_cast<std::uint32_t>((std::int64_t{m.a11} * dx + std::int64_t{m.a12} * dy + half) >> kFrac);
    const auto py =
        static_cast<std::uint32_t>((std::int64_t{m.a21} * dx + std::int64_t{m.a22} * dy + half) >> kFrac);
    return State{wrap(px + static_cast<std::uint32_t>(eq_nm)), wrap(py)};
  }
  // True when step(s, eq_nm, k) is exact for every k (see step).
  static constexpr bool in_step_range(State s, std::int32_t eq_nm) {
    const std::int64_t dx = std::int64_t{s.x_nm} - eq_nm;
    const std::int64_t dy = s.y_nm;
    const std::int64_t room = kStepReach - fx::abs64(eq_nm);  // > 0: |eq| < 2^31
    const auto d2 = static_cast<std::uint64_t>(dx * dx) + static_cast<std::uint64_t>(dy * dy);  // < 2^64
    return d2 <= static_cast<std::uint64_t>(room * room);
  }
  // State after n <= kMaxArcTicks ticks under the duty whose rest position is eq_nm;
  // popcount(n) matrix-vector products (each in range when the start is, see step).
  [[gnu::noinline]] constexpr State advance(State s, std::int32_t eq_nm, std::uint32_t n) const {
    for (unsigned k = 0; n != 0 && k < kPowers; ++k, n >>= 1) {
      if ((n & 1u) != 0) s = step(s, eq_nm, k);
    }
    return s;
  }
  // Rest position held by a duty: gain * duty, rounded to the nearest nm.
  constexpr std::int32_t rest_nm(Duty d) const {
    return static_cast<std::int32_t>(fx::mul_q(spec_.gain_nm_per_duty, d.q16(), 16));
  }
  // Response to a unit duty held for one tick from rest, in nm * 2^12 per full duty:
  // gamma = (I - Phi) (gain, 0). (The planner forms its own, finer, from power(0).)
  constexpr std::int64_t gamma_x_q12() const { return gamma_x_q12_; }
  constexpr std::int64_t gamma_y_q12() const { return gamma_y_q12_; }
  // The planner's gamma (planner_stages.hpp, Gamma): (I - Phi)(gain, 0) exactly, in nm * 2^-30
  // per full duty, scaled to about 2^28 for int32 steps: trim_response() * 2^(exp - 30) nm per
  // full duty, exp = trim_response_exp(). Built with the model, so a plan need not.
  constexpr State trim_response() const { return trim_response_; }
  constexpr int trim_response_exp() const { return trim_response_exp_; }

  friend constexpr Expected<Model, ModelError> make_model(const ModelSpec& spec);

 private:
  // uint32 -> int32 by two's complement (what the cast does in C++20, spelled out).
  static constexpr std::int32_t wrap(std::uint32_t v) {
    return v <= static_cast<std::uint32_t>(INT32_MAX)
               ? static_cast<std::int32_t>(v)
               : static_cast<std::int32_t>(v - 0x80000000u) + INT32_MIN;
  }

  ModelSpec spec_{};
  std::array<Mat2, kPowers> powers_{};
  std::int64_t gamma_x_q12_ = 0;
  std::int64_t gamma_y_q12_ = 0;
  State trim_response_{};
  int trim_response_exp_ = 0;
};

namespace detail {

// The model is built in Q60 (int64, 60 fractional bits) with 64 x 64 -> 128-bit products, so
// that every stored power is the exact one rounded to Q30: the error of an n-tick arc is then
// at most popcount(n) LSB instead of growing with n (squaring in Q30 doubled it each time, to
// ~2^15 LSB at the top power for slow plants on short ticks).
constexpr unsigned kWideFrac = 60;

// a * b / 2^60, rounded to nearest (ties away from zero); requires |a * b| < 2^123.
constexpr std::int64_t mul_q60(std::int64_t a, std::int64_t b) {
  const std::uint64_t x = fx::magnitude(a);
  const std::uint64_t y = fx::magnitude(b);
  const std::uint64_t x0 = x & 0xFFFFFFFFu, x1 = x >> 32, y0 = y & 0xFFFFFFFFu, y1 = y >> 32;
  const std::uint64_t p00 = x0 * y0, p01 = x0 * y1, p10 = x1 * y0, p11 = x1 * y1;
  const std::uint64_t mid = (p00 >> 32) + (p01 & 0xFFFFFFFFu) + (p10 & 0xFFFFFFFFu);  // < 3 * 2^32
  std::uint64_t lo = (mid << 32) | (p00 & 0xFFFFFFFFu);
  std::uint64_t hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
  const std::uint64_t rounded = lo + (std::uint64_t{1} << (kWideFrac - 1));
  if (rounded < lo) ++hi;
  lo = rounded;
  const std::uint64_t q = (hi << (64 - kWideFrac)) | (lo >> kWideFrac);
  return (a < 0) != (b < 0) ? -static_cast<std::int64_t>(q) : static_cast<std::int64_t>(q);
}

// a * 2^shift / d rounded to nearest, for a < 2^40, 0 < d < 2^32 and a result below 2^63:
// long division in 16-bit steps, so nothing overflows.
constexpr std::uint64_t shl_div_round(std::uint64_t a, unsigned shift, std::uint64_t d) {
  std::uint64_t r = 0;
  std::uint64_t q = fx::udiv64(a, d, &r);
  while (shift > 0) {
    const unsigned s = shift < 16 ? shift : 16;
    q = (q << s) | fx::udiv64(r << s, d, &r);  // r << s < 2^48
    shift -= s;
  }
  return 2 * r >= d ? q + 1 : q;
}

struct WideMat {
  std::int64_t a11, a12, a21, a22;
};

constexpr WideMat mul(const WideMat& p, const WideMat& q) {
  return WideMat{mul_q60(p.a11, q.a11) + mul_q60(p.a12, q.a21), mul_q60(p.a11, q.a12) + mul_q60(p.a12, q.a22),
                 mul_q60(p.a21, q.a11) + mul_q60(p.a22, q.a21),
                 mul_q60(p.a21, q.a12) + mul_q60(p.a22, q.a22)};
}

// Q60 -> Q30, rounded; false when an entry is outside (-2, 2).
constexpr bool to_q30(const WideMat& w, Mat2& out) {
  constexpr unsigned drop = kWideFrac - Model::kFrac;
  const std::int64_t v[4] = {fx::shift_round(w.a11, drop), fx::shift_round(w.a12, drop),
                             fx::shift_round(w.a21, drop), fx::shift_round(w.a22, drop)};
  for (const std::int64_t e : v)
    if (fx::abs64(e) >= (std::int64_t{1} << 31)) return false;
  out = Mat2{static_cast<std::int32_t>(v[0]), static_cast<std::int32_t>(v[1]),
             static_cast<std::int32_t>(v[2]), static_cast<std::int32_t>(v[3])};
  return true;
}

}  // namespace detail

// Builds the one-tick matrix Phi = exp(theta [[0, 1], [-1, -2 zeta]]), theta = w * tick, by its
// Taylor series in Q60, then its powers Phi^(2^k) by squaring in Q60, each rounded to Q30.
constexpr Expected<Model, ModelError> make_model(const ModelSpec& spec) {
  using R = Expected<Model, ModelError>;
  if (spec.omega_urad_s < 5'000'000u || spec.omega_urad_s > 500'000'000u)
    return R::failure(ModelError::omega_out_of_range);
  if (spec.zeta_ppm > 1'500'000u) return R::failure(ModelError::zeta_out_of_range);
  if (spec.gain_nm_per_duty < 1000 || spec.gain_nm_per_duty > (1 << 29))
    return R::failure(ModelError::gain_out_of_range);
  if (spec.tick_us < 20 || spec.tick_us > 1000) return R::failure(ModelError::tick_out_of_range);
  constexpr unsigned f = detail::kWideFrac;
  // theta in Q60 = w[urad/s] * tick[us] * 2^60 / 1e12 = w * tick * 2^48 / 5^12.
  const std::uint64_t w_tick = std::uint64_t{spec.omega_urad_s} * spec.tick_us;  // < 2^39
  const auto theta = static_cast<std::int64_t>(detail::shl_div_round(w_tick, 48, 244'140'625u));
  if (theta > (std::int64_t{1} << (f - 1))) return R::failure(ModelError::tick_out_of_range);
  // 2 zeta in Q60 = zeta_ppm * 2^61 / 1e6 = zeta_ppm * 2^55 / 5^6 (<= 3 * 2^60).
  const auto two_zeta = static_cast<std::int64_t>(detail::shl_div_round(spec.zeta_ppm, 55, 15'625u));
  const std::int64_t two_zeta_theta = detail::mul_q60(theta, two_zeta);

  // The row sums of x are at most 0.5 * (1 + 3) = 2 over the documented range, so the entries
  // of term * x stay below 4 (inside Q60's +-8), and 30 terms reach 2^30 / 30! < 2^-77.
  const detail::WideMat x{0, theta, -theta, -two_zeta_theta};
  constexpr std::int64_t one = std::int64_t{1} << f;
  detail::WideMat sum{one, 0, 0, one};
  detail::WideMat term{one, 0, 0, one};
  for (std::int64_t n = 1; n <= 30; ++n) {
    term = detail::mul(term, x);
    term = detail::WideMat{fx::div_round(term.a11, n), fx::div_round(term.a12, n), fx::div_round(term.a21, n),
                           fx::div_round(term.a22, n)};
    sum = detail::WideMat{sum.a11 + term.a11, sum.a12 + term.a12, sum.a21 + term.a21, sum.a22 + term.a22};
  }

  Model m;
  m.spec_ = spec;
  detail::WideMat p = sum;
  for (unsigned k = 0; k < Model::kPowers; ++k) {
    if (!detail::to_q30(p, m.powers_[k])) return R::failure(ModelError::matrix_out_of_range);
    p = detail::mul(p, p);
  }
  // gamma = (I - Phi)(gain, 0): (1 - a11) gain, -a21 gain, kept with 12 fractional bits of nm.
  const Mat2& phi = m.powers_[0];
  constexpr std::int64_t one_q30 = std::int64_t{1} << Model::kFrac;
  const std::int64_t gx = (one_q30 - phi.a11) * spec.gain_nm_per_duty;  // < 2^61
  const std::int64_t gy = -std::int64_t{phi.a21} * spec.gain_nm_per_duty;
  m.gamma_x_q12_ = fx::shift_round(gx, Model::kFrac - 12);
  m.gamma_y_q12_ = fx::shift_round(gy, Model::kFrac - 12);
  // The planner's: the larger of |gx|, |gy| scaled to 28 bits (rounded when scaled down).
  const std::uint64_t big = fx::magnitude(gx) > fx::magnitude(gy) ? fx::magnitude(gx) : fx::magnitude(gy);
  const int exp = static_cast<int>(fx::bit_length(big)) - 28;
  const auto scale = [exp](std::int64_t v) {
    return static_cast<std::int32_t>(exp > 0 ? fx::shift_round(v, static_cast<unsigned>(exp))
                                             : v * (std::int64_t{1} << -exp));
  };
  m.trim_response_ = State{scale(gx), scale(gy)};
  m.trim_response_exp_ = exp;
  return m;
}

// Converts physical milli-unit parameters: w = sqrt(k/m), zeta = c / (2 m w),
// gain = Kf V / (R k). All intermediates stay within 64 bits over the documented ranges; the
// divisions are fx::udiv64 (no 64-bit division from the library).
constexpr Expected<ModelSpec, ModelError> model_spec_from_physical(const PhysicalSpec& p) {
  using R = Expected<ModelSpec, ModelError>;
  const bool in_range = p.mass_mg >= 1 && p.mass_mg <= 100'000'000u && p.damping_mns_per_m <= 1'000'000u &&
                        p.stiffness_mn_per_m >= 1 && p.stiffness_mn_per_m <= 1'000'000'000u &&
                        p.force_constant_mn_per_a >= 1 && p.force_constant_mn_per_a <= 100'000u &&
                        p.resistance_mohm >= 1 && p.resistance_mohm <= 1'000'000u && p.supply_mv >= 1 &&
                        p.supply_mv <= 100'000u;
  if (!in_range) return R::failure(ModelError::physical_out_of_range);
  // w^2 [rad^2/s^2] = 1e3 k / m, so w [urad/s] = sqrt(1e15 k / m); split to stay within 64 bits.
  const std::uint64_t w2_q =
      fx::udiv64(std::uint64_t{p.stiffness_mn_per_m} * 1'000'000'000u, p.mass_mg);  // 1e6 w^2
  if (w2_q > (std::uint64_t{1} << 62) / 1'000'000u) return R::failure(ModelError::omega_out_of_range);
  const std::uint64_t w_urad = fx::isqrt(w2_q * 1'000'000u);  // sqrt(1e12 w^2) = 1e6 w
  if (w_urad < 5'000'000u || w_urad > 500'000'000u) return R::failure(ModelError::omega_out_of_range);
  // c/m [1/s] = 1e3 c / m; zeta = (c/m) / (2 w); zeta_ppm = 1e6 (c/m) * 1e6 / (2 w_urad).
  const std::uint64_t c_over_m_u =
      fx::udiv64(std::uint64_t{p.damping_mns_per_m} * 1'000'000'000u, p.mass_mg);  // 1e6 c/m
  if (c_over_m_u > (std::uint64_t{1} << 43)) return R::failure(ModelError::zeta_out_of_range);
  const std::uint64_t zeta_ppm = fx::udiv64(c_over_m_u * 1'000'000u + w_urad, 2 * w_urad);
  if (zeta_ppm > 1'500'000u) return R::failure(ModelError::zeta_out_of_range);
  const std::uint64_t num = std::uint64_t{p.force_constant_mn_per_a} * p.supply_mv;  // <= 1e10
  const std::uint64_t den = std::uint64_t{p.resistance_mohm} * p.stiffness_mn_per_m;
  const std::uint64_t gain_nm = fx::udiv64(num * 1'000'000'000u + den / 2, den);
  if (gain_nm < 1000 || gain_nm > (1u << 29)) return R::failure(ModelError::gain_out_of_range);
  return ModelSpec{static_cast<std::uint32_t>(w_urad), static_cast<std::uint32_t>(zeta_ppm),
                   static_cast<std::int32_t>(gain_nm), p.tick_us};
}

}  // namespace ldm
