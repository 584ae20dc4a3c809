// Blue Pill wiring: peripheral clocks, pin modes, and the one bridge, watchdog and tick.
#include "board.hpp"

#include "ldm/hal/stm32/rcc_f1.hpp"

namespace ldm::board {

namespace {
namespace f1 = hal::stm32::f1;
Bridge g_bridge;  // constant-initialised; configured on the first bridge() call
bool g_bridge_configured = false;
Watchdog g_watchdog;
}  // namespace

Bridge& bridge() noexcept {
  if (!g_bridge_configured) {
    f1::RccRegisters& rcc = f1::rcc();
    rcc.APB2ENR = rcc.APB2ENR | f1::APB2ENR_IOPAEN | f1::APB2ENR_IOPBEN | f1::APB2ENR_TIM1EN;
    (void)rcc.APB2ENR;  // read back: the clocks are on before the first peripheral access
    // Enable low before the pin becomes an output, so the driver never sees it high.
    EnPin::write(false);
    EnPin::configure_output();
    DirPin::write(false);
    DirPin::configure_output();
    g_bridge.init(kPwmPeriodCounts);  // compare 0, outputs off
    PwmPin::configure_alternate();    // TIM1 drives PA8 only now that its compare is 0
    g_bridge_configured = true;
  }
  return g_bridge;
}

Watchdog& watchdog() noexcept { return g_watchdog; }

void start_tick(void (*handler)() noexcept) noexcept { TickSource::start<kCoreHz, kTickHz>(handler); }

void force_bridge_off() noexcept {
  EnPin::write(false);
  PwmTimer::set_compare<kPwmChannel>(0);
}

}  // namespace ldm::board
