// Blue Pill clock tree: 8 MHz HSE -> PLL x9 -> SYSCLK 72 MHz; AHB 72, APB1 36 (its maximum),
// APB2 72 MHz. Every ready flag is polled a bounded number of times and reported.
#include "../common/bounded_wait.hpp"
#include "board.hpp"
#include "ldm/hal/stm32/rcc_f1.hpp"

namespace ldm::board {

namespace {
namespace f1 = hal::stm32::f1;
// About 100 ms at HSI's 8 MHz for the crystal (ST's own HSE timeout); the PLL locks in ~200 us.
constexpr std::uint32_t kReadyPolls = 100'000;
}  // namespace

ClockReport init_clocks() noexcept {
  f1::RccRegisters& rcc = f1::rcc();
  ClockReport report{false, false, 0};

  rcc.CR = rcc.CR | f1::CR_HSEON;
  const auto hse_up = [&] { return (rcc.CR & f1::CR_HSERDY) != 0; };
  report.hse_ready = bounded_wait(hse_up, kReadyPolls, report.wait_loops);
  if (!report.hse_ready) {
    rcc.CR = rcc.CR & ~f1::CR_HSEON;  // no crystal: stay on HSI
    return report;
  }

  // Wait states before the clock goes up; prescalers before the switch so APB1 never exceeds 36.
  f1::FlashRegisters& flash = f1::flash();
  flash.ACR = (flash.ACR & ~f1::ACR_LATENCY_MASK) | f1::ACR_LATENCY_2WS | f1::ACR_PRFTBE;
  rcc.CFGR = f1::CFGR_HPRE_DIV1 | f1::CFGR_PPRE1_DIV2 | f1::CFGR_PPRE2_DIV1 | f1::CFGR_ADCPRE_DIV6 |
             f1::CFGR_PLLSRC_HSE | f1::cfgr_pllmul(9);
  rcc.CR = rcc.CR | f1::CR_PLLON;
  const auto pll_up = [&] { return (rcc.CR & f1::CR_PLLRDY) != 0; };
  report.pll_ready = bounded_wait(pll_up, kReadyPolls, report.wait_loops);
  if (!report.pll_ready) return report;

  rcc.CFGR = (rcc.CFGR & ~f1::CFGR_SW_MASK) | f1::CFGR_SW_PLL;
  const auto switched = [&] { return (rcc.CFGR & f1::CFGR_SWS_MASK) == f1::CFGR_SWS_PLL; };
  bounded_wait(switched, kReadyPolls, report.wait_loops);
  return report;
}

}  // namespace ldm::board
