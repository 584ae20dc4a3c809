// Edge-aligned, up-counting PWM on one STM32 timer: the timer half of the bridge backends.
// The same on F1, F2 and F4; the board enables the timer's clock and routes its pins.
#pragma once

#include <cstdint>

#include "ldm/hal/stm32/tim.hpp"

namespace ldm::hal::stm32 {

enum class TimerKind : std::uint8_t { general, advanced };  // advanced (TIM1/TIM8) has BDTR.MOE

// Largest period the 16-bit timers take: the compare for 100 % (CCR = ARR + 1) must fit too.
inline constexpr std::uint32_t kMaxPwmPeriodCounts = 0xFFFF;

template <std::uintptr_t Base, TimerKind Kind>
struct PwmTimer {
  static constexpr std::uintptr_t kBase = Base;
  static constexpr TimerKind kKind = Kind;

  static tim::Registers& regs() noexcept { return tim::at(Base); }

  // Stops the timer, sets PSC 0 and ARR = period - 1 (both preloaded), makes `Channels` PWM
  // mode 1 outputs at compare 0, loads everything with an update event and starts counting.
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
      t.RCR = 0;
      // Outputs of an advanced timer stay off until MOE; no dead time (no complementary legs).
      t.BDTR = tim::BDTR_MOE;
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

}  // namespace ldm::hal::stm32
