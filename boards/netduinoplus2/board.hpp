// Netduino Plus 2 (STM32F405RG, Cortex-M4F, 168 MHz from a 25 MHz crystal), which QEMU runs as
// -M netduinoplus2: clocks, pin map and the board API. IN1/IN2 bridge on TIM3 (see README.md).
#pragma once

#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/cycle_counter.hpp"
#include "ldm/hal/stm32/gpio_f2f4.hpp"
#include "ldm/hal/stm32/in1in2_bridge.hpp"
#include "ldm/hal/stm32/iwdg.hpp"
#include "ldm/hal/stm32/reset_flags.hpp"
#include "ldm/hal/stm32/systick_tick.hpp"
#include "ldm/hal/stm32/usart.hpp"

namespace ldm::board {

inline constexpr const char* kName = "netduinoplus2";
inline constexpr std::uint32_t kHseHz = 25'000'000;
// What init_clocks() configures, and the SYSCLK QEMU models for this machine.
inline constexpr std::uint32_t kCoreHz = 168'000'000;
inline constexpr std::uint32_t kPwmHz = 20'000;
inline constexpr std::uint32_t kTickHz = 10'000;
// The driver's wake-up after its enable (sleep) pin goes high before it drives: DRV8876 nSLEEP
// t_wake is about 1 ms; a move from idle enables the bridge this long before its first stage.
inline constexpr std::uint32_t kDriverWakeUs = 1'000;

// TIM3 sits on APB1 (42 MHz = HCLK / 4); with APB1 divided, timers run at twice that.
inline constexpr std::uint32_t kPwmTimerHz = 84'000'000;
inline constexpr std::uint32_t kPwmPeriodCounts = kPwmTimerHz / kPwmHz;  // 4200
static_assert(kPwmTimerHz % kPwmHz == 0 && kPwmPeriodCounts <= hal::stm32::kMaxPwmPeriodCounts);

struct ClockReport {
  bool hse_ready;            // false: no crystal (always under QEMU); the core stays on HSI, 16 MHz
  bool pll_ready;            // false: PLL never locked; the core stays on HSI
  std::uint32_t wait_loops;  // polls spent waiting on ready flags
};
// HSE 25 MHz / 25 * 336 / 2 = 168 MHz, APB1 42, APB2 84 MHz, flash 5 wait states. Bounded waits.
ClockReport init_clocks() noexcept;

// Pin map: TIM3_CH1 on PC6 (AF2) to IN1, TIM3_CH2 on PC7 (AF2) to IN2, PB13 driver enable.
using In1Pin = hal::stm32::f2f4::Pin<hal::stm32::f2f4::GPIOC_BASE, 6>;
using In2Pin = hal::stm32::f2f4::Pin<hal::stm32::f2f4::GPIOC_BASE, 7>;
using EnPin = hal::stm32::f2f4::Pin<hal::stm32::f2f4::GPIOB_BASE, 13>;
// QEMU models TIM2-5 only, so the bridge uses TIM3 (TIM2 is the cycle counter). A general-purpose
// timer: a debug halt does not turn its outputs off (see board.cpp), unlike the bluepill's TIM1.
using PwmTimer = hal::stm32::PwmTimer<hal::stm32::tim::TIM3_BASE, hal::stm32::TimerKind::general>;
inline constexpr unsigned kIn1Channel = 1;
inline constexpr unsigned kIn2Channel = 2;

// Slow decay (brake in the off time): mean coil voltage = duty x supply, as the model assumes.
using Bridge = hal::stm32::In1In2Bridge<PwmTimer, kIn1Channel, kIn2Channel, EnPin, hal::stm32::Decay::slow>;
static_assert(hal::HBridge<Bridge>);

// LSI nominally 32 kHz (RM0090 / DS8626: 17..47 kHz), so the 100 ms timeout is 68..188 ms.
using Watchdog = hal::stm32::Iwdg<32'000, 100>;
static_assert(hal::Watchdog<Watchdog>);

// The serial line to the host (SLCAN, boards/common/serial_line.hpp): USART1 on APB2
// (84 MHz = HCLK / 2), TX PA9 and RX PA10 (AF7). QEMU connects its first -serial to it.
using SerialRegisters = hal::stm32::F2F4Usart1;
inline constexpr std::uint32_t kSerialBusHz = 84'000'000;
using SerialTxPin = hal::stm32::f2f4::Pin<hal::stm32::f2f4::GPIOA_BASE, 9>;
using SerialRxPin = hal::stm32::f2f4::Pin<hal::stm32::f2f4::GPIOA_BASE, 10>;

// The CAN bus (boards/common/can_line.hpp, the ldm-app-can-* images): CAN1 on APB1
// (42 MHz = HCLK / 4), RX PB8 and TX PB9 (AF9), clear of the bridge and the serial line. (PA11 / PA12,
// the other choice, are the MCU's USB OTG FS pins.)
inline constexpr std::uint32_t kCanBusHz = 42'000'000;
using CanRxPin = hal::stm32::f2f4::Pin<hal::stm32::f2f4::GPIOB_BASE, 8>;
using CanTxPin = hal::stm32::f2f4::Pin<hal::stm32::f2f4::GPIOB_BASE, 9>;

using TickSource = hal::stm32::SysTickSource;
// TIM2, free-running: one count per instruction under QEMU -icount shift=0 (timer clocks on
// hardware, 84 MHz).
using CycleCounter = hal::stm32::CycleCounter<hal::stm32::tim::TIM2_BASE>;

// Pins and TIM3 configured, bridge off (safe) when this returns. First call configures.
Bridge& bridge() noexcept;
Watchdog& watchdog() noexcept;
// Calls `handler` at kTickHz from the SysTick interrupt (assumes the core runs at kCoreHz).
void start_tick(void (*handler)() noexcept) noexcept;
// Enables TIM2's clock and starts it counting from 0.
void start_cycle_counter() noexcept;
// Every bridge pin (EN, IN1, IN2) a low GPIO output, registers only: Reset_Handler calls it first.
void drive_bridge_pins_low() noexcept;
// The pins as above and TIM3's compares 0, loaded at once: for fault handlers.
void force_bridge_off() noexcept;
// USART1's clock on, and PA9 / PA10 handed to it: before the USART's init().
void init_serial_pins() noexcept;
// CAN1's clock on, and PB8 / PB9 handed to it: before the controller's init().
void init_can_pins() noexcept;
// The reset flags (RCC_CSR) of the last reset, cleared (RMVF) for the next one. QEMU: none set.
hal::stm32::ResetFlags take_reset_flags() noexcept;

}  // namespace ldm::board
