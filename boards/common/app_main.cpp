// The firmware application image for any board: why it started (reset flags, fault record),
// clocks, bridge off, the application on the board's tick interrupt and its planning in the main
// loop, watchdog on. After a watchdog reset or a processor fault it starts latched in the fault
// state with that reason, and plays nothing until a clear command. Built with
// LDM_DEMO_SEQUENCE=1 (the ldm-demo-<board> image) it plays a built-in demo sequence; the
// image a board is flashed with takes its commands over SLCAN on USART1 (serial_line.hpp,
// serial_node.hpp): the CAN node (ldm/can_node.hpp) in front of the application.
#include <array>

#include "application.hpp"
#include "board.hpp"
#include "start_cause.hpp"

#ifndef LDM_DEMO_SEQUENCE
#define LDM_DEMO_SEQUENCE 0
#endif
#if !LDM_DEMO_SEQUENCE
#include "ldm/can_node.hpp"
#include "node_params.hpp"
#include "serial_line.hpp"
#include "serial_node.hpp"
#endif

// 1: run even when the PLL did not lock (QEMU models no RCC). On hardware the tick would then
// run slow and every profile with it, so by default the image stays in the safe state.
#ifndef LDM_ALLOW_HSI
#define LDM_ALLOW_HSI 0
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
using AppSerial = board::SerialNode<board::Application, AppNode, board::SerialUsart>;
#endif

}  // namespace

#if !LDM_DEMO_SEQUENCE
extern "C" void USART1_IRQHandler() noexcept { ldm::board::g_serial_usart.on_interrupt(); }
#endif

// For a debugger: how the clocks came up (bounded waits; a missing crystal leaves the HSI).
ldm::board::ClockReport g_clock_report{};

int main() {
  // First: the reset flags and the fault record are read once and cleared for the next reset.
  const StartCause cause = board::take_start_cause();
  g_clock_report = board::init_clocks();
  // Power-on: the scheduler's constructor turns the bridge off before anything can drive it.
  board::Application& app = board::make_application();
  if (!g_clock_report.pll_ready && !LDM_ALLOW_HSI) {
    // Wrong clock: never drive the coil; stay safe, watchdog fed, the report readable.
    board::Watchdog& dog = board::watchdog();
    dog.start();
    for (;;) dog.feed();
  }
  app.start(cause);  // watchdog or fault reset: latched in the fault state with its reason
#if LDM_DEMO_SEQUENCE
  board::start_tick(demo_tick);
  for (;;) app.poll();
#else
  static can::NoParamStore store;
  constexpr can::NodeParams params =
      board::default_node_params(board::kTickUs, board::application_config().limit);
  static AppNode node{app, params, store};
  static AppSerial serial{app, node, board::g_serial_usart};
  board::start_serial_line();
  board::start_tick(board::application_tick);
  for (;;) serial.poll();  // the serial line, the node, then the App's planning
#endif
}
