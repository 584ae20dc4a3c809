// Shared startup pieces every board's startup.cpp uses: the vector table layout and builder,
// the handlers in boards/common, and the per-board hook that forces the bridge off on a fault.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ldm/hal/stm32/bxcan.hpp"
#include "ldm/hal/stm32/usart.hpp"

extern "C" {
[[noreturn]] void Reset_Handler() noexcept;
[[noreturn]] void Default_Handler() noexcept;
void SysTick_Handler() noexcept;
// USART1, the serial line to the host (IRQ 37 on the F103, F205 and F405). Weak in handlers.cpp:
// Default_Handler (an unexpected interrupt) unless the image defines it.
void USART1_IRQHandler() noexcept;
// CAN1 FIFO0 message pending (IRQ 20: CAN1_RX0 on the F205 and F405, USB_LP_CAN1_RX0 on the
// F103), the CAN images' receive. Weak in handlers.cpp, like USART1's.
void CAN1_RX0_IRQHandler() noexcept;
// Called by Default_Handler with the exception number (IPSR) after the bridge is off and the
// fault record written, before it resets the MCU. Weak and empty here; test images override it
// to report the fault (and exit, or return to let the reset happen).
void ldm_fault_hook(std::uint32_t exception_number) noexcept;
extern std::uint32_t _estack[];  // top of RAM, from the linker script
}

namespace ldm::board {

// Drives every bridge pin low as a plain GPIO output (driver enable, direction, the PWM or
// IN1/IN2 inputs), through the registers only: no RAM, no clocks but the GPIO ports' own. Called
// first by Reset_Handler, before .data, .bss and the clock bring-up, so nothing floats for the
// milliseconds the clocks take. Defined by each board.
void drive_bridge_pins_low() noexcept;
// Turns the bridge off at once straight through the registers (the pins as above, and the PWM
// timer's outputs stopped if it runs), whatever state the program is in: for fault handlers.
// Defined by each board.
void force_bridge_off() noexcept;

namespace startup {

using Handler = void (*)() noexcept;

// ARMv7-M vector table: initial stack pointer, 15 system exceptions, then the device's IRQs.
template <std::size_t IrqCount>
struct VectorTable {
  const void* initial_sp;
  Handler system[15];
  Handler irq[IrqCount];
};

// Every entry Default_Handler except Reset, SysTick (the scheduler tick), USART1 and CAN1 RX0.
template <std::size_t IrqCount>
constexpr VectorTable<IrqCount> make_vector_table() {
  static_assert(IrqCount > hal::stm32::usart::IRQ_USART1);
  VectorTable<IrqCount> t{};
  t.initial_sp = _estack;
  for (Handler& h : t.system) h = Default_Handler;
  t.system[0] = Reset_Handler;                                      // exception 1
  t.system[6] = t.system[7] = t.system[8] = t.system[9] = nullptr;  // reserved, 7-10
  t.system[12] = nullptr;                                           // reserved, 13
  t.system[14] = SysTick_Handler;                                   // exception 15
  for (Handler& h : t.irq) h = Default_Handler;
  t.irq[hal::stm32::usart::IRQ_USART1] = USART1_IRQHandler;
  t.irq[hal::stm32::bxcan::IRQ_CAN1_RX0] = CAN1_RX0_IRQHandler;
  return t;
}

}  // namespace startup
}  // namespace ldm::board
