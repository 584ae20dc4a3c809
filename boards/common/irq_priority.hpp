// The interrupt priorities every application image uses (0 most urgent .. 15; STM32 implements
// the top 4 bits). The SysTick tick preempts the transport's interrupt (the serial line's or the
// CAN controller's), never the reverse: the tick's time is what the budgets count, and a byte or
// a frame can wait (the USART holds one while the next arrives, bxCAN's FIFO0 three).
#pragma once

#include <cstdint>

namespace ldm::board {

inline constexpr std::uint8_t kTickPriority = 0;
inline constexpr std::uint8_t kSerialPriority = 1;  // USART1 (serial_line.hpp)
inline constexpr std::uint8_t kCanPriority = 1;     // CAN1 RX0 (can_line.hpp)

}  // namespace ldm::board
