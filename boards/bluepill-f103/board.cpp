// Blue Pill wiring: peripheral clocks, pin modes, and the one bridge, watchdog and tick.
#include "board.hpp"

#include "ldm/hal/stm32/bxcan.hpp"
#include "ldm/hal/stm32/dbgmcu.hpp"
#include "ldm/hal/stm32/rcc_f1.hpp"

namespace ldm::board {

namespace {
namespace f1 = hal::stm32::f1;
Bridge g_bridge;  // constant-initialised; configured on the first bridge() call
bool g_bridge_configured = false;
Watchdog g_watchdog;

void enable_gpio_clocks() noexcept {
  f1::RccRegisters& rcc = f1::rcc();
  rcc.APB2ENR = rcc.APB2ENR | f1::APB2ENR_IOPAEN | f1::APB2ENR_IOPBEN;
  (void)rcc.APB2ENR;  // read back: the clocks are on before the first port access
}
}  // namespace

void drive_bridge_pins_low() noexcept {
  enable_gpio_clocks();
  // Output data low before each pin becomes an output, so none is ever driven high. EN first.
  EnPin::write(false);
  EnPin::configure_output();
  PwmPin::write(false);
  PwmPin::configure_output();
  if constexpr (kIn1In2) {
    In2Pin::write(false);
    In2Pin::configure_output();
  } else {
    DirPin::write(false);
    DirPin::configure_output();
  }
}

Bridge& bridge() noexcept {
  if (!g_bridge_configured) {
    drive_bridge_pins_low();  // (done at reset already; here again for an image that skipped it)
    f1::RccRegisters& rcc = f1::rcc();
    rcc.APB2ENR = rcc.APB2ENR | f1::APB2ENR_TIM1EN;
    (void)rcc.APB2ENR;
    g_bridge.init(kPwmPeriodCounts);  // compare 0, outputs off
    // A debugger halt freezes TIM1, which then drives its outputs low (OSSI, idle low): the
    // coil is off while the core is halted.
    f1::freeze_on_debug_halt(f1::DBG_TIM1_STOP);
    // TIM1 takes the pins only now that its compares are 0.
    PwmPin::configure_alternate();
    if constexpr (kIn1In2) In2Pin::configure_alternate();
    g_bridge_configured = true;
  }
  return g_bridge;
}

Watchdog& watchdog() noexcept { return g_watchdog; }

void start_tick(void (*handler)() noexcept) noexcept { TickSource::start<kCoreHz, kTickHz>(handler); }

void force_bridge_off() noexcept {
  drive_bridge_pins_low();  // plain outputs, low: off now, whatever TIM1 is doing
  if (g_bridge_configured) PwmTimer::stop_outputs();
}

void init_serial_pins() noexcept {
  namespace u = hal::stm32::usart;
  enable_gpio_clocks();  // A, B
  f1::RccRegisters& rcc = f1::rcc();
  rcc.APB2ENR = rcc.APB2ENR | u::F1_RCC_APB2ENR_USART1EN | (kIn1In2 ? u::F1_RCC_APB2ENR_AFIOEN : 0u);
  (void)rcc.APB2ENR;  // read back: the clocks are on before the first access
  if constexpr (kIn1In2) {
    hal::stm32::Reg& mapr = hal::stm32::block_at<hal::stm32::Reg>(u::F1_AFIO_MAPR_ADDR);
    // SWJ_CFG is write-only (reads undefined): written 0, full SWJ as at reset, so SWD stays on.
    mapr = (mapr & ~u::F1_AFIO_MAPR_SWJ_CFG_MASK) | u::F1_AFIO_MAPR_USART1_REMAP;
  }
  SerialTxPin::configure_alternate();
  SerialRxPin::configure(f1::CNF_INPUT_FLOATING | f1::MODE_INPUT);
}

void init_can_pins() noexcept {
  enable_gpio_clocks();  // A, B
  f1::RccRegisters& rcc = f1::rcc();
  rcc.APB1ENR = rcc.APB1ENR | hal::stm32::bxcan::RCC_APB1ENR_CAN1EN;
  (void)rcc.APB1ENR;  // read back: the clock is on before the first access
  // AFIO's CAN_REMAP stays at its reset value (RX PA11, TX PA12). RX: input with pull-up (CNF
  // 0b10 in input mode, ODR 1), recessive while no transceiver drives it.
  constexpr std::uint32_t kCnfInputPull = 0b10u << 2;
  CanRxPin::write(true);
  CanRxPin::configure(kCnfInputPull | f1::MODE_INPUT);
  CanTxPin::configure_alternate();
}

hal::stm32::ResetFlags take_reset_flags() noexcept {
  f1::RccRegisters& rcc = f1::rcc();
  const std::uint32_t csr = rcc.CSR;
  rcc.CSR = csr | f1::CSR_RMVF;
  return hal::stm32::f1_reset_flags(csr);
}

}  // namespace ldm::board
