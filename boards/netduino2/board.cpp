// Netduino 2 wiring: peripheral clocks, pin modes, and the one bridge, watchdog and tick.
#include "board.hpp"

#include "ldm/hal/stm32/bxcan.hpp"
#include "ldm/hal/stm32/rcc_f2f4.hpp"

namespace ldm::board {

namespace {
namespace f2f4 = hal::stm32::f2f4;
Bridge g_bridge;  // constant-initialised; configured on the first bridge() call
bool g_bridge_configured = false;
Watchdog g_watchdog;
}  // namespace

void drive_bridge_pins_low() noexcept {
  f2f4::RccRegisters& rcc = f2f4::rcc();
  rcc.AHB1ENR = rcc.AHB1ENR | f2f4::ahb1enr_gpioen(1) | f2f4::ahb1enr_gpioen(2);  // B, C
  (void)rcc.AHB1ENR;  // read back: the clocks are on before the first port access
  // Output data low before each pin becomes an output, so none is ever driven high. EN first.
  EnPin::write(false);
  EnPin::configure_output();
  PwmPin::write(false);
  PwmPin::configure_output();
  DirPin::write(false);
  DirPin::configure_output();
}

Bridge& bridge() noexcept {
  if (!g_bridge_configured) {
    drive_bridge_pins_low();  // (done at reset already; here again for an image that skipped it)
    f2f4::RccRegisters& rcc = f2f4::rcc();
    rcc.APB1ENR = rcc.APB1ENR | f2f4::APB1ENR_TIM3EN;
    (void)rcc.APB1ENR;
    g_bridge.init(kPwmPeriodCounts);  // compare 0, outputs off
    // No DBGMCU freeze for TIM3: a frozen general-purpose timer holds its output at the level of
    // the halt, high if the pulse was on (100 % duty for the whole halt); running on, it keeps
    // the last duty, within the limit. Either way only the watchdog (not frozen by this
    // firmware) ends it, by a reset; the bluepill's TIM1 turns its output off instead.
    PwmPin::configure_alternate(f2f4::AF2_TIM3_TIM4_TIM5);  // TIM3 takes the pin at compare 0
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
  drive_bridge_pins_low();  // plain outputs, low: off now, whatever TIM3 is doing
  if (g_bridge_configured) PwmTimer::stop_outputs();
}

void init_serial_pins() noexcept {
  f2f4::RccRegisters& rcc = f2f4::rcc();
  rcc.AHB1ENR = rcc.AHB1ENR | f2f4::ahb1enr_gpioen(0);  // A
  rcc.APB2ENR = rcc.APB2ENR | hal::stm32::usart::F2F4_RCC_APB2ENR_USART1EN;
  (void)rcc.APB2ENR;  // read back: the clocks are on before the first access
  SerialTxPin::configure_alternate(hal::stm32::usart::kAfUsart1);
  SerialRxPin::configure_alternate(hal::stm32::usart::kAfUsart1);
}

void init_can_pins() noexcept {
  namespace bx = hal::stm32::bxcan;
  f2f4::RccRegisters& rcc = f2f4::rcc();
  rcc.AHB1ENR = rcc.AHB1ENR | f2f4::ahb1enr_gpioen(1);  // B
  rcc.APB1ENR = rcc.APB1ENR | bx::RCC_APB1ENR_CAN1EN;
  (void)rcc.APB1ENR;  // read back: the clocks are on before the first access
  CanRxPin::configure_alternate(bx::kAfCan1);
  CanTxPin::configure_alternate(bx::kAfCan1);
}

hal::stm32::ResetFlags take_reset_flags() noexcept {
  f2f4::RccRegisters& rcc = f2f4::rcc();
  const std::uint32_t csr = rcc.CSR;
  rcc.CSR = csr | f2f4::CSR_RMVF;
  return hal::stm32::f2f4_reset_flags(csr);
}

}  // namespace ldm::board
