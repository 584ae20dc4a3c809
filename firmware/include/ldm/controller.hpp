// The controller: owns scheduler and estimator, validates move commands, plans them from the
// estimated (possibly moving) state and hands the profile to the scheduler.
#pragma once

#include "ldm/estimator.hpp"
#include "ldm/expected.hpp"
#include "ldm/model.hpp"
#include "ldm/planner.hpp"
#include "ldm/profile.hpp"
#include "ldm/scheduler.hpp"

namespace ldm {

template <hal::HBridge Bridge>
class Controller {
 public:
  Controller(Bridge& bridge, const Model& model, Duty limit, State initial = {})
      : model_{&model}, scheduler_{bridge, limit}, estimator_{model, initial} {}

  // Plans the time-optimal move from the state the next tick starts from and queues it for
  // that tick. Call between ticks (from the tick's own context, or with it masked).
  Expected<OptimalPlan, PlanError> move_to(PositionNm target) {
    auto plan = plan_optimal(*model_, estimator_.state(), target, scheduler_.limit());
    if (plan.ok()) scheduler_.submit(plan.value().profile, scheduler_.next_tick());
    return plan;
  }
  // Plays a caller-built profile (the paper's kinds, explicit stages) from the next tick.
  bool play(const Profile& profile) { return scheduler_.submit(profile, scheduler_.next_tick()); }

  // Tick ISR body: one scheduler tick, then the estimator follows the duty applied.
  Duty on_tick() {
    const Duty applied = scheduler_.on_tick();
    estimator_.advance(applied);
    return applied;
  }

  State estimate() const { return estimator_.state(); }
  Scheduler<Bridge>& scheduler() { return scheduler_; }
  const Scheduler<Bridge>& scheduler() const { return scheduler_; }
  const Model& model() const { return *model_; }

 private:
  const Model* model_;
  Scheduler<Bridge> scheduler_;
  Estimator estimator_;
};

}  // namespace ldm
