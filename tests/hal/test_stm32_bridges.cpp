// The STM32 bridge backends (PWM + DIR, IN1/IN2) at register level, on the host: a recording fake
// timer that models the compare preload (a compare written acts at the next update event, forced
// or at the end of the PWM period) and recording fake pins. Checks the order of the register
// operations and what the outputs really do: a reversal never drives the new direction at the
// old duty, disable() is off at once, and the scheduler's call sequence plays as planned.
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "ldm/hal/lock.hpp"
#include "ldm/hal/stm32/in1in2_bridge.hpp"
#include "ldm/hal/stm32/pwm_dir_bridge.hpp"
#include "ldm/profile.hpp"
#include "ldm/scheduler.hpp"

namespace {

using ldm::hal::Direction;
using ldm::hal::Status;
namespace stm32 = ldm::hal::stm32;

// One register-level operation, in order: "S" timer start, "C1=900" compare 1 written (preload),
// "U" update event forced, "DIR=1" / "EN=0" a pin written.
std::vector<std::string> g_ops;

void record(const char* what, std::uint32_t value) {
  std::string op{what};
  op += std::to_string(value);
  g_ops.push_back(op);
}

// A timer with the STM32's compare preload: set_compare writes the preload register, an update
// event (force_update, or the end of a PWM period) copies it into the active register, which is
// what the output compares the counter with.
struct FakeTimer {
  static inline std::array<std::uint32_t, 5> preload{};
  static inline std::array<std::uint32_t, 5> active{};
  static inline std::uint32_t period = 0;

  template <unsigned... Channels>
  static void start(std::uint32_t period_counts) noexcept {
    period = period_counts;
    ((preload[Channels] = 0, active[Channels] = 0), ...);
    g_ops.push_back("S");
  }
  template <unsigned Channel>
  static void set_compare(std::uint32_t counts) noexcept {
    preload[Channel] = counts;
    record(Channel == 1 ? "C1=" : Channel == 2 ? "C2=" : "C?=", counts);
  }
  static void force_update() noexcept {
    active = preload;
    g_ops.push_back("U");
  }
  // The timer's own update at the end of a PWM period (not an operation of the backend).
  static void period_end() noexcept { active = preload; }
};

// Every write of the direction pin, with the compare channel 1 was driving at that moment.
struct DirWrite {
  bool reverse;
  std::uint32_t active_compare;
};
std::vector<DirWrite> g_dir_writes;

struct DirPin {
  static inline bool level = false;
  static void write(bool high) noexcept {
    level = high;
    record("DIR=", high ? 1 : 0);
    g_dir_writes.push_back(DirWrite{high, FakeTimer::active[1]});
  }
};
struct EnPin {
  static inline bool level = false;
  static void write(bool high) noexcept {
    level = high;
    record("EN=", high ? 1 : 0);
  }
};

using PwmDir = stm32::PwmDirBridge<FakeTimer, 1, DirPin, EnPin>;
using In1In2Slow = stm32::In1In2Bridge<FakeTimer, 1, 2, EnPin, stm32::Decay::slow>;
using In1In2Fast = stm32::In1In2Bridge<FakeTimer, 1, 2, EnPin, stm32::Decay::fast>;
static_assert(ldm::hal::HBridge<PwmDir>);
static_assert(ldm::hal::HBridge<In1In2Slow>);

constexpr std::uint32_t kPeriod = 3600;

void reset_fakes() {
  g_ops.clear();
  g_dir_writes.clear();
  FakeTimer::preload = {};
  FakeTimer::active = {};
  DirPin::level = false;
  EnPin::level = false;
}

// The signed duty the PWM + DIR output drives now (counts, reverse negative; 0 with EN low).
std::int64_t pwm_dir_output() {
  if (!EnPin::level) return 0;
  const std::int64_t c = FakeTimer::active[1];
  return DirPin::level ? -c : c;
}

// Operations from `from` on.
std::vector<std::string> ops_since(std::size_t from) {
  return std::vector<std::string>(g_ops.begin() + static_cast<std::ptrdiff_t>(from), g_ops.end());
}

using Ops = std::vector<std::string>;

TEST(PwmDirBridge, InitLeavesTheDriverDisabledTheOutputLowAndForward) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  EXPECT_EQ(g_ops, (Ops{"EN=0", "S", "DIR=0"}));
  EXPECT_EQ(FakeTimer::active[1], 0u);
  EXPECT_FALSE(b.enabled());
  EXPECT_EQ(b.period_counts(), kPeriod);
}

TEST(PwmDirBridge, EnableWritesTheOutputsBeforeTheEnablePin) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  ASSERT_EQ(b.set_compare(0), Status::ok);
  const std::size_t mark = g_ops.size();
  ASSERT_EQ(b.enable(), Status::ok);
  EXPECT_EQ(ops_since(mark), (Ops{"C1=0", "EN=1"}));  // forward is already what the pin says
  EXPECT_TRUE(b.enabled());
}

TEST(PwmDirBridge, ADutyFromALowOutputStartsAtOnce) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  ASSERT_EQ(b.enable(), Status::ok);
  const std::size_t mark = g_ops.size();
  ASSERT_EQ(b.set_compare(1800), Status::ok);
  EXPECT_EQ(ops_since(mark), (Ops{"C1=1800", "U"}));
  EXPECT_EQ(pwm_dir_output(), 1800);
}

TEST(PwmDirBridge, ADutyChangeInTheSameDirectionWaitsForTheEndOfThePeriod) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  ASSERT_EQ(b.enable(), Status::ok);
  ASSERT_EQ(b.set_compare(1800), Status::ok);
  const std::size_t mark = g_ops.size();
  ASSERT_EQ(b.set_compare(900), Status::ok);
  EXPECT_EQ(ops_since(mark), (Ops{"C1=900"}));  // no update: glitch-free, at the period end
  EXPECT_EQ(pwm_dir_output(), 1800);
  FakeTimer::period_end();
  EXPECT_EQ(pwm_dir_output(), 900);
}

// The scheduler reverses with set_compare(0), set_direction(new), set_compare(new). The
// preloaded 0 would act only at the period end, so the backend forces it before DIR turns,
// then starts the new duty at once.
TEST(PwmDirBridge, AReversalLoadsZeroBeforeTheDirectionTurnsThenTheNewDutyAtOnce) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  ASSERT_EQ(b.enable(), Status::ok);
  ASSERT_EQ(b.set_direction(Direction::forward), Status::ok);
  ASSERT_EQ(b.set_compare(2000), Status::ok);
  FakeTimer::period_end();
  ASSERT_EQ(pwm_dir_output(), 2000);
  g_dir_writes.clear();
  const std::size_t mark = g_ops.size();

  ASSERT_EQ(b.set_compare(0), Status::ok);
  ASSERT_EQ(b.set_direction(Direction::reverse), Status::ok);
  ASSERT_EQ(b.set_compare(900), Status::ok);

  EXPECT_EQ(ops_since(mark), (Ops{"C1=0", "C1=0", "U", "DIR=1", "C1=900", "U"}));
  ASSERT_EQ(g_dir_writes.size(), 1u);
  EXPECT_EQ(g_dir_writes[0].active_compare, 0u) << "the direction turned while the old duty drove";
  EXPECT_EQ(pwm_dir_output(), -900) << "the new duty must act at once, not a PWM period later";
  EXPECT_EQ(b.direction(), Direction::reverse);
}

TEST(PwmDirBridge, DisableIsOffAtOnceEnablePinFirst) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  ASSERT_EQ(b.enable(), Status::ok);
  ASSERT_EQ(b.set_compare(3000), Status::ok);
  FakeTimer::period_end();
  const std::size_t mark = g_ops.size();
  b.disable();
  EXPECT_EQ(ops_since(mark), (Ops{"EN=0", "C1=0", "U"}));
  EXPECT_EQ(FakeTimer::active[1], 0u) << "the PWM output must be low now, in case EN is not wired";
  EXPECT_FALSE(b.enabled());
  EXPECT_EQ(b.compare(), 3000u);  // what it was given is kept
}

TEST(PwmDirBridge, WhileDisabledCompareAndDirectionAreOnlyRecordedThenApplied) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  const std::size_t mark = g_ops.size();
  ASSERT_EQ(b.set_compare(100), Status::ok);
  ASSERT_EQ(b.set_direction(Direction::reverse), Status::ok);
  EXPECT_TRUE(ops_since(mark).empty());
  ASSERT_EQ(b.enable(), Status::ok);
  EXPECT_EQ(ops_since(mark), (Ops{"C1=0", "U", "DIR=1", "C1=100", "U", "EN=1"}));
  EXPECT_EQ(pwm_dir_output(), -100);
}

TEST(PwmDirBridge, ComparesBeyondThePeriodClamp) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  ASSERT_EQ(b.enable(), Status::ok);
  ASSERT_EQ(b.set_compare(kPeriod + 500), Status::ok);
  EXPECT_EQ(b.compare(), kPeriod);
  EXPECT_EQ(FakeTimer::active[1], kPeriod);
}

// Through the core's scheduler: +50 % for 2 ticks, -25 % for 2 ticks, then +10 % held. At every
// tick the output must drive exactly the stage's duty (no PWM period of the old duty in the new
// direction), and the direction pin only ever turns while the output is at 0.
TEST(PwmDirBridge, TheSchedulersProfilePlaysEachStageFromItsTick) {
  reset_fakes();
  PwmDir b;
  b.init(kPeriod);
  ldm::hal::SpinLock lock;
  ldm::Scheduler<PwmDir, ldm::hal::SpinLock> sched{b, lock, ldm::Duty::full()};
  ldm::Profile p;
  p.push(ldm::Duty::from_centi_pct(5000), ldm::Ticks{2});
  p.push(ldm::Duty::from_centi_pct(-2500), ldm::Ticks{2});
  p.push(ldm::Duty::from_centi_pct(1000), ldm::Ticks{0});
  ASSERT_TRUE(sched.submit_asap(p));
  const std::int64_t want[] = {1800, 1800, -900, -900, 360, 360};
  for (std::int64_t w : want) {
    sched.on_tick();
    EXPECT_EQ(pwm_dir_output(), w);
    FakeTimer::period_end();  // two PWM periods per 100 us tick at 20 kHz
    FakeTimer::period_end();
  }
  ASSERT_GE(g_dir_writes.size(), 3u);  // init, and the two reversals
  for (const DirWrite& d : g_dir_writes) EXPECT_EQ(d.active_compare, 0u);
  sched.fault(ldm::Fault::external);
  EXPECT_EQ(pwm_dir_output(), 0);
  EXPECT_EQ(FakeTimer::active[1], 0u);
}

// IN1/IN2: both channels load at the same update, so a change never mixes old and new.
std::uint32_t in1() { return FakeTimer::active[1]; }
std::uint32_t in2() { return FakeTimer::active[2]; }

TEST(In1In2Bridge, InitAndDisableLeaveBothInputsLowAtOnce) {
  reset_fakes();
  In1In2Slow b;
  b.init(kPeriod);
  EXPECT_EQ(g_ops, (Ops{"EN=0", "S"}));
  ASSERT_EQ(b.enable(), Status::ok);
  ASSERT_EQ(b.set_compare(1000), Status::ok);
  FakeTimer::period_end();
  EXPECT_EQ(in1(), kPeriod);
  EXPECT_EQ(in2(), kPeriod - 1000);
  const std::size_t mark = g_ops.size();
  b.disable();
  EXPECT_EQ(ops_since(mark), (Ops{"EN=0", "C1=0", "C2=0", "U"}));
  EXPECT_EQ(in1(), 0u);
  EXPECT_EQ(in2(), 0u);
}

TEST(In1In2Bridge, SlowDecayReversalSwapsBothInputsAtTheSamePeriodEnd) {
  reset_fakes();
  In1In2Slow b;
  b.init(kPeriod);
  ASSERT_EQ(b.enable(), Status::ok);
  ASSERT_EQ(b.set_compare(1000), Status::ok);
  FakeTimer::period_end();
  ASSERT_EQ(b.set_compare(0), Status::ok);
  ASSERT_EQ(b.set_direction(Direction::reverse), Status::ok);
  ASSERT_EQ(b.set_compare(600), Status::ok);
  // Until the period end the old forward setting drives, whole; then the new reverse one.
  EXPECT_EQ(in1(), kPeriod);
  EXPECT_EQ(in2(), kPeriod - 1000);
  FakeTimer::period_end();
  EXPECT_EQ(in1(), kPeriod - 600);
  EXPECT_EQ(in2(), kPeriod);
}

TEST(In1In2Bridge, FastDecaySwitchesOneInputAndHoldsTheOtherLow) {
  reset_fakes();
  In1In2Fast b;
  b.init(kPeriod);
  ASSERT_EQ(b.enable(), Status::ok);
  ASSERT_EQ(b.set_compare(700), Status::ok);
  FakeTimer::period_end();
  EXPECT_EQ(in1(), 700u);
  EXPECT_EQ(in2(), 0u);
  ASSERT_EQ(b.set_direction(Direction::reverse), Status::ok);
  FakeTimer::period_end();
  EXPECT_EQ(in1(), 0u);
  EXPECT_EQ(in2(), 700u);
}

TEST(In1In2Bridge, WhileDisabledNothingIsWritten) {
  reset_fakes();
  In1In2Slow b;
  b.init(kPeriod);
  const std::size_t mark = g_ops.size();
  ASSERT_EQ(b.set_compare(100), Status::ok);
  ASSERT_EQ(b.set_direction(Direction::reverse), Status::ok);
  EXPECT_TRUE(ops_since(mark).empty());
  ASSERT_EQ(b.enable(), Status::ok);
  EXPECT_EQ(ops_since(mark), (Ops{"C1=3500", "C2=3600", "EN=1"}));
}

}  // namespace
