// The duty-cycle scheduler against the recording fake bridge: stage timing to the tick, output
// writes, clamping, swaps at tick boundaries, the lock-free mailbox, and the fault latch.
#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "ldm/hal/fake_bridge.hpp"
#include "ldm/scheduler.hpp"

namespace {

using namespace ldm;
using hal::BridgeEvent;
using Kind = hal::BridgeEvent::Kind;

struct Rig {
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, 1000};
  Scheduler<hal::FakeBridge> sched;
  explicit Rig(Duty limit = Duty::full()) : sched{bridge, limit} {}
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
  ASSERT_TRUE(r.sched.submit(three_stage(), r.sched.next_tick()));
  const std::int32_t a = Duty::from_centi_pct(5000).q16();
  const std::int32_t b = Duty::from_centi_pct(-2500).q16();
  const std::int32_t c = Duty::from_centi_pct(1000).q16();
  EXPECT_EQ(r.run(8), (std::vector<std::int32_t>{a, a, a, b, b, c, c, c}));
  // Outputs change only at stage boundaries; the direction flips with the compare at 0 first.
  const std::vector<BridgeEvent> want{{TickStamp{0}, Kind::disable, 0},   {TickStamp{0}, Kind::enable, 1},
                                      {TickStamp{0}, Kind::compare, 0},   {TickStamp{0}, Kind::direction, 0},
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
  r.sched.submit(p, r.sched.next_tick());
  const std::int32_t lim = Duty::from_centi_pct(4000).q16();
  EXPECT_EQ(r.run(3), (std::vector<std::int32_t>{lim, -lim, Duty::from_centi_pct(3000).q16()}));
  EXPECT_EQ(r.bridge.compare(), 300u);
}

TEST(Scheduler, SwapsOnlyAtTheRequestedTickBoundary) {
  Rig r;
  r.sched.submit(single_stage(Duty::from_centi_pct(1000)), r.sched.next_tick());
  r.run(2);
  r.sched.submit(single_stage(Duty::from_centi_pct(2000)), r.sched.next_tick() + Ticks{3});
  const std::int32_t a = Duty::from_centi_pct(1000).q16();
  const std::int32_t b = Duty::from_centi_pct(2000).q16();
  EXPECT_EQ(r.run(5), (std::vector<std::int32_t>{a, a, a, b, b}));
}

TEST(Scheduler, LatestSubmissionWinsAndStaleOnesAreDropped) {
  Rig r;
  r.sched.submit(single_stage(Duty::from_centi_pct(1000)), r.sched.next_tick());
  r.sched.submit(single_stage(Duty::from_centi_pct(3000)), r.sched.next_tick());
  EXPECT_EQ(r.run(1)[0], Duty::from_centi_pct(3000).q16());
  // A profile whose start tick is already past never plays.
  r.sched.submit(single_stage(Duty::from_centi_pct(5000)), TickStamp{0});
  EXPECT_EQ(r.run(2), (std::vector<std::int32_t>(2, Duty::from_centi_pct(3000).q16())));
  EXPECT_EQ(r.sched.stale_profiles(), 1u);
}

TEST(Scheduler, FaultTurnsTheBridgeOffAndLatchesUntilCleared) {
  Rig r;
  r.sched.submit(single_stage(Duty::from_centi_pct(2000)), r.sched.next_tick());
  r.run(2);
  r.sched.fault(Fault::external);
  EXPECT_FALSE(r.bridge.enabled());
  EXPECT_EQ(r.sched.fault_reason(), Fault::external);
  const std::size_t events = r.bridge.events().size();
  EXPECT_EQ(r.run(4), std::vector<std::int32_t>(4, 0));
  EXPECT_FALSE(r.sched.submit(single_stage(Duty::from_centi_pct(2000)), r.sched.next_tick()));
  EXPECT_EQ(r.bridge.events().size(), events);  // nothing written while latched
  r.sched.clear_fault();
  EXPECT_EQ(r.sched.state(), SchedulerState::idle);
  EXPECT_EQ(r.sched.fault_reason(), Fault::none);
  EXPECT_EQ(r.run(2), std::vector<std::int32_t>(2, 0));  // still off: nothing queued
  EXPECT_FALSE(r.bridge.enabled());
  r.sched.submit(single_stage(Duty::from_centi_pct(1500)), r.sched.next_tick());
  EXPECT_EQ(r.run(1)[0], Duty::from_centi_pct(1500).q16());
  EXPECT_TRUE(r.bridge.enabled());
}

TEST(Scheduler, ProfileQueuedBeforeAFaultNeverPlaysAfterClearing) {
  Rig r;
  r.sched.submit(single_stage(Duty::from_centi_pct(2000)), r.sched.next_tick() + Ticks{5});
  r.sched.fault(Fault::external);
  r.sched.clear_fault();
  EXPECT_EQ(r.run(8), std::vector<std::int32_t>(8, 0));
  EXPECT_FALSE(r.bridge.enabled());
}

TEST(Scheduler, BridgeErrorsAndEmptyProfilesFault) {
  Rig r;
  r.bridge.fail_next();
  r.sched.submit(single_stage(Duty::from_centi_pct(2000)), r.sched.next_tick());
  EXPECT_EQ(r.run(1)[0], 0);
  EXPECT_EQ(r.sched.fault_reason(), Fault::bridge_io);
  EXPECT_FALSE(r.bridge.enabled());

  Rig e;
  e.sched.submit(Profile{}, e.sched.next_tick());
  e.run(1);
  EXPECT_EQ(e.sched.fault_reason(), Fault::invalid_profile);
}

// A writer thread posts profiles as fast as it can while the "ISR" ticks. Profile i plays
// i*8, i*8+1, ..., i*8+7 (held): any torn read would break that sequence.
TEST(Scheduler, MailboxNeverTearsAProfileUnderConcurrentSubmission) {
  Rig r;
  constexpr int kProfiles = 3000;
  std::atomic<bool> done{false};
  std::atomic<bool> ticking{false};
  std::thread writer([&] {
    while (!ticking.load()) std::this_thread::yield();
    for (int i = 1; i <= kProfiles; ++i) {
      Profile p;
      for (int k = 0; k < 7; ++k) p.push(Duty::from_q16(i * 8 + k), Ticks{1});
      p.push(Duty::from_q16(i * 8 + 7), Ticks{0});
      r.sched.submit_asap(p);
    }
    done = true;
  });
  std::int32_t prev = -1;
  int swaps = 0;
  int after_done = 16;  // ticks after the writer finished: the last profile must play
  ticking = true;
  while (!done.load() || after_done-- > 0) {
    const std::int32_t d = r.sched.on_tick().q16();
    if (d == 0 && prev == -1) continue;  // nothing queued yet
    const bool next_in_profile = d == prev + 1 && d % 8 != 0;
    const bool held = d == prev && d % 8 == 7;
    const bool new_profile = d % 8 == 0 && d / 8 > prev / 8;
    ASSERT_TRUE(next_in_profile || held || new_profile) << "prev " << prev << " got " << d;
    swaps += new_profile ? 1 : 0;
    prev = d;
  }
  writer.join();
  EXPECT_GT(swaps, 0);
}

}  // namespace
