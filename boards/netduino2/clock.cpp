// Netduino 2 clock tree: 25 MHz HSE / 25 * 240 / 2 -> SYSCLK 120 MHz (48 MHz USB from /5);
// AHB 120, APB1 30, APB2 60 MHz (their maxima). Every ready flag is polled a bounded number of
// times and reported: QEMU's RCC reads 0, so there the core stays on its modelled clock.
#include "../common/bounded_wait.hpp"
#include "board.hpp"
#include "ldm/hal/stm32/rcc_f2f4.hpp"

namespace ldm::board {

namespace {
namespace f2f4 = hal::stm32::f2f4;
// About 100 ms at HSI's 16 MHz for the crystal; the PLL locks in ~100 us.
constexpr std::uint32_t kReadyPolls = 100'000;
static_assert(kHseHz / 25 * 240 / 2 == kCoreHz);
}  // namespace

ClockReport init_clocks() noexcept {
  f2f4::RccRegisters& rcc = f2f4::rcc();
  ClockReport report{false, false, 0};

  rcc.CR = rcc.CR | f2f4::CR_HSEON;
  const auto hse_up = [&] { return (rcc.CR & f2f4::CR_HSERDY) != 0; };
  report.hse_ready = bounded_wait(hse_up, kReadyPolls, report.wait_loops);
  if (!report.hse_ready) {
    rcc.CR = rcc.CR & ~f2f4::CR_HSEON;  // no crystal: stay on HSI
    return report;
  }

  rcc.PLLCFGR = f2f4::PLLCFGR_PLLSRC_HSE | f2f4::pllcfgr(25, 240, 2, 5);
  rcc.CR = rcc.CR | f2f4::CR_PLLON;
  const auto pll_up = [&] { return (rcc.CR & f2f4::CR_PLLRDY) != 0; };
  report.pll_ready = bounded_wait(pll_up, kReadyPolls, report.wait_loops);
  if (!report.pll_ready) return report;

  // Wait states before the clock goes up (RM0033 flash latency: 3 WS for 90..120 MHz at 2.7..3.6 V);
  // bus prescalers before the switch so APB1 and APB2 never run above their maxima.
  f2f4::FlashRegisters& flash = f2f4::flash();
  flash.ACR = f2f4::acr_latency(3) | f2f4::ACR_PRFTEN | f2f4::ACR_ICEN | f2f4::ACR_DCEN;
  rcc.CFGR = (rcc.CFGR & ~(f2f4::CFGR_PPRE1_MASK | f2f4::CFGR_PPRE2_MASK)) | f2f4::CFGR_HPRE_DIV1 |
             f2f4::CFGR_PPRE1_DIV4 | f2f4::CFGR_PPRE2_DIV2;
  rcc.CFGR = (rcc.CFGR & ~f2f4::CFGR_SW_MASK) | f2f4::CFGR_SW_PLL;
  const auto switched = [&] { return (rcc.CFGR & f2f4::CFGR_SWS_MASK) == f2f4::CFGR_SWS_PLL; };
  bounded_wait(switched, kReadyPolls, report.wait_loops);
  return report;
}

}  // namespace ldm::board
