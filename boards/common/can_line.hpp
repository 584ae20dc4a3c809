// The CAN bus the ldm-app-can-<board> images take their commands on (app_main.cpp built with
// LDM_TRANSPORT_CAN=1): bxCAN's CAN1 (hal/stm32/bxcan.hpp) at 500 kbit/s from the board's APB1
// clock (board.hpp: kCanBusHz, the pins, init_can_pins()), hardware filters for the node's
// identifiers and the broadcast's, automatic bus-off recovery (MCR ABOM).
//
// Contexts. The RX0 interrupt (IRQ 20, below the tick: irq_priority.hpp) hands every frame of
// FIFO0 to Node::receive(), the node's one receive context (an e-stop acts there at once); the
// main loop's Node::poll(g_can) decodes them, submits the commands (the App's one producer) and
// sends the answers, heartbeats and status through try_send() (three mailboxes, then the node's
// own queue). The bus state is polled, not interrupt-driven: Node::poll() reads bus_state() on
// every pass and trips the App (Fault::bus_fault) on an entry into bus-off. A pass is at most a
// plan (kPlanDeadlineUs, 0.5 ms; the costliest about 1 ms) while bxCAN's automatic recovery
// waits for 128 x 11 recessive bits (2.8 ms at 500 kbit/s) at least, so no bus-off goes unseen
// and the SCE interrupt (IRQ 22) is not needed.
//
// The image defines CAN1_RX0_IRQHandler to call g_can.on_rx_interrupt() into its node.
#pragma once

#include <cstdint>

#include "board.hpp"
#include "irq_priority.hpp"
#include "ldm/hal/stm32/bxcan.hpp"
#include "ldm/hal/stm32/scs.hpp"

namespace ldm::board {

inline constexpr std::uint32_t kCanBitRate = 500'000;
inline constexpr auto kCanTiming = hal::stm32::bxcan_bit_timing(kCanBusHz, kCanBitRate);
static_assert(kCanTiming.ok(), "the board's APB1 clock cannot make the CAN bit rate exactly");
static_assert(kCanTiming.value().valid());

using CanController = hal::stm32::Bxcan<hal::stm32::Can1Registers>;
inline constinit CanController g_can{};

// How the controller came up, for a debugger (as g_clock_report is for the clocks).
struct CanReport {
  bool attempted = false;  // false: the image stopped before (the clock check) or is no CAN image
  hal::stm32::BxcanStatus status = hal::stm32::BxcanStatus::ok;
  std::uint32_t init_polls = 0;  // MSR reads init() spent waiting for its two mode changes

  // On the bus, or about to be: no_leave_ack is a bus never seen idle (no transceiver yet, a
  // dominant bus), which the controller joins by itself once it sees 11 recessive bits.
  constexpr bool usable() const {
    return attempted &&
           (status == hal::stm32::BxcanStatus::ok || status == hal::stm32::BxcanStatus::no_leave_ack);
  }
};

// CAN1's clock and pins, then the controller (filters for `node` and the broadcast, FIFO0's
// message-pending interrupt enabled in the controller, not yet in the NVIC). Each of init()'s
// two waits is bounded (kBxcanModePolls reads of MSR, about 10 ms at 72 MHz).
inline CanReport start_can_line(std::uint8_t node) noexcept {
  init_can_pins();
  hal::stm32::BxcanConfig config;
  config.timing = kCanTiming.value();
  config.node = node;
  CanReport r;
  r.attempted = true;
  r.status = g_can.init(config);
  r.init_polls = g_can.init_polls();
  return r;
}

// The RX0 interrupt on, below the tick: once its handler's node exists, before start_tick().
inline void enable_can_receive() noexcept {
  namespace scs = hal::stm32::scs;
  constexpr unsigned irq = hal::stm32::bxcan::IRQ_CAN1_RX0;
  scs::systick_set_priority(kTickPriority);
  scs::nvic_set_priority(irq, kCanPriority);
  scs::nvic_enable(irq);
}

}  // namespace ldm::board
