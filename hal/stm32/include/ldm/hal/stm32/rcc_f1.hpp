// STM32F1 reset and clock control and flash access control (RM0008 sections 7 and 3.3.3):
// the registers and fields clock setup and peripheral clock gating need.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32::f1 {

struct RccRegisters {
  Reg CR;        // 0x00
  Reg CFGR;      // 0x04
  Reg CIR;       // 0x08
  Reg APB2RSTR;  // 0x0C
  Reg APB1RSTR;  // 0x10
  Reg AHBENR;    // 0x14
  Reg APB2ENR;   // 0x18
  Reg APB1ENR;   // 0x1C
  Reg BDCR;      // 0x20
  Reg CSR;       // 0x24
};
static_assert(offsetof(RccRegisters, APB1ENR) == 0x1C);
static_assert(offsetof(RccRegisters, CSR) == 0x24);

inline constexpr std::uintptr_t RCC_BASE = 0x4002'1000;
inline RccRegisters& rcc() noexcept { return block_at<RccRegisters>(RCC_BASE); }

inline constexpr std::uint32_t CR_HSION = 1u << 0;
inline constexpr std::uint32_t CR_HSIRDY = 1u << 1;
inline constexpr std::uint32_t CR_HSEON = 1u << 16;
inline constexpr std::uint32_t CR_HSERDY = 1u << 17;
inline constexpr std::uint32_t CR_HSEBYP = 1u << 18;
inline constexpr std::uint32_t CR_PLLON = 1u << 24;
inline constexpr std::uint32_t CR_PLLRDY = 1u << 25;

inline constexpr std::uint32_t CFGR_SW_MASK = 0b11u << 0;
inline constexpr std::uint32_t CFGR_SW_PLL = 0b10u << 0;
inline constexpr std::uint32_t CFGR_SWS_MASK = 0b11u << 2;
inline constexpr std::uint32_t CFGR_SWS_PLL = 0b10u << 2;
inline constexpr std::uint32_t CFGR_HPRE_DIV1 = 0b0000u << 4;
inline constexpr std::uint32_t CFGR_PPRE1_DIV2 = 0b100u << 8;
inline constexpr std::uint32_t CFGR_PPRE2_DIV1 = 0b000u << 11;
inline constexpr std::uint32_t CFGR_ADCPRE_DIV6 = 0b10u << 14;
inline constexpr std::uint32_t CFGR_PLLSRC_HSE = 1u << 16;
inline constexpr std::uint32_t CFGR_PLLXTPRE = 1u << 17;  // HSE / 2 into the PLL
inline constexpr std::uint32_t CFGR_PLLMUL_MASK = 0xFu << 18;
constexpr std::uint32_t cfgr_pllmul(std::uint32_t times) { return (times - 2) << 18; }  // x2 .. x16
inline constexpr std::uint32_t CFGR_USBPRE = 1u << 22;  // 0: USB = PLL / 1.5 (48 MHz at 72)

inline constexpr std::uint32_t APB2ENR_AFIOEN = 1u << 0;
inline constexpr std::uint32_t APB2ENR_IOPAEN = 1u << 2;
inline constexpr std::uint32_t APB2ENR_IOPBEN = 1u << 3;
inline constexpr std::uint32_t APB2ENR_IOPCEN = 1u << 4;
inline constexpr std::uint32_t APB2ENR_TIM1EN = 1u << 11;
inline constexpr std::uint32_t APB1ENR_TIM2EN = 1u << 0;
inline constexpr std::uint32_t APB1ENR_TIM3EN = 1u << 1;
inline constexpr std::uint32_t APB1ENR_TIM4EN = 1u << 2;

// CSR: the reset flags (what caused the last reset) stay set until RMVF clears them.
inline constexpr std::uint32_t CSR_RMVF = 1u << 24;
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
  Reg AR;
};
inline constexpr std::uintptr_t FLASH_BASE = 0x4002'2000;  // the flash interface registers
inline FlashRegisters& flash() noexcept { return block_at<FlashRegisters>(FLASH_BASE); }

inline constexpr std::uint32_t ACR_LATENCY_MASK = 0b111u;
inline constexpr std::uint32_t ACR_LATENCY_2WS = 0b010u;  // 48 < SYSCLK <= 72 MHz
inline constexpr std::uint32_t ACR_PRFTBE = 1u << 4;

}  // namespace ldm::hal::stm32::f1
