// The ideal plant: i = u V / R instantly, m x'' + c x' + k x = Kf i, solved exactly over each
// step by a zero-order hold (the closed-form 2x2 matrix exponential), at any damping ratio.
// Inductance, back-EMF, friction and the end stops are deliberately ignored: this is the model
// the paper's equations describe, and the firmware's planner is judged against it.
#include <cmath>
#include <memory>
#include <stdexcept>

#include "ldm/host/plant.hpp"
#include "plant_checks.hpp"

namespace ldm::host {
namespace {

// The state transition matrix [[xx, xv], [vx, vv]] over one step.
struct Transition {
  double xx, xv, vx, vv;
};

// e^{A t} for A = [[0, 1], [-w^2, -2 sigma]], written as e^{-sigma t} [C I + S (A + sigma I)].
// Because (A + sigma I)^2 = beta2 I with beta2 = sigma^2 - w^2, C = cosh(sqrt(beta2) t) and
// S = sinh(sqrt(beta2) t) / sqrt(beta2): cos and sin / wd when underdamped, and both are power
// series in q = beta2 t^2. Near critical damping the closed forms cancel (sin(wd t) / wd with
// wd -> 0), so there the series is used; it is exact at beta2 = 0.
Transition transition(double w_rad_s, double sigma_per_s, double t_s) {
  // (sigma - w)(sigma + w) keeps beta2 accurate when sigma is close to w.
  const double beta2 = (sigma_per_s - w_rad_s) * (sigma_per_s + w_rad_s);
  const double q = beta2 * t_s * t_s;
  double decayed_c = 0.0;  // e^{-sigma t} C
  double decayed_s = 0.0;  // e^{-sigma t} S
  if (std::fabs(q) <= 1.0) {
    // C = sum q^n / (2n)!, S / t = sum q^n / (2n + 1)!; for |q| <= 1 the 12th terms are < 1e-24.
    double c = 1.0;
    double s = 1.0;
    double term_c = 1.0;
    double term_s = 1.0;
    for (int n = 1; n <= 12; ++n) {
      const double two_n = 2.0 * n;
      term_c *= q / ((two_n - 1.0) * two_n);
      term_s *= q / (two_n * (two_n + 1.0));
      c += term_c;
      s += term_s;
    }
    const double decay = std::exp(-sigma_per_s * t_s);
    decayed_c = decay * c;
    decayed_s = decay * s * t_s;
  } else if (beta2 < 0.0) {
    const double wd_rad_s = std::sqrt(-beta2);
    const double decay = std::exp(-sigma_per_s * t_s);
    decayed_c = decay * std::cos(wd_rad_s * t_s);
    decayed_s = decay * std::sin(wd_rad_s * t_s) / wd_rad_s;
  } else {
    // Overdamped: two real decay rates. The slow one, sigma - mu, is computed as
    // w^2 / (sigma + mu) so it does not cancel, and the exponentials are combined before they
    // could overflow (cosh alone would for long steps).
    const double mu_per_s = std::sqrt(beta2);
    const double fast_per_s = sigma_per_s + mu_per_s;
    const double slow_per_s = w_rad_s * w_rad_s / fast_per_s;
    const double slow = std::exp(-slow_per_s * t_s);
    const double fast = std::exp(-fast_per_s * t_s);
    decayed_c = 0.5 * (slow + fast);
    decayed_s = (slow - fast) / (2.0 * mu_per_s);
  }
  return {decayed_c + sigma_per_s * decayed_s, decayed_s, -w_rad_s * w_rad_s * decayed_s,
          decayed_c - sigma_per_s * decayed_s};
}

class IdealPlant final : public Plant {
 public:
  explicit IdealPlant(const PlantParams& params)
      : params_(params),
        w_rad_s_(params.natural_frequency_rad_s()),
        sigma_per_s_(params.damping_ns_per_m / (2.0 * params.mass_kg)),
        gain_m_per_duty_(params.gain_m_per_duty()) {}

  void reset(const PlantState& state) override {
    state_ = state;
    time_s_ = 0.0;
  }

  void advance(double dt_s, double duty) override {
    detail::require_valid_step(dt_s, duty);
    if (dt_s == 0.0) return;
    // Callers step on a fixed tick, so the transition matrix is almost always the last one.
    if (dt_s != cached_dt_s_) {
      cached_ = transition(w_rad_s_, sigma_per_s_, dt_s);
      cached_dt_s_ = dt_s;
    }
    // With the duty held, the state relaxes towards rest at gain * duty: exact for any dt.
    const double rest_m = gain_m_per_duty_ * duty;
    const double offset_m = state_.x_m - rest_m;
    const double v_mps = state_.v_mps;
    state_.x_m = rest_m + cached_.xx * offset_m + cached_.xv * v_mps;
    state_.v_mps = cached_.vx * offset_m + cached_.vv * v_mps;
    state_.current_a = duty * params_.supply_v / params_.resistance_ohm;
    time_s_ += dt_s;
  }

  PlantState state() const override { return state_; }
  double time_s() const override { return time_s_; }

 private:
  PlantParams params_;
  double w_rad_s_;
  double sigma_per_s_;  // c / (2 m) = zeta w
  double gain_m_per_duty_;
  PlantState state_{};
  double time_s_ = 0.0;
  double cached_dt_s_ = -1.0;  // no step is negative, so the first advance computes the matrix
  Transition cached_{};
};

}  // namespace

std::unique_ptr<Plant> make_ideal_plant(const PlantParams& params) {
  detail::require_valid(params);
  // Inductance, back-EMF and friction only shape the motion, which is this model's point to
  // leave out; the stroke-dependent terms move the rests themselves, so ignoring them would judge
  // the firmware against the wrong plant.
  if (const auto message = params.ideal_refusal()) throw std::invalid_argument("ideal plant: " + *message);
  return std::make_unique<IdealPlant>(params);
}

}  // namespace ldm::host
