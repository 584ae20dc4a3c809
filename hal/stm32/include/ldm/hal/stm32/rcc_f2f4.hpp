// STM32F2/F4 reset and clock control and flash interface (RM0033 sections 5 and 2.3,
// RM0090 sections 7 and 3): the registers and fields clock setup and clock gating need.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32::f2f4 {

struct RccRegisters {
  Reg CR;            // 0x00
  Reg PLLCFGR;       // 0x04
  Reg CFGR;          // 0x08
  Reg CIR;           // 0x0C
  Reg AHB1RSTR;      // 0x10
  Reg AHB2RSTR;      // 0x14
  Reg AHB3RSTR;      // 0x18
  Reg reserved0;     // 0x1C
  Reg APB1RSTR;      // 0x20
  Reg APB2RSTR;      // 0x24
  Reg reserved1[2];  // 0x28
  Reg AHB1ENR;       // 0x30
  Reg AHB2ENR;       // 0x34
  Reg AHB3ENR;       // 0x38
  Reg reserved2;     // 0x3C
  Reg APB1ENR;       // 0x40
  Reg APB2ENR;       // 0x44
  Reg reserved3[2];  // 0x48
  Reg AHB1LPENR;     // 0x50
  Reg AHB2LPENR;     // 0x54
  Reg AHB3LPENR;     // 0x58
  Reg reserved4;     // 0x5C
  Reg APB1LPENR;     // 0x60
  Reg APB2LPENR;     // 0x64
  Reg reserved5[2];  // 0x68
  Reg BDCR;          // 0x70
  Reg CSR;           // 0x74
};
static_assert(offsetof(RccRegisters, AHB1ENR) == 0x30);
static_assert(offsetof(RccRegisters, APB1ENR) == 0x40);
static_assert(offsetof(RccRegisters, CSR) == 0x74);

inline constexpr std::uintptr_t RCC_BASE = 0x4002'3800;
inline RccRegisters& rcc() noexcept { return block_at<RccRegisters>(RCC_BASE); }

inline constexpr std::uint32_t CR_HSION = 1u << 0;
inline constexpr std::uint32_t CR_HSIRDY = 1u << 1;
inline constexpr std::uint32_t CR_HSEON = 1u << 16;
inline constexpr std::uint32_t CR_HSERDY = 1u << 17;
inline constexpr std::uint32_t CR_HSEBYP = 1u << 18;
inline constexpr std::uint32_t CR_PLLON = 1u << 24;
inline constexpr std::uint32_t CR_PLLRDY = 1u << 25;

// PLL output = source / PLLM * PLLN / PLLP; USB/SDIO clock = source / PLLM * PLLN / PLLQ.
inline constexpr std::uint32_t PLLCFGR_PLLSRC_HSE = 1u << 22;
constexpr std::uint32_t pllcfgr(std::uint32_t m, std::uint32_t n, std::uint32_t p, std::uint32_t q) {
  return (m << 0) | (n << 6) | (((p / 2) - 1) << 16) | (q << 24);
}

inline constexpr std::uint32_t CFGR_SW_MASK = 0b11u << 0;
inline constexpr std::uint32_t CFGR_SW_PLL = 0b10u << 0;
inline constexpr std::uint32_t CFGR_SWS_MASK = 0b11u << 2;
inline constexpr std::uint32_t CFGR_SWS_PLL = 0b10u << 2;
inline constexpr std::uint32_t CFGR_HPRE_DIV1 = 0b0000u << 4;
inline constexpr std::uint32_t CFGR_PPRE1_MASK = 0b111u << 10;
inline constexpr std::uint32_t CFGR_PPRE1_DIV4 = 0b101u << 10;
inline constexpr std::uint32_t CFGR_PPRE2_MASK = 0b111u << 13;
inline constexpr std::uint32_t CFGR_PPRE2_DIV2 = 0b100u << 13;

constexpr std::uint32_t ahb1enr_gpioen(unsigned port) { return 1u << port; }  // port 0 is A
inline constexpr std::uint32_t APB1ENR_TIM2EN = 1u << 0;
inline constexpr std::uint32_t APB1ENR_TIM3EN = 1u << 1;
inline constexpr std::uint32_t APB1ENR_TIM4EN = 1u << 2;
inline constexpr std::uint32_t APB1ENR_TIM5EN = 1u << 3;

// CSR: the reset flags (what caused the last reset) stay set until RMVF clears them. As on F1,
// plus BORRSTF.
inline constexpr std::uint32_t CSR_RMVF = 1u << 24;
inline constexpr std::uint32_t CSR_BORRSTF = 1u << 25;   // brown-out (also set by power-on)
inline constexpr std::uint32_t CSR_PINRSTF = 1u << 26;   // NRST pin (every reset drives it)
inline constexpr std::uint32_t CSR_PORRSTF = 1u << 27;   // power-on / power-down
inline constexpr std::uint32_t CSR_SFTRSTF = 1u << 28;   // SYSRESETREQ (firmware or debugger)
inline constexpr std::uint32_t CSR_IWDGRSTF = 1u << 29;  // independent watchdog
inline constexpr std::uint32_t CSR_WWDGRSTF = 1u << 30;  // window watchdog
inline constexpr std::uint32_t CSR_LPWRRSTF = 1u << 31;  // low-power management

struct FlashRegisters {
  Reg ACR;  // 0x00
  Reg KEYR;
  Reg OPTKEYR;
  Reg SR;
  Reg CR;
  Reg OPTCR;
};
inline constexpr std::uintptr_t FLASH_BASE = 0x4002'3C00;  // the flash interface registers
inline FlashRegisters& flash() noexcept { return block_at<FlashRegisters>(FLASH_BASE); }

inline constexpr std::uint32_t ACR_LATENCY_MASK = 0b111u;
constexpr std::uint32_t acr_latency(std::uint32_t wait_states) { return wait_states & ACR_LATENCY_MASK; }
inline constexpr std::uint32_t ACR_PRFTEN = 1u << 8;
inline constexpr std::uint32_t ACR_ICEN = 1u << 9;
inline constexpr std::uint32_t ACR_DCEN = 1u << 10;

}  // namespace ldm::hal::stm32::f2f4
