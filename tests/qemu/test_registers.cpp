// QEMU image: drives the board's STM32 bridge backend, and the other bridge style on TIM4,
// through the HBridge API and through the scheduler, and checks that the timer registers (ARR,
// PSC, CR1, CCMR, CCER, CCR, BDTR.MOE and OSSI on an advanced timer) and the state the backend
// records (direction, enable, compare) read back as written, and that the update events which
// make a compare act at once really happen (the counter restarts: a PWM + DIR reversal, a
// disable). QEMU ignores GPIO, so pins are not read. First it checks what Reset_Handler did:
// .data copied, .bss zeroed, .noinit left alone, constructors run.
#include <cstdint>

#include "board.hpp"
#include "check.hpp"
#include "ldm/hal/cortexm/irq.hpp"
#include "ldm/hal/stm32/dbgmcu.hpp"
#include "ldm/hal/stm32/in1in2_bridge.hpp"
#include "ldm/hal/stm32/pwm_dir_bridge.hpp"
#include "ldm/profile.hpp"
#include "ldm/scheduler.hpp"

namespace {

using namespace ldm::qemu_test;

// What Reset_Handler must have set up before main (volatile: the compiler may not fold them).
volatile std::uint32_t g_data_word = 0x1234'5678;  // .data, copied from flash
volatile std::uint32_t g_bss_word;                 // .bss, zeroed
// .noinit, left alone: QEMU's RAM starts zeroed, so a value written here before a reset would
// show after it (test_fault_reset relies on that); here it only must be placed and writable.
__attribute__((section(".noinit"))) volatile std::uint32_t g_noinit_word;
struct Constructed {
  Constructed() noexcept : value{g_data_word + 1} {}  // not constant: runs from .init_array
  std::uint32_t value;
};
Constructed g_constructed;
namespace stm32 = ldm::hal::stm32;
namespace tim = stm32::tim;
using ldm::hal::Direction;
using ldm::hal::Status;

template <class Timer>
void check_timebase(std::uint32_t period) {
  tim::Registers& t = Timer::regs();
  check_eq("ARR (period - 1)", t.ARR, period - 1);
  check_eq("PSC", t.PSC, 0);
  check_eq("CR1.CEN", t.CR1 & tim::CR1_CEN, tim::CR1_CEN);
  check_eq("CR1.ARPE", t.CR1 & tim::CR1_ARPE, tim::CR1_ARPE);
  if constexpr (Timer::kKind == stm32::TimerKind::advanced) {
    check_eq("BDTR.MOE", t.BDTR & tim::BDTR_MOE, tim::BDTR_MOE);
    check_eq("BDTR.OSSI (outputs driven low while off)", t.BDTR & tim::BDTR_OSSI, tim::BDTR_OSSI);
  }
}

template <class Timer, unsigned Channel>
void check_channel_setup() {
  tim::Registers& t = Timer::regs();
  const std::uint32_t ccmr = (tim::ccmr(t, Channel) >> tim::ccmr_shift(Channel)) & 0xFFu;
  const std::uint32_t ccer = (t.CCER >> tim::ccer_shift(Channel)) & 0xFu;
  sh::write("  channel ");
  sh::write_dec(Channel);
  sh::write(":\n");
  check_eq("  CCMR CCxS (0: output)", ccmr & tim::CCMR_CCxS_MASK, 0);
  check_eq("  CCMR OCxM (6: PWM mode 1)", (ccmr & tim::CCMR_OCxM_MASK) >> 4, 6);
  check_eq("  CCMR OCxPE (preload)", ccmr & tim::CCMR_OCxPE, tim::CCMR_OCxPE);
  check_eq("  CCER CCxE (output on)", ccer & tim::CCER_CCxE, tim::CCER_CCxE);
  check_eq("  CCER CCxP (active high)", ccer & tim::CCER_CCxP, 0);
}

template <class Timer, unsigned Channel>
std::uint32_t ccr() {
  return tim::ccr(Timer::regs(), Channel);
}

template <class B>
constexpr bool kIsPwmDir = requires {
  B::OutputsType::kChannel;
};

// The registers a PWM + DIR bridge must hold for (enabled, direction, compare).
template <class Timer, unsigned Ch, class Dir, class En>
void expect_outputs(stm32::PwmDirBridge<Timer, Ch, Dir, En>& b, bool enabled, Direction d,
                    std::uint32_t compare) {
  check_eq("CCR (PWM)", ccr<Timer, Ch>(), enabled ? compare : 0);
  check_eq("recorded enable", b.enabled() ? 1 : 0, enabled ? 1 : 0);
  check_eq("recorded direction (1: reverse)", b.direction() == Direction::reverse ? 1 : 0,
           d == Direction::reverse ? 1 : 0);
  check_eq("recorded compare", b.compare(), compare);
}

// The registers an IN1/IN2 bridge must hold, written out per decay mode (not via the backend's
// own helpers): slow forward is IN1 high, IN2 low for `compare`; fast forward is IN1 high for
// `compare`, IN2 low; reverse swaps the inputs; disabled is both low.
template <class Timer, unsigned C1, unsigned C2, class En, stm32::Decay kDecay>
void expect_outputs(stm32::In1In2Bridge<Timer, C1, C2, En, kDecay>& b, bool enabled, Direction d,
                    std::uint32_t compare) {
  const std::uint32_t period = b.period_counts();
  std::uint32_t in1 = 0;
  std::uint32_t in2 = 0;
  if (enabled) {
    const std::uint32_t held = kDecay == stm32::Decay::slow ? period : 0;
    const std::uint32_t switching = kDecay == stm32::Decay::slow ? period - compare : compare;
    const bool forward = d == Direction::forward;
    if (kDecay == stm32::Decay::slow) {
      in1 = forward ? held : switching;
      in2 = forward ? switching : held;
    } else {
      in1 = forward ? switching : held;
      in2 = forward ? held : switching;
    }
  }
  check_eq("CCR (IN1)", ccr<Timer, C1>(), in1);
  check_eq("CCR (IN2)", ccr<Timer, C2>(), in2);
  check_eq("recorded enable", b.enabled() ? 1 : 0, enabled ? 1 : 0);
  check_eq("recorded direction (1: reverse)", b.direction() == Direction::reverse ? 1 : 0,
           d == Direction::reverse ? 1 : 0);
  check_eq("recorded compare", b.compare(), compare);
}

template <class Timer, unsigned Ch, class Dir, class En>
void check_setup(stm32::PwmDirBridge<Timer, Ch, Dir, En>& b) {
  check_timebase<Timer>(b.period_counts());
  check_channel_setup<Timer, Ch>();
}
template <class Timer, unsigned C1, unsigned C2, class En, stm32::Decay kDecay>
void check_setup(stm32::In1In2Bridge<Timer, C1, C2, En, kDecay>& b) {
  sh::write(kDecay == stm32::Decay::slow ? "  decay: slow\n" : "  decay: fast\n");
  check_timebase<Timer>(b.period_counts());
  check_channel_setup<Timer, C1>();
  check_channel_setup<Timer, C2>();
}

bool ok(Status s) { return s == Status::ok; }

// The timer's counter: QEMU counts it from the last update event on without wrapping at ARR, so
// a small value right after an operation shows that the operation forced an update.
template <class Bridge>
std::uint32_t counter(Bridge&) {
  return Bridge::OutputsType::TimerType::regs().CNT;
}
void spin(std::uint32_t n) {
  for (std::uint32_t i = 0; i < n; ++i) asm volatile("");
}
constexpr std::uint32_t kCounterRunning = 1000;   // counts since an update well before
constexpr std::uint32_t kCounterRestarted = 100;  // a few instructions since the update

// The HBridge API from power-on to off: every call's effect read back.
template <class Bridge>
void exercise(Bridge& b) {
  const std::uint32_t p = b.period_counts();
  check_setup(b);
  section("  after init: off, forward, compare 0");
  expect_outputs(b, false, Direction::forward, 0);

  section("  enable, forward, compare period/4");
  bool all_ok = ok(b.enable()) && ok(b.set_direction(Direction::forward)) && ok(b.set_compare(p / 4));
  expect_outputs(b, true, Direction::forward, p / 4);

  section("  compare 0, reverse, compare 3*period/4 (the scheduler's reversal)");
  spin(2000);
  const std::uint32_t before_reversal = counter(b);
  all_ok = ok(b.set_compare(0)) && all_ok;
  expect_outputs(b, true, Direction::forward, 0);
  all_ok = ok(b.set_direction(Direction::reverse)) && all_ok;
  const std::uint32_t after_reversal = counter(b);
  all_ok = ok(b.set_compare(3 * p / 4)) && all_ok;
  expect_outputs(b, true, Direction::reverse, 3 * p / 4);
  check_range("  CNT before the reversal (running)", before_reversal, kCounterRunning, 0xFFFF'FFFF);
  if constexpr (kIsPwmDir<Bridge>) {
    // Compare 0 must act before DIR turns: an update event, which restarts the counter.
    check_range("  CNT once DIR turned (restarted by the update that loaded compare 0)", after_reversal, 0,
                kCounterRestarted);
  } else {
    // IN1/IN2 changes both inputs at one period end: no update needed, none forced.
    check_range("  CNT once the direction is set (no update: both inputs change at the period end)",
                after_reversal, kCounterRunning, 0xFFFF'FFFF);
  }

  section("  compare beyond the period clamps to 100 %");
  all_ok = ok(b.set_compare(p + 500)) && all_ok;
  expect_outputs(b, true, Direction::reverse, p);

  section("  disable: outputs off at once, state kept");
  spin(2000);
  const std::uint32_t before_disable = counter(b);
  b.disable();
  const std::uint32_t after_disable = counter(b);
  expect_outputs(b, false, Direction::reverse, p);
  check_range("  CNT before disable (running)", before_disable, kCounterRunning, 0xFFFF'FFFF);
  check_range("  CNT after disable (restarted: compare 0 loaded at once)", after_disable, 0,
              kCounterRestarted);
  section("  compare 100 while disabled stays off");
  all_ok = ok(b.set_compare(100)) && all_ok;
  expect_outputs(b, false, Direction::reverse, 100);
  section("  enable again: compare 100 applies");
  all_ok = ok(b.enable()) && all_ok;
  expect_outputs(b, true, Direction::reverse, 100);
  b.disable();
  check_eq("every call returned Status::ok", all_ok ? 1 : 0, 1);
}

// The scheduler writes the bridge: a profile +50 % for 2 ticks, -25 % for 2 ticks, hold +10 %.
template <class Bridge>
void exercise_through_scheduler(Bridge& b) {
  static ldm::hal::cortexm::IrqLock lock;
  static ldm::Scheduler<Bridge, ldm::hal::cortexm::IrqLock> scheduler{b, lock, ldm::Duty::full()};
  ldm::Profile profile;
  profile.push(ldm::Duty::from_centi_pct(5000), ldm::Ticks{2});
  profile.push(ldm::Duty::from_centi_pct(-2500), ldm::Ticks{2});
  profile.push(ldm::Duty::from_centi_pct(1000), ldm::Ticks{0});
  check_eq("profile accepted", scheduler.submit_asap(profile) ? 1 : 0, 1);
  const std::uint32_t p = b.period_counts();
  struct Expected {
    Direction direction;
    std::uint32_t compare;
  };
  // compare = round(|duty| * period); Q16 duty rounding is exact for these at these periods.
  const Expected expected[] = {{Direction::forward, p / 2},  {Direction::forward, p / 2},
                               {Direction::reverse, p / 4},  {Direction::reverse, p / 4},
                               {Direction::forward, p / 10}, {Direction::forward, p / 10}};
  for (const Expected& e : expected) {
    scheduler.on_tick();
    sh::write("  tick ");
    sh::write_dec(scheduler.next_tick().raw());
    sh::write(":\n");
    expect_outputs(b, true, e.direction, e.compare);
  }
  scheduler.fault(ldm::Fault::external);
  section("  fault: bridge off");
  expect_outputs(b, false, Direction::forward, p / 10);
}

// The style the board does not use, on TIM4 (free on every QEMU board), pins not wired.
using Tim4 = stm32::PwmTimer<tim::TIM4_BASE, stm32::TimerKind::general>;
using OtherPwmDir = stm32::PwmDirBridge<Tim4, 1, stm32::NoPin, stm32::NoPin>;
using OtherIn1In2Slow = stm32::In1In2Bridge<Tim4, 1, 2, stm32::NoPin, stm32::Decay::slow>;
using OtherIn1In2Fast = stm32::In1In2Bridge<Tim4, 3, 4, stm32::NoPin, stm32::Decay::fast>;

template <class B>
void exercise_on_tim4(const char* title, std::uint32_t period) {
  static B bridge;
  section(title);
  bridge.init(period);
  exercise(bridge);
}

}  // namespace

int main() {
  namespace board = ldm::board;
  sh::write("test_registers on ");
  sh::write(board::kName);
  sh::write("\n");

  section("startup:");
  check_eq(".data word copied from flash", g_data_word, 0x1234'5678);
  check_eq(".bss word zeroed", g_bss_word, 0);
  check_eq("static constructor ran", g_constructed.value, 0x1234'5679);
  g_noinit_word = 0xC0DE'0001;
  check_eq(".noinit word writable", g_noinit_word, 0xC0DE'0001);

  const board::ClockReport clocks = board::init_clocks();
  sh::write("clock report: HSE ready ");
  sh::write_dec(clocks.hse_ready ? 1u : 0u);
  sh::write(", PLL ready ");
  sh::write_dec(clocks.pll_ready ? 1u : 0u);
  sh::write(", wait loops ");
  sh::write_dec(clocks.wait_loops);
  sh::write(" (QEMU's RCC reads 0: both flags stay down, the waits are bounded)\n");

  board::Bridge& bridge = board::bridge();
  section("board bridge (board::bridge()):");
  check_eq("period_counts (timer clock / kPwmHz)", bridge.period_counts(),
           board::kPwmTimerHz / board::kPwmHz);
  exercise(bridge);
  section("board bridge through ldm::Scheduler:");
  exercise_through_scheduler(bridge);

  if constexpr (kIsPwmDir<board::Bridge>) {
    exercise_on_tim4<OtherIn1In2Slow>("IN1/IN2 bridge, slow decay, TIM4 CH1/CH2:", 3000);
    exercise_on_tim4<OtherIn1In2Fast>("IN1/IN2 bridge, fast decay, TIM4 CH3/CH4:", 4200);
  } else {
    exercise_on_tim4<OtherPwmDir>("PWM + DIR bridge, TIM4 CH1:", 3000);
    exercise_on_tim4<OtherIn1In2Fast>("IN1/IN2 bridge, fast decay, TIM4 CH3/CH4:", 4200);
  }

  // The F2/F4 freeze bits (the netduinos do not freeze their general-purpose PWM timer; see
  // board.cpp): QEMU ignores DBGMCU, but a write must not fault.
  ldm::hal::stm32::f2f4::freeze_on_debug_halt(ldm::hal::stm32::f2f4::DBG_TIM4_STOP, 0);
  section("DBGMCU_APB1_FZ written (QEMU ignores it): no fault");

  board::watchdog().start();
  board::watchdog().feed();
  section("watchdog started and fed (QEMU does not model the IWDG: no reset follows)");
  finish("test_registers");
}
