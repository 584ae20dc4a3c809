// The firmware application on the host: commands through the queue, plans that start `lead`
// ticks later from the predicted state, fault latch and clearing, refusals, watchdog feeding,
// and late plans replanned; the coil (the exact host plant) must end at rest on target.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "ldm/app.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/predict.hpp"

namespace {

using namespace ldm;

constexpr double kGain = 0.010 / 0.15;

struct Dog {
  void start() noexcept { started = true; }
  void feed() noexcept { ++feeds; }
  bool started = false;
  int feeds = 0;
};

struct Rig {
  Model model = make_model(ModelSpec{50'000'000, 300'000, 66'666'667, 100}).value();
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock};
  Dog dog;
  App<hal::FakeBridge, Dog> app{bridge, dog, model, Duty::from_centi_pct(6000), State{}, Ticks{4}};
  std::unique_ptr<host::Plant> plant = host::make_ideal_plant(host::plant_from_dynamics(50.0, 0.3, kGain));

  Rig() {
    plant->reset({});
    app.start();
  }
  void tick(int n = 1, bool poll = true) {
    for (int i = 0; i < n; ++i) {
      app.on_tick();
      if (poll) app.poll();
      plant->advance(100e-6, bridge.applied_duty());
      clock.advance();
    }
  }
  void move(double mm) {
    ASSERT_TRUE(app.commands().push({CommandKind::move, PositionNm{static_cast<std::int32_t>(mm * 1e6)}}));
  }
  void command(CommandKind k) { ASSERT_TRUE(app.commands().push({k, {}})); }
};

TEST(App, PowersOnSafeWithTheWatchdogRunning) {
  Rig r;
  EXPECT_TRUE(r.dog.started);
  EXPECT_FALSE(r.bridge.enabled());
  r.tick(10);
  EXPECT_FALSE(r.bridge.enabled());
  EXPECT_EQ(r.app.status().state, AppState::idle);
}

TEST(App, PlanStartsLeadTicksAfterTheCommandAndLandsOnTarget) {
  Rig r;
  r.tick(3);
  r.move(8.0);
  r.tick(1);  // the command is taken on this tick (tick 3); the plan starts at tick 3 + 1 + 4
  EXPECT_FALSE(r.bridge.enabled());
  r.tick(4);
  EXPECT_FALSE(r.bridge.enabled());  // ticks 4..7 still idle
  r.tick(1);
  ASSERT_TRUE(r.bridge.enabled());
  EXPECT_EQ(r.bridge.events()[1].tick.raw(), 8u);  // enable, right after power-on's disable
  EXPECT_EQ(r.app.status().state, AppState::moving);
  r.tick(600);
  EXPECT_EQ(r.app.status().state, AppState::holding);
  EXPECT_NEAR(r.plant->state().x_m, 0.008, 0.008 * 0.005);
  EXPECT_NEAR(r.plant->state().v_mps, 0.0, 1e-3);
  EXPECT_EQ(r.app.status().plans, 1u);
}

TEST(App, RetargetMidMoveIsPlannedFromThePredictedStateAndLandsOnTheNewTarget) {
  Rig r;
  r.move(9.0);
  r.tick(60);  // well inside the move: the coil is moving fast
  ASSERT_GT(std::fabs(r.plant->state().v_mps), 0.1);
  r.move(-3.0);
  r.tick(800);
  EXPECT_NEAR(r.plant->state().x_m, -0.003, 0.012 * 0.005);
  EXPECT_NEAR(r.plant->state().v_mps, 0.0, 1e-3);
  EXPECT_EQ(r.app.status().plans, 2u);
  EXPECT_EQ(r.app.status().stale, 0u);
}

TEST(App, FaultLatchesRefusesMovesAndClears) {
  Rig r;
  r.move(5.0);
  r.tick(50);
  r.command(CommandKind::fault);
  r.tick(1);
  EXPECT_FALSE(r.bridge.enabled());
  Status st = r.app.status();
  EXPECT_EQ(st.state, AppState::fault);
  EXPECT_EQ(st.fault, Fault::external);
  r.move(2.0);
  r.tick(20);
  st = r.app.status();
  EXPECT_EQ(st.rejected, 1u);
  EXPECT_EQ(st.last_reject, Reject::in_fault);
  EXPECT_FALSE(r.bridge.enabled());
  r.command(CommandKind::clear_fault);
  r.tick(1);
  EXPECT_EQ(r.app.status().state, AppState::idle);
  EXPECT_EQ(r.app.status().fault, Fault::none);
  r.move(2.0);
  r.tick(900);
  EXPECT_TRUE(r.bridge.enabled());
  EXPECT_NEAR(r.plant->state().x_m, 0.002, 0.002 * 0.005 + 2e-6);
}

TEST(App, UnholdableTargetIsRefusedWithTheReasonAndTheHoldStays) {
  Rig r;
  r.move(5.0);
  r.tick(600);
  const double held = r.plant->state().x_m;
  r.move(60.0);  // needs 90 % hold duty with a 60 % limit
  r.tick(50);
  const Status st = r.app.status();
  EXPECT_EQ(st.last_reject, Reject::plan_failed);
  EXPECT_EQ(st.last_plan_error, PlanError::target_not_holdable);
  EXPECT_NEAR(r.plant->state().x_m, held, 1e-6);
}

TEST(App, WatchdogIsFedOnlyWhileTheTickRuns) {
  Rig r;
  r.tick(5);
  EXPECT_EQ(r.dog.feeds, 5);
  for (int i = 0; i < 10; ++i) r.app.poll();  // main loop alone, tick stopped
  EXPECT_EQ(r.dog.feeds, 5);
}

TEST(App, LatePlanIsDroppedAndReplannedFromTheCurrentState) {
  Rig r;
  r.move(6.0);
  r.tick(10, /*poll=*/false);  // main loop stalled past the lead: the request is planned late
  r.tick(1);                   // ...now: its start tick has passed, the scheduler drops it
  r.tick(900);
  const Status st = r.app.status();
  EXPECT_GE(st.stale, 1u);
  EXPECT_NEAR(r.plant->state().x_m, 0.006, 0.006 * 0.005);
}

TEST(Predict, MatchesStepByStepPropagationAlongTheProfile) {
  const Model m = make_model(ModelSpec{120'000'000, 100'000, 66'666'667, 100}).value();
  Profile p;
  p.push(Duty::from_centi_pct(5000), Ticks{7});
  p.push(Duty::from_centi_pct(-4000), Ticks{0});  // zero-length stages are skipped
  p.push(Duty::from_centi_pct(-3000), Ticks{5});
  p.push(Duty::from_centi_pct(1000), Ticks{0});
  const State s0{1'000'000, -200'000};
  // Start inside stage 0 with 3 ticks left; predict 20 ticks (into the hold).
  State stepped = s0;
  const Duty seq[20] = {Duty::from_centi_pct(5000),  Duty::from_centi_pct(5000),  Duty::from_centi_pct(5000),
                        Duty::from_centi_pct(-3000), Duty::from_centi_pct(-3000), Duty::from_centi_pct(-3000),
                        Duty::from_centi_pct(-3000), Duty::from_centi_pct(-3000)};
  for (int i = 0; i < 20; ++i) {
    const Duty d = i < 8 ? seq[i] : Duty::from_centi_pct(1000);
    stepped = m.step(stepped, m.rest_nm(d), 0);
  }
  const State predicted = predict(m, s0, true, p, 0, 3, 20, Duty::full());
  EXPECT_NEAR(predicted.x_nm, stepped.x_nm, 8);
  EXPECT_NEAR(predicted.y_nm, stepped.y_nm, 8);
  // Bridge off: the free response.
  State free = s0;
  for (int i = 0; i < 20; ++i) free = m.step(free, 0, 0);
  const State off = predict(m, s0, false, p, 0, 3, 20, Duty::full());
  EXPECT_NEAR(off.x_nm, free.x_nm, 8);
}

TEST(CommandQueue, HoldsCapacityMinusOneInOrder) {
  CommandQueue<4> q;
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(q.push({CommandKind::move, PositionNm{i}}));
  EXPECT_FALSE(q.push({CommandKind::move, PositionNm{9}}));
  Command c;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(q.pop(c));
    EXPECT_EQ(c.target.nm(), i);
  }
  EXPECT_FALSE(q.pop(c));
}

}  // namespace
