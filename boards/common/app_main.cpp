// The firmware application image for any board: clocks, bridge off, the application on the
// board's tick interrupt and its planning in the main loop, watchdog on. Until the CAN issue
// feeds the command queue, a built-in demo sequence drives it (LDM_DEMO_SEQUENCE=0 disables it).
#include <array>

#include "board.hpp"
#include "ldm/app.hpp"
#include "ldm/hal/cortexm/irq.hpp"

#ifndef LDM_DEMO_SEQUENCE
#define LDM_DEMO_SEQUENCE 1
#endif
// 1: run even when the PLL did not lock (QEMU models no RCC). On hardware the tick would then
// run slow and every profile with it, so by default the image stays in the safe state.
#ifndef LDM_ALLOW_HSI
#define LDM_ALLOW_HSI 0
#endif

namespace {

using namespace ldm;

// The calibrated plant (here the documented default: w 41.27 rad/s, zeta 0.80 with its back-EMF
// damping, 15 % -> 10 mm, 100 us ticks) and the duty limit (57.97 %).
constexpr ModelSpec kModel{41'265'760, 803'000, 66'666'667, 1'000'000 / board::kTickHz};
constexpr Duty kLimit = Duty::from_q16(37'990);

#if LDM_DEMO_SEQUENCE
// Up, down, a retarget mid-move, then back to rest: one pass, then hold.
constexpr std::array<TimedCommand, 4> kDemo{{
    {1'000, {CommandKind::move, PositionNm{10'000'000}}},
    {6'000, {CommandKind::move, PositionNm{2'000'000}}},
    {11'000, {CommandKind::move, PositionNm{8'000'000}}},
    {11'150, {CommandKind::move, PositionNm{0}}},
}};
#endif

using BoardApp = App<board::Bridge, board::Watchdog>;
BoardApp* g_app = nullptr;

void on_tick() noexcept {
#if LDM_DEMO_SEQUENCE
  g_app->play_sequence(kDemo);
#endif
  g_app->on_tick();
}

}  // namespace

// For a debugger: how the clocks came up (bounded waits; a missing crystal leaves the HSI).
ldm::board::ClockReport g_clock_report{};

int main() {
  g_clock_report = board::init_clocks();
  // Power-on: the scheduler's constructor turns the bridge off before anything can drive it.
  static const Model model = make_model(kModel).value();
  static BoardApp app{board::bridge(), board::watchdog(), model, kLimit};
  if (!g_clock_report.pll_ready && !LDM_ALLOW_HSI) {
    // Wrong clock: never drive the coil; stay safe, watchdog fed, the report readable.
    board::Watchdog& dog = board::watchdog();
    dog.start();
    for (;;) dog.feed();
  }
  g_app = &app;
  app.start();
  board::start_tick(on_tick);
  for (;;) app.poll();
}
