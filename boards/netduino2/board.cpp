// Netduino 2 wiring: peripheral clocks, pin modes, and the one bridge, watchdog and tick.
#include "board.hpp"

#include "ldm/hal/stm32/rcc_f2f4.hpp"

namespace ldm::board {

namespace {
namespace f2f4 = hal::stm32::f2f4;
Bridge g_bridge;  // constant-initialised; configured on the first bridge() call
bool g_bridge_configured = false;
Watchdog g_watchdog;
}  // namespace

Bridge& bridge() noexcept {
  if (!g_bridge_configured) {
    f2f4::RccRegisters& rcc = f2f4::rcc();
    rcc.AHB1ENR = rcc.AHB1ENR | f2f4::ahb1enr_gpioen(1) | f2f4::ahb1enr_gpioen(2);  // B, C
    rcc.APB1ENR = rcc.APB1ENR | f2f4::APB1ENR_TIM3EN;
    (void)rcc.APB1ENR;  // read back: the clocks are on before the first peripheral access
    // Enable low before the pin becomes an output, so the driver never sees it high.
    EnPin::write(false);
    EnPin::configure_output();
    DirPin::write(false);
    DirPin::configure_output();
    g_bridge.init(kPwmPeriodCounts);  // compare 0, outputs off
    PwmPin::configure_alternate(f2f4::AF2_TIM3_TIM4_TIM5);
    g_bridge_configured = true;
  }
  return g_bridge;
}

Watchdog& watchdog() noexcept { return g_watchdog; }

void start_tick(void (*handler)() noexcept) noexcept { TickSource::start<kCoreHz, kTickHz>(handler); }

void start_cycle_counter() noexcept {
  f2f4::RccRegisters& rcc = f2f4::rcc();
  rcc.APB1ENR = rcc.APB1ENR | f2f4::APB1ENR_TIM2EN;
  (void)rcc.APB1ENR;
  CycleCounter::start();
}

void force_bridge_off() noexcept {
  EnPin::write(false);
  PwmTimer::set_compare<kPwmChannel>(0);
}

}  // namespace ldm::board
