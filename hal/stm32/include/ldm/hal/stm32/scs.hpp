// Cortex-M3/M4 system control space (ARMv7-M Architecture Reference Manual B3.2-B3.4, as in
// PM0056 / PM0214): SysTick, NVIC and SCB registers, and the few helpers the boards use.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32::scs {

struct SysTickRegisters {
  Reg CSR;    // 0xE000E010, SYST_CSR
  Reg RVR;    // SYST_RVR: 24-bit reload
  Reg CVR;    // SYST_CVR: any write clears it
  Reg CALIB;  // SYST_CALIB
};
inline constexpr std::uintptr_t SYST_BASE = 0xE000'E010;
inline SysTickRegisters& systick() noexcept { return block_at<SysTickRegisters>(SYST_BASE); }
inline constexpr std::uint32_t SYST_CSR_ENABLE = 1u << 0;
inline constexpr std::uint32_t SYST_CSR_TICKINT = 1u << 1;
inline constexpr std::uint32_t SYST_CSR_CLKSOURCE = 1u << 2;  // 1: processor clock
inline constexpr std::uint32_t SYST_CSR_COUNTFLAG = 1u << 16;
inline constexpr std::uint32_t SYST_RVR_MAX = 0x00FF'FFFF;

struct NvicRegisters {
  Reg ISER[8];  // 0xE000E100
  Reg reserved0[24];
  Reg ICER[8];  // 0xE000E180
  Reg reserved1[24];
  Reg ISPR[8];  // 0xE000E200
  Reg reserved2[24];
  Reg ICPR[8];  // 0xE000E280
  Reg reserved3[24];
  Reg IABR[8];  // 0xE000E300
  Reg reserved4[56];
  volatile std::uint8_t IPR[240];  // 0xE000E400, one byte per interrupt
};
static_assert(offsetof(NvicRegisters, ICER) == 0x80);
static_assert(offsetof(NvicRegisters, IPR) == 0x300);
inline constexpr std::uintptr_t NVIC_BASE = 0xE000'E100;
inline NvicRegisters& nvic() noexcept { return block_at<NvicRegisters>(NVIC_BASE); }

struct ScbRegisters {
  Reg CPUID;    // 0xE000ED00
  Reg ICSR;     // 0x04
  Reg VTOR;     // 0x08
  Reg AIRCR;    // 0x0C
  Reg SCR;      // 0x10
  Reg CCR;      // 0x14
  Reg SHPR[3];  // 0x18: priorities of system handlers 4..15, one byte each
  Reg SHCSR;    // 0x24
  Reg CFSR;     // 0x28
  Reg HFSR;     // 0x2C
  Reg DFSR;     // 0x30
  Reg MMFAR;    // 0x34
  Reg BFAR;     // 0x38
  Reg AFSR;     // 0x3C
};
static_assert(offsetof(ScbRegisters, CFSR) == 0x28);
inline constexpr std::uintptr_t SCB_BASE = 0xE000'ED00;
inline ScbRegisters& scb() noexcept { return block_at<ScbRegisters>(SCB_BASE); }
inline constexpr std::uint32_t ICSR_PENDSTSET = 1u << 26;  // pends SysTick
inline constexpr std::uint32_t AIRCR_VECTKEY = 0x05FAu << 16;
inline constexpr std::uint32_t AIRCR_SYSRESETREQ = 1u << 2;

// Coprocessor access control (0xE000ED88): CP10/CP11 full access turns the FPU on (M4F).
inline constexpr std::uintptr_t CPACR_ADDR = 0xE000'ED88;
inline Reg& cpacr() noexcept { return block_at<Reg>(CPACR_ADDR); }
inline constexpr std::uint32_t CPACR_CP10_CP11_FULL = 0xFu << 20;

// Interrupt `irq` (device vector number, from 0) on or off in the NVIC.
inline void nvic_enable(unsigned irq) noexcept { nvic().ISER[irq / 32] = 1u << (irq % 32); }
inline void nvic_disable(unsigned irq) noexcept { nvic().ICER[irq / 32] = 1u << (irq % 32); }
// Priority `level` 0 (most urgent) .. 15: STM32 implements the top 4 bits of each byte.
inline void nvic_set_priority(unsigned irq, std::uint8_t level) noexcept {
  nvic().IPR[irq] = static_cast<std::uint8_t>(level << 4);
}
// SysTick's priority lives in SHPR3[31:24] (system handler 15).
inline void systick_set_priority(std::uint8_t level) noexcept {
  ScbRegisters& s = scb();
  s.SHPR[2] = (s.SHPR[2] & 0x00FF'FFFFu) | (std::uint32_t{static_cast<std::uint8_t>(level << 4)} << 24);
}

// Requests a system reset and waits for it.
[[noreturn]] inline void system_reset() noexcept {
  asm volatile("dsb" ::: "memory");
  scb().AIRCR = AIRCR_VECTKEY | AIRCR_SYSRESETREQ;
  asm volatile("dsb" ::: "memory");
  for (;;) {
  }
}

}  // namespace ldm::hal::stm32::scs
