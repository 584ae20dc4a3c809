// The STM32F2/F4 clock bring-up shared by the Netduino boards: HSE -> PLL -> SYSCLK with the
// flash wait states and bus prescalers set first. Every ready flag is polled a bounded number
// of times and reported: QEMU's RCC reads 0, so there the core stays on its modelled clock.
// It returns the ClockReport of the board being built (its board.hpp is on the include path).
#pragma once

#include <cstdint>

#include "board.hpp"
#include "bounded_wait.hpp"
#include "ldm/hal/stm32/rcc_f2f4.hpp"

namespace ldm::board {

struct F2F4Pll {
  std::uint32_t m, n, p, q;  // VCO in = HSE / m, VCO = in * n, SYSCLK = VCO / p, USB = VCO / q
};

// About 100 ms at HSI's 16 MHz for the crystal; the PLL locks in ~100 us.
inline constexpr std::uint32_t kClockReadyPolls = 100'000;

// APB1 = HCLK / 4 and APB2 = HCLK / 2 (their maxima on both families at full speed).
inline ClockReport init_clocks_f2f4(const F2F4Pll& pll, std::uint32_t flash_wait_states) noexcept {
  namespace f2f4 = hal::stm32::f2f4;
  f2f4::RccRegisters& rcc = f2f4::rcc();
  ClockReport report{false, false, 0};

  rcc.CR = rcc.CR | f2f4::CR_HSEON;
  const auto hse_up = [&] { return (rcc.CR & f2f4::CR_HSERDY) != 0; };
  report.hse_ready = bounded_wait(hse_up, kClockReadyPolls, report.wait_loops);
  if (!report.hse_ready) {
    rcc.CR = rcc.CR & ~f2f4::CR_HSEON;  // no crystal: stay on HSI
    return report;
  }

  rcc.PLLCFGR = f2f4::PLLCFGR_PLLSRC_HSE | f2f4::pllcfgr(pll.m, pll.n, pll.p, pll.q);
  rcc.CR = rcc.CR | f2f4::CR_PLLON;
  const auto pll_up = [&] { return (rcc.CR & f2f4::CR_PLLRDY) != 0; };
  report.pll_ready = bounded_wait(pll_up, kClockReadyPolls, report.wait_loops);
  if (!report.pll_ready) return report;

  // Wait states before the clock goes up; bus prescalers before the switch so APB1 and APB2
  // never run above their maxima.
  f2f4::FlashRegisters& flash = f2f4::flash();
  flash.ACR = f2f4::acr_latency(flash_wait_states) | f2f4::ACR_PRFTEN | f2f4::ACR_ICEN | f2f4::ACR_DCEN;
  rcc.CFGR = (rcc.CFGR & ~(f2f4::CFGR_PPRE1_MASK | f2f4::CFGR_PPRE2_MASK)) | f2f4::CFGR_HPRE_DIV1 |
             f2f4::CFGR_PPRE1_DIV4 | f2f4::CFGR_PPRE2_DIV2;
  rcc.CFGR = (rcc.CFGR & ~f2f4::CFGR_SW_MASK) | f2f4::CFGR_SW_PLL;
  const auto switched = [&] { return (rcc.CFGR & f2f4::CFGR_SWS_MASK) == f2f4::CFGR_SWS_PLL; };
  bounded_wait(switched, kClockReadyPolls, report.wait_loops);
  return report;
}

}  // namespace ldm::board
