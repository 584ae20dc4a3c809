// Edge-aligned, up-counting PWM on one STM32 timer: the timer half of the bridge backends.
// The same on F1, F2 and F4; the board enables the timer's clock and routes its pins.
#pragma once

#include <concepts>
#include <cstdint>

#include "ldm/hal/stm32/tim.hpp"

namespace ldm::hal::stm32 {

enum class TimerKind : std::uint8_t { general, advanced };  // advanced (TIM1/TIM8) has BDTR.MOE

// Largest period the 16-bit timers take: the compare for 100 % (CCR = ARR + 1) must fit too.
inline constexpr std::uint32_t kMaxPwmPeriodCounts = 0xFFFF;

// What the bridge backends use of a timer (PwmTimer below, or a host test's recording fake):
// start<Channels...>(period), set_compare<Channel>(counts) into the preload register (it acts at
// the next update event, the end of the PWM period) and force_update() (an update event now).
template <class T>
concept CompareTimer = requires(std::uint32_t counts) {
  { T::template set_compare<1>(counts) }
  noexcept->std::same_as<void>;
  { T::force_update() }
  noexcept->std::same_as<void>;
};

template <std::uintptr_t Base, TimerKind Kind>
struct PwmTimer {
  static constexpr std::uintptr_t kBase = Base;
  static constexpr TimerKind kKind = Kind;

  static tim::Registers& regs() noexcept { return tim::at(Base); }

  // Stops the timer, sets PSC 0 and ARR = period - 1 (both preloaded), makes `Channels` PWM
  // mode 1 outputs at compare 0, loads everything with an update event and starts counting.
  // An advanced timer gets OSSI with idle level low on every channel, so whenever its outputs
  // are off (MOE cleared, or its counter frozen by a debug halt) it drives them low.
  // period_counts: 2 .. kMaxPwmPeriodCounts timer clocks.
  template <unsigned... Channels>
  static void start(std::uint32_t period_counts) noexcept {
    tim::Registers& t = regs();
    t.CR1 = 0;
    t.DIER = 0;
    t.PSC = 0;
    t.ARR = period_counts - 1;
    (configure_channel(t, Channels), ...);
    if constexpr (Kind == TimerKind::advanced) {
      t.CR2 = 0;  // OISx = 0: idle level low
      t.RCR = 0;
      // Outputs of an advanced timer stay off until MOE; no dead time (no complementary legs).
      t.BDTR = tim::BDTR_MOE | tim::BDTR_OSSI;
    }
    t.EGR = tim::EGR_UG;  // transfer PSC, ARR and CCRs from preload now, not one period later
    t.SR = 0;
    t.CR1 = tim::CR1_ARPE | tim::CR1_CEN;
  }

  // Compare value of `Channel`, in timer counts; takes effect at the next update (preload).
  template <unsigned Channel>
  static void set_compare(std::uint32_t counts) noexcept {
    static_assert(Channel >= 1 && Channel <= 4);
    tim::ccr(regs(), Channel) = counts;
  }

  // An update event now: the preloaded compares act at once and the PWM period restarts.
  static void force_update() noexcept { regs().EGR = tim::EGR_UG; }

  // For fault handlers: every channel inactive now, whatever state the timer is in (compares
  // 0 and loaded; on an advanced timer MOE cleared too, which takes the outputs to their idle
  // level asynchronously). Until start() again.
  static void stop_outputs() noexcept {
    tim::Registers& t = regs();
    if constexpr (Kind == TimerKind::advanced) t.BDTR = tim::BDTR_OSSI;
    t.CCR1 = 0;
    t.CCR2 = 0;
    t.CCR3 = 0;
    t.CCR4 = 0;
    t.EGR = tim::EGR_UG;
  }

 private:
  static void configure_channel(tim::Registers& t, unsigned channel) noexcept {
    Reg& ccmr = tim::ccmr(t, channel);
    const unsigned m = tim::ccmr_shift(channel);
    ccmr = (ccmr & ~(0xFFu << m)) | ((tim::CCMR_OCxM_PWM1 | tim::CCMR_OCxPE) << m);
    tim::ccr(t, channel) = 0;
    const unsigned e = tim::ccer_shift(channel);
    t.CCER = (t.CCER & ~(0xFu << e)) | (tim::CCER_CCxE << e);  // active high
  }
};

static_assert(CompareTimer<PwmTimer<tim::TIM3_BASE, TimerKind::general>>);

}  // namespace ldm::hal::stm32
