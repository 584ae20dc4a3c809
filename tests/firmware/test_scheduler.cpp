// The duty-cycle scheduler against the recording fake bridge: stage timing to the tick, output
// writes, clamping, swaps at tick boundaries, the lock-free mailbox, and the fault latch.
#include <gtest/gtest.h>

#include <vector>

#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/scheduler.hpp"

namespace {

using namespace ldm;
using hal::BridgeEvent;
using Kind = hal::BridgeEvent::Kind;

struct Rig {
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, 1000};
  hal::SpinLock lock;
  Scheduler<hal::FakeBridge, hal::SpinLock> sched;
  explicit Rig(Duty limit = Duty::full(), Ticks wake = Ticks{0}) : sched{bridge, lock, limit, wake} {}
  // Submits to start at the next tick (or `in` ticks later), predicted along what plays now.
  bool submit(const Profile& p, std::uint32_t in = 0) {
    return sched.submit(p, sched.next_tick() + Ticks{in}, sched.basis());
  }
  // Runs n ticks, returning the duty (q16) of each.
  std::vector<std::int32_t> run(int n) {
    std::vector<std::int32_t> out;
    for (int i = 0; i < n; ++i) {
      out.push_back(sched.on_tick().q16());
      clock.advance();
    }
    return out;
  }
};

Profile three_stage() {
  Profile p;
  p.push(Duty::from_centi_pct(5000), Ticks{3});
  p.push(Duty::from_centi_pct(-2500), Ticks{2});
  p.push(Duty::from_centi_pct(1000), Ticks{0});
  return p;
}

TEST(Scheduler, PowersOnWithTheBridgeOffAndStaysIdle) {
  Rig r;
  ASSERT_EQ(r.bridge.events().size(), 1u);
  EXPECT_EQ(r.bridge.events()[0].kind, Kind::disable);
  EXPECT_EQ(r.run(5), std::vector<std::int32_t>(5, 0));
  EXPECT_EQ(r.bridge.events().size(), 1u);
  EXPECT_EQ(r.sched.state(), SchedulerState::idle);
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
}

TEST(Scheduler, PlaysEachStageForExactlyItsTicksAndHoldsTheLast) {
  Rig r;
  ASSERT_TRUE(r.submit(three_stage()));
  const std::int32_t a = Duty::from_centi_pct(5000).q16();
  const std::int32_t b = Duty::from_centi_pct(-2500).q16();
  const std::int32_t c = Duty::from_centi_pct(1000).q16();
  EXPECT_EQ(r.run(8), (std::vector<std::int32_t>{a, a, a, b, b, c, c, c}));
  // Outputs change only at stage boundaries; the direction flips with the compare at 0 first.
  // Enabling writes compare 0 first (while still off), so the bridge never drives an old duty.
  const std::vector<BridgeEvent> want{{TickStamp{0}, Kind::disable, 0},   {TickStamp{0}, Kind::compare, 0},
                                      {TickStamp{0}, Kind::enable, 1},    {TickStamp{0}, Kind::direction, 0},
                                      {TickStamp{0}, Kind::compare, 500}, {TickStamp{3}, Kind::compare, 0},
                                      {TickStamp{3}, Kind::direction, 1}, {TickStamp{3}, Kind::compare, 250},
                                      {TickStamp{5}, Kind::compare, 0},   {TickStamp{5}, Kind::direction, 0},
                                      {TickStamp{5}, Kind::compare, 100}};
  EXPECT_EQ(r.bridge.events(), want);
  EXPECT_EQ(r.sched.state(), SchedulerState::running);
}

TEST(Scheduler, ClampsEveryDutyToTheLimit) {
  Rig r{Duty::from_centi_pct(4000)};
  Profile p;
  p.push(Duty::full(), Ticks{1});
  p.push(-Duty::full(), Ticks{1});
  p.push(Duty::from_centi_pct(3000), Ticks{0});
  r.submit(p);
  const std::int32_t lim = Duty::from_centi_pct(4000).q16();
  EXPECT_EQ(r.run(3), (std::vector<std::int32_t>{lim, -lim, Duty::from_centi_pct(3000).q16()}));
  EXPECT_EQ(r.bridge.compare(), 300u);
}

TEST(Scheduler, SwapsOnlyAtTheRequestedTickBoundary) {
  Rig r;
  r.submit(single_stage(Duty::from_centi_pct(1000)));
  r.run(2);
  r.submit(single_stage(Duty::from_centi_pct(2000)), 3);
  const std::int32_t a = Duty::from_centi_pct(1000).q16();
  const std::int32_t b = Duty::from_centi_pct(2000).q16();
  EXPECT_EQ(r.run(5), (std::vector<std::int32_t>{a, a, a, b, b}));
}

TEST(Scheduler, LatestSubmissionWinsAndStaleOnesAreDropped) {
  Rig r;
  r.submit(single_stage(Duty::from_centi_pct(1000)));
  r.submit(single_stage(Duty::from_centi_pct(3000)));
  EXPECT_EQ(r.run(1)[0], Duty::from_centi_pct(3000).q16());
  // A profile whose start tick is already past never plays.
  r.sched.submit(single_stage(Duty::from_centi_pct(5000)), TickStamp{0}, r.sched.basis());
  EXPECT_EQ(r.run(2), (std::vector<std::int32_t>(2, Duty::from_centi_pct(3000).q16())));
  EXPECT_EQ(r.sched.late_profiles(), 1u);
  EXPECT_EQ(r.sched.outdated_profiles(), 0u);
}

TEST(Scheduler, FaultTurnsTheBridgeOffAndLatchesUntilCleared) {
  Rig r;
  r.submit(single_stage(Duty::from_centi_pct(2000)));
  r.run(2);
  r.sched.fault(Fault::external);
  EXPECT_FALSE(r.bridge.enabled());
  EXPECT_EQ(r.sched.fault_reason(), Fault::external);
  const std::size_t events = r.bridge.events().size();
  EXPECT_EQ(r.run(4), std::vector<std::int32_t>(4, 0));
  EXPECT_FALSE(r.submit(single_stage(Duty::from_centi_pct(2000))));
  EXPECT_EQ(r.bridge.events().size(), events);  // nothing written while latched
  EXPECT_TRUE(r.sched.clear_fault());
  EXPECT_EQ(r.sched.state(), SchedulerState::idle);
  EXPECT_EQ(r.sched.fault_reason(), Fault::none);
  EXPECT_EQ(r.run(2), std::vector<std::int32_t>(2, 0));  // still off: nothing queued
  EXPECT_FALSE(r.bridge.enabled());
  r.submit(single_stage(Duty::from_centi_pct(1500)));
  EXPECT_EQ(r.run(1)[0], Duty::from_centi_pct(1500).q16());
  EXPECT_TRUE(r.bridge.enabled());
}

TEST(Scheduler, ProfileQueuedBeforeAFaultNeverPlaysAfterClearing) {
  Rig r;
  r.submit(single_stage(Duty::from_centi_pct(2000)), 5);
  r.sched.fault(Fault::external);
  r.sched.clear_fault();
  EXPECT_EQ(r.run(8), std::vector<std::int32_t>(8, 0));
  EXPECT_FALSE(r.bridge.enabled());
}

TEST(Scheduler, BridgeErrorsAndEmptyProfilesFault) {
  Rig r;
  r.bridge.fail_next();
  r.submit(single_stage(Duty::from_centi_pct(2000)));
  EXPECT_EQ(r.run(1)[0], 0);
  EXPECT_EQ(r.sched.fault_reason(), Fault::bridge_io);
  EXPECT_FALSE(r.bridge.enabled());

  Rig e;
  e.submit(Profile{});
  e.run(1);
  EXPECT_EQ(e.sched.fault_reason(), Fault::invalid_profile);
}

TEST(Scheduler, AProfilePredictedAlongAnotherPlaybackIsDroppedAsOutdated) {
  Rig r;
  const Basis before = r.sched.basis();  // snapshot while idle
  r.submit(single_stage(Duty::from_centi_pct(1000)));
  r.run(1);  // something else started since `before`
  r.sched.submit(single_stage(Duty::from_centi_pct(3000)), r.sched.next_tick() + Ticks{2}, before);
  EXPECT_EQ(r.run(4), (std::vector<std::int32_t>(4, Duty::from_centi_pct(1000).q16())));
  EXPECT_EQ(r.sched.outdated_profiles(), 1u);
  // Predicted along what plays now: it starts.
  r.sched.submit(single_stage(Duty::from_centi_pct(3000)), r.sched.next_tick() + Ticks{2}, r.sched.basis());
  EXPECT_EQ(r.run(3)[2], Duty::from_centi_pct(3000).q16());
}

TEST(Scheduler, AFaultSinceTheBasisWasTakenDropsTheProfileEvenAfterAClear) {
  Rig r;
  const Basis before = r.sched.basis();
  r.sched.fault(Fault::external);
  r.sched.clear_fault();
  EXPECT_TRUE(r.sched.submit(single_stage(Duty::from_centi_pct(3000)), r.sched.next_tick(), before));
  EXPECT_EQ(r.run(3), std::vector<std::int32_t>(3, 0));
  EXPECT_FALSE(r.bridge.enabled());
}

TEST(Scheduler, WakesTheDriverAtZeroDutyBeforeAStartFromIdle) {
  Rig r{Duty::full(), Ticks{3}};
  r.submit(single_stage(Duty::from_centi_pct(2000)), 5);  // starts at tick 5, wakes at tick 2
  EXPECT_EQ(r.run(5), std::vector<std::int32_t>(5, 0));
  EXPECT_EQ(r.sched.state(), SchedulerState::waking);
  EXPECT_TRUE(r.bridge.enabled());
  EXPECT_EQ(r.bridge.compare(), 0u);
  const auto& ev = r.bridge.events();
  ASSERT_GE(ev.size(), 3u);
  EXPECT_EQ(ev[1], (BridgeEvent{TickStamp{2}, Kind::compare, 0}));
  EXPECT_EQ(ev[2], (BridgeEvent{TickStamp{2}, Kind::enable, 1}));
  EXPECT_EQ(r.run(1)[0], Duty::from_centi_pct(2000).q16());
  EXPECT_EQ(r.sched.state(), SchedulerState::running);
}

TEST(Scheduler, AStartFromIdleTooSoonToWakeTheDriverIsLate) {
  Rig r{Duty::full(), Ticks{3}};
  r.submit(single_stage(Duty::from_centi_pct(2000)), 1);  // only one tick to wake in
  EXPECT_EQ(r.run(4), std::vector<std::int32_t>(4, 0));
  EXPECT_EQ(r.sched.late_profiles(), 1u);
  EXPECT_FALSE(r.bridge.enabled());  // the woken driver is put back to sleep
  EXPECT_EQ(r.sched.state(), SchedulerState::idle);
}

TEST(Scheduler, ALatchedFaultKeepsItsFirstReasonAndClearWithoutFaultIsANoOp) {
  Rig r;
  EXPECT_FALSE(r.sched.clear_fault());
  r.sched.fault(Fault::bridge_io);
  r.sched.fault(Fault::external);
  EXPECT_EQ(r.sched.fault_reason(), Fault::bridge_io);
  EXPECT_TRUE(r.sched.clear_fault());
  EXPECT_EQ(r.sched.fault_reason(), Fault::none);
}

TEST(Scheduler, ASnapshotResolvesToThePlayingProfileUntilItsSlotIsFilledAgain) {
  Rig r;
  r.submit(three_stage());
  r.run(1);
  PlaybackSnapshot snap;
  r.sched.snapshot(snap);  // mid-move: stage 0, two ticks left
  ASSERT_TRUE(snap.running);
  Playback pb;
  ASSERT_TRUE(r.sched.resolve(snap, pb));
  EXPECT_EQ(pb.profile, three_stage());
  EXPECT_EQ(pb.cursor, (Cursor{0, 2}));
  // Other profiles start and their submissions cycle through every slot: the snapshot's profile
  // is gone, and resolve says so instead of handing back another profile.
  for (int i = 0; i < 4; ++i) {
    r.submit(single_stage(Duty::from_centi_pct(500 + 100 * i)));
    r.run(1);
  }
  EXPECT_FALSE(r.sched.resolve(snap, pb));
  // A fresh snapshot of what plays now resolves.
  r.sched.snapshot(snap);
  ASSERT_TRUE(r.sched.resolve(snap, pb));
  EXPECT_EQ(pb.profile, single_stage(Duty::from_centi_pct(800)));
  EXPECT_TRUE(pb.profile.in_hold(pb.cursor));
}

}  // namespace
