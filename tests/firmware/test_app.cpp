// The firmware application on the host, against the exact host plant: commands through the
// queue, plans that start `lead` ticks later from the predicted state, the driver's wake time,
// the fault latch and its clearing, reset causes, refusals with their reasons, the watchdog,
// and plans made again when they come late or were predicted along a playback that changed.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <memory>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/predict.hpp"

namespace {

using namespace ldm;
using Kind = hal::BridgeEvent::Kind;

constexpr double kGain = 0.010 / 0.15;
constexpr std::uint32_t kLead = 4;

using Dog = hal::FakeWatchdog;

using TestApp = App<hal::FakeBridge, Dog, hal::SpinLock>;

struct Rig {
  Model model = make_model(ModelSpec{50'000'000, 300'000, 66'666'667, 100}).value();
  hal::FakeClock clock;
  // A period of 65536 counts makes the bridge's duty exactly the Q16 duty.
  hal::FakeBridge bridge{clock, 65536};
  hal::SpinLock lock;
  Dog dog;
  TestApp app;
  std::unique_ptr<host::Plant> plant = host::make_ideal_plant(host::plant_from_dynamics(50.0, 0.3, kGain));

  explicit Rig(std::uint32_t wake = 0, StartCause cause = StartCause::power_on)
      : app{bridge, dog, lock, model, AppConfig{Duty::from_centi_pct(6000), Ticks{kLead}, Ticks{wake}}} {
    plant->reset({});
    app.start(cause);
  }
  void tick(int n = 1, bool poll = true) {
    for (int i = 0; i < n; ++i) {
      app.on_tick();
      if (poll) app.poll();
      plant->advance(100e-6, bridge.applied_duty());
      clock.advance();
    }
  }
  static Command move_cmd(double mm) {
    Command c;
    c.target = PositionNm{static_cast<std::int32_t>(std::lround(mm * 1e6))};
    return c;
  }
  void move(double mm) { ASSERT_EQ(app.submit(move_cmd(mm)), Reject::none); }
  void command(CommandKind k) {
    Command c;
    c.kind = k;
    ASSERT_EQ(app.submit(c), Reject::none);
  }
  double x_mm() const { return plant->state().x_m * 1e3; }
  double v_mps() const { return plant->state().v_mps; }
  // Ticks at which the bridge was enabled.
  std::vector<std::uint32_t> enables() const {
    std::vector<std::uint32_t> at;
    for (const auto& e : bridge.events())
      if (e.kind == Kind::enable) at.push_back(e.tick.raw());
    return at;
  }
  std::vector<Refusal> refusals() {
    std::vector<Refusal> out;
    Refusal r;
    while (app.next_refusal(r)) out.push_back(r);
    return out;
  }
};

TEST(App, PowersOnSafeWithTheWatchdogRunning) {
  Rig r;
  EXPECT_TRUE(r.dog.started);
  EXPECT_FALSE(r.bridge.enabled());
  r.tick(10);
  EXPECT_FALSE(r.bridge.enabled());
  EXPECT_EQ(r.app.status().state, AppState::idle);
  EXPECT_EQ(r.app.status().fault, Fault::none);
}

TEST(App, PlanStartsLeadTicksAfterTheCommandAndLandsOnTarget) {
  Rig r;
  r.tick(3);
  r.move(8.0);
  r.tick(1);  // taken on tick 3; its plan starts at tick 3 + 1 + lead
  r.tick(kLead);
  EXPECT_FALSE(r.bridge.enabled());  // ticks 4..7 still idle
  r.tick(1);
  ASSERT_TRUE(r.bridge.enabled());
  EXPECT_EQ(r.enables(), (std::vector<std::uint32_t>{3 + 1 + kLead}));
  EXPECT_EQ(r.app.status().state, AppState::moving);
  EXPECT_FALSE(r.app.status().move_done);
  r.tick(600);
  const Status st = r.app.status();
  EXPECT_EQ(st.state, AppState::holding);
  EXPECT_TRUE(st.move_done);
  EXPECT_EQ(st.target.nm(), 8'000'000);
  EXPECT_NEAR(r.x_mm(), 8.0, 8.0 * 0.005);
  EXPECT_NEAR(r.v_mps(), 0.0, 1e-3);
  EXPECT_EQ(st.plans, 1u);
}

// A driver with a sleep pin: enabled `wake` ticks before the first stage at duty 0, which the
// estimator counts as no drive; the move still lands.
TEST(App, MoveFromIdleWaitsTheDriverWakeTimeWithTheBridgeEnabledAtZeroDuty) {
  constexpr std::uint32_t kWake = 10;
  Rig r{kWake};
  r.move(6.0);
  r.tick(1);  // tick 0 takes it: wake from tick 1 + lead, first stage at 1 + lead + wake
  r.tick(kLead);
  EXPECT_FALSE(r.bridge.enabled());
  r.tick(1);
  EXPECT_EQ(r.enables(), (std::vector<std::uint32_t>{1 + kLead}));
  for (std::uint32_t k = 0; k + 1 < kWake; ++k) {
    EXPECT_EQ(r.bridge.applied_duty(), 0.0)
        << "tick " << 1 + kLead + k << " drives before the driver is awake";
    EXPECT_EQ(r.app.status().state, AppState::moving);
    r.tick(1);
  }
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
  r.tick(1);  // tick 1 + lead + wake: the first stage
  EXPECT_GT(r.bridge.applied_duty(), 0.5);
  r.tick(900);
  EXPECT_NEAR(r.x_mm(), 6.0, 6.0 * 0.005);
  EXPECT_NEAR(r.v_mps(), 0.0, 1e-3);
  // Moves that start while the bridge drives need no wake: the retarget starts lead ticks after.
  const std::size_t before = r.enables().size();
  r.move(2.0);
  r.tick(1 + kLead + 600);
  EXPECT_EQ(r.enables().size(), before);
  EXPECT_NEAR(r.x_mm(), 2.0, 6.0 * 0.005);
}

TEST(App, RetargetMidMoveIsPlannedFromThePredictedStateAndLandsOnTheNewTarget) {
  Rig r;
  r.move(9.0);
  r.tick(60);  // well inside the move: the coil is moving fast
  ASSERT_GT(std::fabs(r.v_mps()), 0.1);
  r.move(-3.0);
  r.tick(800);
  EXPECT_NEAR(r.x_mm(), -3.0, 12.0 * 0.005);
  EXPECT_NEAR(r.v_mps(), 0.0, 1e-3);
  EXPECT_EQ(r.app.status().plans, 2u);
  EXPECT_EQ(r.app.status().late, 0u);
  EXPECT_EQ(r.app.status().outdated, 0u);
}

TEST(App, EstopLatchesRefusesMovesWithTheReasonAndClears) {
  Rig r;
  r.move(5.0);
  r.tick(50);
  r.command(CommandKind::estop);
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
  const auto refused = r.refusals();
  ASSERT_EQ(refused.size(), 1u);
  EXPECT_EQ(refused[0].command, CommandKind::move);
  EXPECT_EQ(refused[0].reason, Reject::in_fault);
  EXPECT_FALSE(r.bridge.enabled());
  r.command(CommandKind::clear_fault);
  r.tick(1);
  EXPECT_EQ(r.app.status().state, AppState::idle);
  EXPECT_EQ(r.app.status().fault, Fault::none);
  EXPECT_FALSE(r.bridge.enabled());  // clearing does not resume anything
  r.move(2.0);
  r.tick(900);
  EXPECT_TRUE(r.bridge.enabled());
  EXPECT_NEAR(r.x_mm(), 2.0, 2.0 * 0.005 + 2e-3);
}

// Issue: a clear arriving within the lead ticks of a move cancelled the move while the status
// reported the new target and holding.
TEST(App, ClearWithoutAFaultWithinTheLeadOfAMoveDoesNotCancelIt) {
  Rig r;
  r.move(4.0);
  r.tick(2);
  r.command(CommandKind::clear_fault);  // nothing to clear: a no-op
  r.tick(700);
  const Status st = r.app.status();
  EXPECT_NEAR(r.x_mm(), 4.0, 4.0 * 0.005);
  EXPECT_EQ(st.target.nm(), 4'000'000);
  EXPECT_TRUE(st.move_done);
  EXPECT_EQ(st.rejected, 0u);
}

// Issue: more commands in one tick than the queue holds were dropped without notice.
TEST(App, CommandsBeyondTheQueueAreRefusedWithTheReasonAndNoneIsLostSilently) {
  Rig r;
  int accepted = 0, refused = 0;
  for (int i = 1; i <= 10; ++i) {
    const Reject why = r.app.submit(Rig::move_cmd(0.5 * i));
    (why == Reject::none ? accepted : refused) += 1;
    if (why != Reject::none) {
      EXPECT_EQ(why, Reject::queue_full);
    }
  }
  EXPECT_EQ(accepted, 7);  // the queue holds QueueSize - 1 = 7
  EXPECT_EQ(refused, 3);
  r.tick(700);
  const Status st = r.app.status();
  EXPECT_EQ(st.rejected, 3u);
  EXPECT_EQ(st.last_reject, Reject::queue_full);
  EXPECT_EQ(st.superseded, 6u);  // the 7 queued moves came in one tick: the last one wins
  EXPECT_NEAR(r.x_mm(), 3.5, 3.5 * 0.005);
}

// The same ten moves from a built-in sequence, all due at one tick: the player waits for room
// instead of dropping, so the last one wins.
TEST(App, SequenceEntriesBeyondTheQueueWaitForRoomAndTheLastMoveWins) {
  Rig r;
  std::array<TimedCommand, 10> seq{};
  for (int i = 0; i < 10; ++i)
    seq[static_cast<std::size_t>(i)] = TimedCommand{5, Rig::move_cmd(0.5 * (i + 1))};
  for (int k = 0; k < 800; ++k) {
    r.app.play_sequence(seq);
    r.tick(1);
  }
  const Status st = r.app.status();
  EXPECT_EQ(st.rejected, 0u);
  EXPECT_EQ(st.target.nm(), 5'000'000);
  EXPECT_NEAR(r.x_mm(), 5.0, 5.0 * 0.005);
  EXPECT_NEAR(r.v_mps(), 0.0, 1e-3);
}

// Issue: two moves on consecutive ticks, the second planned after the first had started, was
// predicted from a snapshot without the first and rang (134 um off at 20 ms).
TEST(App, PlanPredictedAlongAPlaybackThatChangedIsPlannedAgain) {
  Rig r;
  r.move(3.0);
  r.tick(1);  // tick 0 takes the first move; poll plans it at once: starts at 1 + lead
  r.move(7.0);
  r.tick(1, /*poll=*/false);      // tick 1 takes the second: its snapshot has not the first
  r.tick(kLead, /*poll=*/false);  // ticks 2..5: the first starts at tick 5
  ASSERT_TRUE(r.bridge.enabled());
  r.app.poll();  // the second is planned now, after the first started, for tick 6
  r.tick(900);
  const Status st = r.app.status();
  EXPECT_EQ(st.outdated, 1u);
  EXPECT_EQ(st.late, 0u);
  EXPECT_TRUE(st.move_done);
  EXPECT_NEAR(r.x_mm(), 7.0, 1e-3);  // within 1 um: no ringing left
  EXPECT_NEAR(r.v_mps(), 0.0, 1e-4);
}

TEST(App, UnholdableTargetIsRefusedWithTheReasonAndTheHoldStays) {
  Rig r;
  r.move(5.0);
  r.tick(600);
  const double held = r.x_mm();
  r.move(60.0);  // needs 90 % hold duty with a 60 % limit
  r.tick(50);
  const Status st = r.app.status();
  EXPECT_EQ(st.last_reject, Reject::plan_failed);
  EXPECT_EQ(st.last_plan_error, PlanError::target_not_holdable);
  const auto refused = r.refusals();
  ASSERT_EQ(refused.size(), 1u);
  EXPECT_EQ(refused[0].reason, Reject::plan_failed);
  EXPECT_EQ(refused[0].plan_error, PlanError::target_not_holdable);
  // The refused move does not count: the status stays that of the move that plays on (its
  // target, done), so a host that reads it sees what the node does.
  EXPECT_TRUE(st.move_done);
  EXPECT_EQ(st.target.nm(), 5'000'000);
  EXPECT_NEAR(r.x_mm(), held, 1e-6);
}

TEST(App, PaperKindsAndUploadedStagesPlayThroughTheSamePath) {
  Rig r;
  Command c = Rig::move_cmd(5.0);
  c.profile = MoveProfile::quadruple;
  c.t1 = Ticks{200};
  c.t2 = Ticks{80};
  c.t3 = Ticks{20};
  ASSERT_EQ(r.app.submit(c), Reject::none);
  r.tick(2);
  const Profile& played = r.app.last_plan();
  ASSERT_EQ(played.size(), 4u);
  EXPECT_EQ(played[0].duty, Duty::from_centi_pct(6000));
  EXPECT_EQ(played[1].duty, -Duty::from_centi_pct(6000));
  EXPECT_EQ(played[1].length.count(), 80u);
  EXPECT_EQ(played[3].duty, Duty::from_q16(static_cast<std::int32_t>(std::lround(0.075 * 65536))));
  Profile stages;
  stages.push(Duty::from_centi_pct(-3000), Ticks{50});
  stages.push(Duty::from_centi_pct(1500), Ticks{0});
  ASSERT_EQ(r.app.submit_play(stages), Reject::none);
  r.tick(2);
  EXPECT_EQ(r.app.last_plan(), stages);
  // The status's target is the rest of the uploaded profile's hold, once planned.
  EXPECT_EQ(r.app.status().target.nm(), r.model.rest_nm(Duty::from_centi_pct(1500)));
  EXPECT_EQ(r.app.submit_play(Profile{}), Reject::invalid);
  EXPECT_EQ(r.app.status().plans, 2u);
}

TEST(App, WatchdogIsFedOnlyWhileTheTickRuns) {
  Rig r;
  r.tick(5);
  EXPECT_EQ(r.dog.feeds, 5);
  for (int i = 0; i < 10; ++i) r.app.poll();  // main loop alone, tick stopped
  EXPECT_EQ(r.dog.feeds, 5);
}

TEST(App, LatePlanIsDroppedAndPlannedAgainFromTheCurrentState) {
  Rig r;
  r.move(6.0);
  r.tick(10, /*poll=*/false);  // main loop stalled past the lead: the request is planned late
  r.tick(1);                   // ...now: its start tick has passed, the scheduler drops it
  r.tick(900);
  const Status st = r.app.status();
  EXPECT_GE(st.late, 1u);
  EXPECT_NEAR(r.x_mm(), 6.0, 6.0 * 0.005);
}

// After a watchdog reset, or a reset that followed a processor fault, the application starts
// latched in its safe state with that reason, refuses moves until a clear, then works.
TEST(App, AbnormalResetStartsLatchedWithTheReasonUntilCleared) {
  for (const auto& [cause, reason] : {std::pair{StartCause::watchdog_reset, Fault::watchdog_reset},
                                      {StartCause::fault_reset, Fault::cpu_fault}}) {
    Rig r{0, cause};
    EXPECT_EQ(r.app.status().state, AppState::fault);
    EXPECT_EQ(r.app.status().fault, reason);
    r.move(3.0);
    r.tick(200);
    EXPECT_FALSE(r.bridge.enabled());
    EXPECT_TRUE(r.enables().empty());
    EXPECT_EQ(r.app.status().last_reject, Reject::in_fault);
    r.command(CommandKind::clear_fault);
    r.move(3.0);
    r.tick(700);
    EXPECT_EQ(r.app.status().fault, Fault::none);
    EXPECT_NEAR(r.x_mm(), 3.0, 3.0 * 0.005);
  }
}

TEST(Predict, MatchesStepByStepPropagationAlongThePlayback) {
  const Model m = make_model(ModelSpec{120'000'000, 100'000, 66'666'667, 100}).value();
  Playback pb;
  pb.running = true;
  pb.profile.push(Duty::from_centi_pct(5000), Ticks{7});
  pb.profile.push(Duty::from_centi_pct(-4000), Ticks{0});  // zero-length stages never play
  pb.profile.push(Duty::from_centi_pct(-3000), Ticks{5});
  pb.profile.push(Duty::from_centi_pct(1000), Ticks{0});
  pb.cursor = Cursor{0, 3};  // the tick just played was in stage 0, with 3 more to come
  const State s0{1'000'000, -200'000};
  // Tick by tick, as the scheduler plays it, for 20 ticks (into the hold).
  State stepped = s0;
  Cursor c = pb.cursor;
  for (int i = 0; i < 20; ++i) {
    pb.profile.next_tick(c);
    stepped = m.step(stepped, m.rest_nm(pb.profile[c.stage].duty), 0);
  }
  EXPECT_TRUE(pb.profile.in_hold(c));
  const State predicted = predict(m, s0, pb, 20, Duty::full());
  EXPECT_NEAR(predicted.x_nm, stepped.x_nm, 8);
  EXPECT_NEAR(predicted.y_nm, stepped.y_nm, 8);
  // Bridge off: the free response.
  State free = s0;
  for (int i = 0; i < 20; ++i) free = m.step(free, 0, 0);
  pb.running = false;
  const State off = predict(m, s0, pb, 20, Duty::full());
  EXPECT_NEAR(off.x_nm, free.x_nm, 8);
}

TEST(Profile, CursorPlaysEachStageForItsTicksAndSkipsEmptyOnes) {
  Profile p;
  p.push(Duty::from_centi_pct(1000), Ticks{2});
  p.push(Duty::from_centi_pct(2000), Ticks{0});
  p.push(Duty::from_centi_pct(3000), Ticks{3});
  p.push(Duty::from_centi_pct(4000), Ticks{0});
  std::vector<int> stages;
  Cursor c = p.first_tick();
  stages.push_back(c.stage);
  for (int i = 0; i < 7; ++i) {
    p.next_tick(c);
    stages.push_back(c.stage);
  }
  EXPECT_EQ(stages, (std::vector<int>{0, 0, 2, 2, 2, 3, 3, 3}));
  Profile starts_empty;
  starts_empty.push(Duty::from_centi_pct(1000), Ticks{0});
  starts_empty.push(Duty::from_centi_pct(2000), Ticks{0});
  EXPECT_EQ(starts_empty.first_tick().stage, 1);
}

TEST(CommandQueue, HoldsCapacityMinusOneInOrder) {
  CommandQueue<4> q;
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(q.push(Rig::move_cmd(i)));
  EXPECT_TRUE(q.full());
  EXPECT_FALSE(q.push(Rig::move_cmd(9)));
  Command c;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(q.pop(c));
    EXPECT_EQ(c.target.nm(), i * 1'000'000);
  }
  EXPECT_FALSE(q.pop(c));
}

}  // namespace
