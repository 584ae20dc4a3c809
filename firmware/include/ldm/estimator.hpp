// Sensorless state estimate: the firmware's own model propagated with the duty applied each
// tick, so a new target can be planned from the moving state.
#pragma once

#include "ldm/curve.hpp"
#include "ldm/model.hpp"
#include "ldm/units.hpp"

namespace ldm {

class Estimator {
 public:
  // With a static curve (curve.hpp) each duty's rest is the curve's (Curve::rest_nm), the
  // dynamics about it the model's; without one the model's gain (Model::rest_nm).
  constexpr explicit Estimator(const Model& model, State initial = {}, const Curve* curve = nullptr)
      : model_{&model},
        curve_{curve},
        state_{initial},
        rest_nm_{curve != nullptr ? curve->rest_nm(Duty{}) : 0} {}
  // One tick under the duty that was applied during it (0 while the bridge is off).
  constexpr void advance(Duty applied) {
    if (applied != duty_) {  // the rest position changes only with the stage
      duty_ = applied;
      rest_nm_ = rest_of(applied);
    }
    state_ = model_->step(state_, rest_nm_, 0);
  }
  constexpr State state() const { return state_; }
  constexpr void reset(State s) { state_ = s; }
  // The curve the rests come from (nullptr: the model's gain).
  constexpr const Curve* curve() const { return curve_; }
  // Takes the rests from `c` (nullptr: the model's gain) from now on. The duty held (the last
  // one advanced with) keeps its place relative to its rest: the position moves by the change of
  // that duty's rest, the velocity stays, so at rest held by d the estimate becomes c's rest of d.
  // |new rest| < 2^30 + 2 and the deviation from rest is a motion's, so the sum fits.
  constexpr void set_curve(const Curve* c) {
    const std::int32_t old_rest = rest_nm_;
    curve_ = c;
    rest_nm_ = rest_of(duty_);
    state_.x_nm = static_cast<std::int32_t>(std::int64_t{state_.x_nm} - old_rest + rest_nm_);
  }

 private:
  constexpr std::int32_t rest_of(Duty d) const {
    return curve_ != nullptr ? curve_->rest_nm(d) : model_->rest_nm(d);
  }

  const Model* model_;
  const Curve* curve_;
  State state_;
  Duty duty_{};
  std::int32_t rest_nm_ = 0;
};

}  // namespace ldm
