// The firmware application image for any board: why it started (reset flags, fault record),
// clocks, bridge off, the application on the board's tick interrupt and its planning in the main
// loop, watchdog on. After a watchdog reset or a processor fault it starts latched in the fault
// state with that reason, and plays nothing until a clear command. Built with
// LDM_DEMO_SEQUENCE=1 (the ldm-demo-<board> image) it plays a built-in demo sequence; the
// images a board is flashed with put the CAN node (ldm/can_node.hpp) in front of the
// application, on one transport, the node's one receive context: SLCAN on USART1 by default
// (ldm-app-<board>: serial_line.hpp, serial_node.hpp), or with LDM_TRANSPORT_CAN=1 the CAN bus
// on bxCAN (ldm-app-can-<board>: can_line.hpp).
#include <array>

#include "application.hpp"
#include "board.hpp"
#include "start_cause.hpp"

#ifndef LDM_DEMO_SEQUENCE
#define LDM_DEMO_SEQUENCE 0
#endif
#ifndef LDM_TRANSPORT_CAN
#define LDM_TRANSPORT_CAN 0
#endif
#if !LDM_DEMO_SEQUENCE
#include "ldm/can_node.hpp"
#include "node_params.hpp"
#if LDM_TRANSPORT_CAN
#include "can_line.hpp"
#else
#include "serial_line.hpp"
#include "serial_node.hpp"
#endif
#endif

// 1: run even when the PLL did not lock (QEMU models no RCC). On hardware the tick would then
// run slow and every profile with it, so by default the image stays in the safe state.
#ifndef LDM_ALLOW_HSI
#define LDM_ALLOW_HSI 0
#endif
// 1: a test image (tests/qemu/test_can_no_ack.cpp) defines ldm_safe_state_hook(), called on
// every pass of the safe state's loop.
#ifndef LDM_SAFE_STATE_HOOK
#define LDM_SAFE_STATE_HOOK 0
#endif
#if LDM_SAFE_STATE_HOOK
extern "C" void ldm_safe_state_hook() noexcept;
#endif

namespace {

using namespace ldm;

#if LDM_DEMO_SEQUENCE
constexpr Command move_to(std::int32_t nm) {
  Command c;
  c.target = PositionNm{nm};
  return c;
}
// Up, down, a retarget mid-move, then back to rest: one pass, then hold.
constexpr std::array<TimedCommand, 4> kDemo{{
    {1'000, move_to(10'000'000)},
    {6'000, move_to(2'000'000)},
    {11'000, move_to(8'000'000)},
    {11'150, move_to(0)},
}};

void demo_tick() noexcept {
  board::g_application->play_sequence(kDemo);
  board::application_tick();
}
#else
// Parameters are not saved on the boards yet: SaveParams answers save_failed.
using AppNode = can::Node<board::Application, can::NoParamStore>;
#if LDM_TRANSPORT_CAN
AppNode* g_node = nullptr;  // set before the receive interrupt is enabled
#else
using AppSerial = board::SerialNode<board::Application, AppNode, board::SerialUsart>;
#endif
#endif

// The coil is never driven: the watchdog fed, nothing else, the reports readable.
[[noreturn]] void stay_safe() noexcept {
  board::Watchdog& dog = board::watchdog();
  dog.start();
  for (;;) {
    dog.feed();
#if LDM_SAFE_STATE_HOOK
    ldm_safe_state_hook();
#endif
  }
}

}  // namespace

#if !LDM_DEMO_SEQUENCE && LDM_TRANSPORT_CAN
extern "C" void CAN1_RX0_IRQHandler() noexcept {
  ldm::board::g_can.on_rx_interrupt([](const ldm::hal::CanFrame& f) { g_node->receive(f); });
}
#elif !LDM_DEMO_SEQUENCE
extern "C" void USART1_IRQHandler() noexcept { ldm::board::g_serial_usart.on_interrupt(); }
#endif

// For a debugger: how the clocks came up (bounded waits; a missing crystal leaves the HSI).
ldm::board::ClockReport g_clock_report{};
#if !LDM_DEMO_SEQUENCE && LDM_TRANSPORT_CAN
// For a debugger: how the CAN controller came up (status no_init_ack: unclocked, or QEMU).
ldm::board::CanReport g_can_report{};
#endif

int main() {
  // First: the reset flags and the fault record are read once and cleared for the next reset.
  const StartCause cause = board::take_start_cause();
  g_clock_report = board::init_clocks();
  // Power-on: the scheduler's constructor turns the bridge off before anything can drive it.
  board::Application& app = board::make_application();
  // Wrong clock: never drive the coil.
  if (!g_clock_report.pll_ready && !LDM_ALLOW_HSI) stay_safe();
#if !LDM_DEMO_SEQUENCE && LDM_TRANSPORT_CAN
  // The controller before the watchdog runs (init's two bounded waits). No controller, no
  // commands: the safe state, g_can_report saying why.
  g_can_report = board::start_can_line(board::kNodeId);
  if (!g_can_report.usable()) stay_safe();
#endif
  app.start(cause);  // watchdog or fault reset: latched in the fault state with its reason
#if LDM_DEMO_SEQUENCE
  board::start_tick(demo_tick);
  for (;;) app.poll();
#else
  static can::NoParamStore store;
  constexpr can::NodeParams params =
      board::default_node_params(board::kTickUs, board::application_config().limit);
  static AppNode node{app, params, store};
#if LDM_TRANSPORT_CAN
  g_node = &node;
  board::enable_can_receive();
  board::start_tick(board::application_tick);
  for (;;) {
    app.poll();               // planning
    node.poll(board::g_can);  // the frames received, refusals, the bus state, heartbeat and status
  }
#else
  static AppSerial serial{app, node, board::g_serial_usart};
  board::start_serial_line();
  board::start_tick(board::application_tick);
  for (;;) serial.poll();  // the serial line, the node, then the App's planning
#endif
#endif
}
