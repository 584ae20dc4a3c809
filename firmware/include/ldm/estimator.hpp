// Sensorless state estimate: the firmware's own model propagated with the duty applied each
// tick, so a new target can be planned from the moving state.
#pragma once

#include "ldm/model.hpp"
#include "ldm/units.hpp"

namespace ldm {

class Estimator {
 public:
  constexpr explicit Estimator(const Model& model, State initial = {}) : model_{&model}, state_{initial} {}
  // One tick under the duty that was applied during it (0 while the bridge is off).
  constexpr void advance(Duty applied) {
    if (applied != duty_) {  // the rest position changes only with the stage
      duty_ = applied;
      rest_nm_ = model_->rest_nm(applied);
    }
    state_ = model_->step(state_, rest_nm_, 0);
  }
  constexpr State state() const { return state_; }
  constexpr void reset(State s) { state_ = s; }

 private:
  const Model* model_;
  State state_;
  Duty duty_{};
  std::int32_t rest_nm_ = 0;
};

}  // namespace ldm
