// The serial line every application image takes its commands on: USART1 (board.hpp: the pins
// and the bus clock) at 115,200 baud 8N1 speaking SLCAN (serial_node.hpp), its interrupt below
// the tick's priority. The image defines USART1_IRQHandler to call g_serial_usart.on_interrupt().
#pragma once

#include <cstdint>

#include "board.hpp"
#include "irq_priority.hpp"
#include "ldm/hal/stm32/scs.hpp"
#include "ldm/hal/stm32/usart.hpp"

namespace ldm::board {

inline constexpr std::uint32_t kSerialBaud = 115'200;
inline constexpr auto kSerialBrr = hal::stm32::usart_brr(kSerialBusHz, kSerialBaud);
static_assert(kSerialBrr.ok(), "the serial line's bus clock cannot make its baud");

// Receive ring: 63 bytes, 5.5 ms of the line, against a main loop that comes round within a
// plan (0.5 ms). Transmit ring: 127 bytes, about six 8-byte frame lines (22 bytes each) or nine
// heartbeats (14): the node keeps what does not fit in its own queue.
using SerialUsart = hal::stm32::Usart<SerialRegisters, 64, 128>;

inline constinit SerialUsart g_serial_usart{};

// USART1 on its pins at kSerialBaud, its interrupt enabled (below the tick: irq_priority.hpp).
// Before start_tick().
inline void start_serial_line() noexcept {
  namespace scs = hal::stm32::scs;
  constexpr unsigned irq = hal::stm32::usart::IRQ_USART1;
  init_serial_pins();
  g_serial_usart.init(kSerialBrr.value());
  scs::systick_set_priority(kTickPriority);
  scs::nvic_set_priority(irq, kSerialPriority);
  scs::nvic_enable(irq);
}

}  // namespace ldm::board
