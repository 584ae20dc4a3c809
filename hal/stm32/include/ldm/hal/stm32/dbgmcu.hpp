// Debug support's freeze bits (RM0008: DBGMCU_CR; RM0033 and RM0090: DBGMCU_APB1_FZ and
// DBGMCU_APB2_FZ): a bit set stops that peripheral's counter while the core is halted by a
// debugger. These registers are reset by power-on only, not by a system reset, and a debugger may
// set bits of its own (to freeze the watchdogs, say): set bits, never clear them.
//
// What a frozen timer does to its outputs depends on its kind. An advanced timer (TIM1, TIM8)
// disables its outputs while frozen, as if MOE were cleared: with OSSI set they are driven to
// their idle level (PwmTimer sets it low). A general-purpose timer (TIM2-5) only stops counting:
// its outputs hold whatever level they had at the halt, high if the halt came while the pulse
// was on (a coil at 100 % duty, past the duty limit, for as long as the halt lasts).
#pragma once

#include <cstdint>

#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32 {

namespace f1 {
inline constexpr std::uintptr_t DBGMCU_CR_ADDR = 0xE004'2004;
inline constexpr std::uint32_t DBG_IWDG_STOP = 1u << 8;
inline constexpr std::uint32_t DBG_WWDG_STOP = 1u << 9;
inline constexpr std::uint32_t DBG_TIM1_STOP = 1u << 10;
inline constexpr std::uint32_t DBG_TIM2_STOP = 1u << 11;
inline constexpr std::uint32_t DBG_TIM3_STOP = 1u << 12;
inline constexpr std::uint32_t DBG_TIM4_STOP = 1u << 13;
inline void freeze_on_debug_halt(std::uint32_t bits) noexcept {
  Reg& cr = block_at<Reg>(DBGMCU_CR_ADDR);
  cr = cr | bits;
}
}  // namespace f1

namespace f2f4 {
inline constexpr std::uintptr_t DBGMCU_APB1_FZ_ADDR = 0xE004'2008;
inline constexpr std::uintptr_t DBGMCU_APB2_FZ_ADDR = 0xE004'200C;
inline constexpr std::uint32_t DBG_TIM2_STOP = 1u << 0;  // APB1_FZ
inline constexpr std::uint32_t DBG_TIM3_STOP = 1u << 1;
inline constexpr std::uint32_t DBG_TIM4_STOP = 1u << 2;
inline constexpr std::uint32_t DBG_TIM5_STOP = 1u << 3;
inline constexpr std::uint32_t DBG_IWDG_STOP = 1u << 12;
inline constexpr std::uint32_t DBG_TIM1_STOP = 1u << 0;  // APB2_FZ
inline constexpr std::uint32_t DBG_TIM8_STOP = 1u << 1;
inline void freeze_on_debug_halt(std::uint32_t apb1_bits, std::uint32_t apb2_bits) noexcept {
  Reg& apb1 = block_at<Reg>(DBGMCU_APB1_FZ_ADDR);
  Reg& apb2 = block_at<Reg>(DBGMCU_APB2_FZ_ADDR);
  apb1 = apb1 | apb1_bits;
  apb2 = apb2 | apb2_bits;
}
}  // namespace f2f4

}  // namespace ldm::hal::stm32
