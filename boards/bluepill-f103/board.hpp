// Blue Pill (STM32F103C8, Cortex-M3, 72 MHz from an 8 MHz crystal): clocks, pin map and the
// board API the application is written against. PWM + DIR bridge on TIM1 (see README.md).
#pragma once

#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/gpio_f1.hpp"
#include "ldm/hal/stm32/iwdg.hpp"
#include "ldm/hal/stm32/pwm_dir_bridge.hpp"
#include "ldm/hal/stm32/systick_tick.hpp"

namespace ldm::board {

inline constexpr const char* kName = "bluepill-f103";
inline constexpr std::uint32_t kHseHz = 8'000'000;
inline constexpr std::uint32_t kCoreHz = 72'000'000;  // HSE x 9; HSI (8 MHz) if init_clocks fails
inline constexpr std::uint32_t kPwmHz = 20'000;
inline constexpr std::uint32_t kTickHz = 10'000;
// The driver's wake-up after its enable (sleep) pin goes high before it drives: DRV8876 nSLEEP
// t_wake is about 1 ms; a move from idle enables the bridge this long before its first stage.
inline constexpr std::uint32_t kDriverWakeUs = 1'000;

// TIM1 sits on APB2, which runs undivided at 72 MHz, so the timer counts at 72 MHz.
inline constexpr std::uint32_t kPwmTimerHz = 72'000'000;
inline constexpr std::uint32_t kPwmPeriodCounts = kPwmTimerHz / kPwmHz;  // 3600
static_assert(kPwmTimerHz % kPwmHz == 0 && kPwmPeriodCounts <= hal::stm32::kMaxPwmPeriodCounts);

struct ClockReport {
  bool hse_ready;            // false: no crystal; the core stays on HSI at 8 MHz
  bool pll_ready;            // false: PLL never locked; the core stays on HSI
  std::uint32_t wait_loops;  // polls spent waiting on ready flags
};
// HSE -> PLL x9 -> 72 MHz, APB1 36 MHz, APB2 72 MHz, flash 2 wait states. Bounded waits.
ClockReport init_clocks() noexcept;

// Pin map: TIM1_CH1 on PA8 (PWM), PB12 direction (high = reverse), PB13 driver enable.
using PwmPin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOA_BASE, 8>;
using DirPin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOB_BASE, 12>;
using EnPin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOB_BASE, 13>;
using PwmTimer = hal::stm32::PwmTimer<hal::stm32::tim::F1_TIM1_BASE, hal::stm32::TimerKind::advanced>;
inline constexpr unsigned kPwmChannel = 1;

using Bridge = hal::stm32::PwmDirBridge<PwmTimer, kPwmChannel, DirPin, EnPin>;
static_assert(hal::HBridge<Bridge>);

// LSI nominally 40 kHz (RM0008: 30..60 kHz), so the 100 ms timeout is 67..133 ms.
using Watchdog = hal::stm32::Iwdg<40'000, 100>;
static_assert(hal::Watchdog<Watchdog>);

using TickSource = hal::stm32::SysTickSource;

// Pins and TIM1 configured, bridge off (safe) when this returns. First call configures.
Bridge& bridge() noexcept;
Watchdog& watchdog() noexcept;
// Calls `handler` at kTickHz from the SysTick interrupt (assumes init_clocks() reached kCoreHz).
void start_tick(void (*handler)() noexcept) noexcept;
// Drives EN low and the PWM compare to 0 through the registers; for fault handlers.
void force_bridge_off() noexcept;

}  // namespace ldm::board
