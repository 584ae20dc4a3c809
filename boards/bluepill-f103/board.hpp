// Blue Pill (STM32F103C8, Cortex-M3, 72 MHz from an 8 MHz crystal): clocks, pin map and the
// board API the application is written against. The bridge on TIM1 (see README.md): PWM + DIR,
// or IN1/IN2 when built with LDM_BLUEPILL_IN1IN2=1 (the ldm_board_bluepill-f103-in1in2 library).
#pragma once

#include <cstdint>
#include <type_traits>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/gpio_f1.hpp"
#include "ldm/hal/stm32/in1in2_bridge.hpp"
#include "ldm/hal/stm32/iwdg.hpp"
#include "ldm/hal/stm32/pwm_dir_bridge.hpp"
#include "ldm/hal/stm32/reset_flags.hpp"
#include "ldm/hal/stm32/systick_tick.hpp"
#include "ldm/hal/stm32/usart.hpp"

#ifndef LDM_BLUEPILL_IN1IN2
#define LDM_BLUEPILL_IN1IN2 0
#endif

namespace ldm::board {

// The bridge style this build drives: PWM + DIR (phase/enable) by default, IN1/IN2 if asked.
inline constexpr bool kIn1In2 = LDM_BLUEPILL_IN1IN2 != 0;

inline constexpr const char* kName = kIn1In2 ? "bluepill-f103 (IN1/IN2)" : "bluepill-f103";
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

// Pin map. PWM + DIR: TIM1_CH1 on PA8 (PWM), PB12 direction (high = reverse), PB13 driver
// enable. IN1/IN2: TIM1_CH1 on PA8 (IN1), TIM1_CH2 on PA9 (IN2), PB13 driver enable; PB12 unused.
using PwmPin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOA_BASE, 8>;  // IN1 in the IN1/IN2 style
using In2Pin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOA_BASE, 9>;
using DirPin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOB_BASE, 12>;
using EnPin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOB_BASE, 13>;
// An advanced timer: its outputs go low on MOE off and while a debug halt freezes it (OSSI).
using PwmTimer = hal::stm32::PwmTimer<hal::stm32::tim::F1_TIM1_BASE, hal::stm32::TimerKind::advanced>;
inline constexpr unsigned kPwmChannel = 1;  // IN1 in the IN1/IN2 style
inline constexpr unsigned kIn2Channel = 2;

// IN1/IN2 with slow decay (brake in the off-time): mean coil voltage = duty x supply, as the
// plant model assumes.
using Bridge = std::conditional_t<
    kIn1In2, hal::stm32::In1In2Bridge<PwmTimer, kPwmChannel, kIn2Channel, EnPin, hal::stm32::Decay::slow>,
    hal::stm32::PwmDirBridge<PwmTimer, kPwmChannel, DirPin, EnPin>>;
static_assert(hal::HBridge<Bridge>);

// LSI nominally 40 kHz (RM0008: 30..60 kHz), so the 100 ms timeout is 67..133 ms.
using Watchdog = hal::stm32::Iwdg<40'000, 100>;
static_assert(hal::Watchdog<Watchdog>);

// The serial line to the host (SLCAN, boards/common/serial_line.hpp): USART1 on APB2 (72 MHz).
// PWM + DIR: TX PA9, RX PA10. IN1/IN2, where PA9 is IN2: remapped (AFIO) to TX PB6, RX PB7.
using SerialRegisters = hal::stm32::F1Usart1;
inline constexpr std::uint32_t kSerialBusHz = 72'000'000;
using SerialTxPin = std::conditional_t<kIn1In2, hal::stm32::f1::Pin<hal::stm32::f1::GPIOB_BASE, 6>,
                                       hal::stm32::f1::Pin<hal::stm32::f1::GPIOA_BASE, 9>>;
using SerialRxPin = std::conditional_t<kIn1In2, hal::stm32::f1::Pin<hal::stm32::f1::GPIOB_BASE, 7>,
                                       hal::stm32::f1::Pin<hal::stm32::f1::GPIOA_BASE, 10>>;

// The CAN bus (boards/common/can_line.hpp, the ldm-app-can-* images): CAN1 on APB1 (36 MHz),
// RX PA11 (input, pull-up), TX PA12 (alternate push-pull), not remapped: neither bridge style
// uses them. They are also the USB pins, which the firmware does not use (README.md).
inline constexpr std::uint32_t kCanBusHz = 36'000'000;
using CanRxPin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOA_BASE, 11>;
using CanTxPin = hal::stm32::f1::Pin<hal::stm32::f1::GPIOA_BASE, 12>;

using TickSource = hal::stm32::SysTickSource;

// Pins and TIM1 configured, bridge off (safe) when this returns; TIM1 frozen (outputs low) while
// a debugger halts the core. First call configures.
Bridge& bridge() noexcept;
Watchdog& watchdog() noexcept;
// Calls `handler` at kTickHz from the SysTick interrupt (assumes init_clocks() reached kCoreHz).
void start_tick(void (*handler)() noexcept) noexcept;
// Every bridge pin a low GPIO output (EN, DIR, PWM; EN, IN1, IN2), registers only: Reset_Handler
// calls it first.
void drive_bridge_pins_low() noexcept;
// The pins as above and TIM1's outputs stopped (MOE off): for fault handlers.
void force_bridge_off() noexcept;
// USART1's clock on (and its remap for IN1/IN2), its TX and RX pins handed to it: before the
// USART's init().
void init_serial_pins() noexcept;
// CAN1's clock on, its RX and TX pins handed to it: before the controller's init().
void init_can_pins() noexcept;
// The reset flags (RCC_CSR) of the last reset, cleared (RMVF) for the next one.
hal::stm32::ResetFlags take_reset_flags() noexcept;

}  // namespace ldm::board
