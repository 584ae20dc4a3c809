// STM32 timer registers (TIM1 advanced, TIM2-5 general purpose): one layout on F1, F2 and F4
// (RM0008 sections 14-15, RM0033 sections 13-14, RM0090 sections 17-18). Base addresses included.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32::tim {

struct Registers {
  Reg CR1;    // 0x00
  Reg CR2;    // 0x04
  Reg SMCR;   // 0x08
  Reg DIER;   // 0x0C
  Reg SR;     // 0x10
  Reg EGR;    // 0x14
  Reg CCMR1;  // 0x18
  Reg CCMR2;  // 0x1C
  Reg CCER;   // 0x20
  Reg CNT;    // 0x24
  Reg PSC;    // 0x28
  Reg ARR;    // 0x2C
  Reg RCR;    // 0x30, advanced timers only
  Reg CCR1;   // 0x34
  Reg CCR2;   // 0x38
  Reg CCR3;   // 0x3C
  Reg CCR4;   // 0x40
  Reg BDTR;   // 0x44, advanced timers only
  Reg DCR;    // 0x48
  Reg DMAR;   // 0x4C
};
static_assert(offsetof(Registers, CCMR1) == 0x18);
static_assert(offsetof(Registers, CNT) == 0x24);
static_assert(offsetof(Registers, CCR1) == 0x34);
static_assert(offsetof(Registers, BDTR) == 0x44);

// APB1 timers sit at the same addresses on F1, F2 and F4; TIM1 does not.
inline constexpr std::uintptr_t TIM2_BASE = 0x4000'0000;
inline constexpr std::uintptr_t TIM3_BASE = 0x4000'0400;
inline constexpr std::uintptr_t TIM4_BASE = 0x4000'0800;
inline constexpr std::uintptr_t TIM5_BASE = 0x4000'0C00;
inline constexpr std::uintptr_t F1_TIM1_BASE = 0x4001'2C00;    // RM0008
inline constexpr std::uintptr_t F2F4_TIM1_BASE = 0x4001'0000;  // RM0033, RM0090

inline constexpr std::uint32_t CR1_CEN = 1u << 0;
inline constexpr std::uint32_t CR1_URS = 1u << 2;
inline constexpr std::uint32_t CR1_ARPE = 1u << 7;
inline constexpr std::uint32_t DIER_UIE = 1u << 0;
inline constexpr std::uint32_t SR_UIF = 1u << 0;
// Update generation: reloads PSC, ARR and every preloaded CCR now and restarts the counter at 0.
inline constexpr std::uint32_t EGR_UG = 1u << 0;

// CCMR1/CCMR2 hold two channels each, 8 bits per channel (output compare mode).
inline constexpr std::uint32_t CCMR_OCxPE = 1u << 3;          // preload: CCR changes at update
inline constexpr std::uint32_t CCMR_OCxM_PWM1 = 0b110u << 4;  // active while CNT < CCR
inline constexpr std::uint32_t CCMR_OCxM_MASK = 0b111u << 4;
inline constexpr std::uint32_t CCMR_CCxS_MASK = 0b11u << 0;  // 00: channel is an output

// CCER: 4 bits per channel.
inline constexpr std::uint32_t CCER_CCxE = 1u << 0;
inline constexpr std::uint32_t CCER_CCxP = 1u << 1;

// Advanced timers. MOE: main output enable; while it is 0 (written 0, or a debug halt freezing
// the counter with DBG_TIMx_STOP set) the outputs are off at once: with OSSI set the timer keeps
// driving them at their idle level (CR2 OISx, bits 8, 10, 12, 14), with OSSI clear it releases
// them to the GPIO controller (no defined level on an alternate-function pin; RM0008 section
// 14, debug mode and the output control table; RM0033 and RM0090 alike).
inline constexpr std::uint32_t BDTR_OSSI = 1u << 10;
inline constexpr std::uint32_t BDTR_OSSR = 1u << 11;
inline constexpr std::uint32_t BDTR_MOE = 1u << 15;

// Channel 1..4 helpers: the CCMR register half, the CCER nibble and the CCR word of a channel.
constexpr unsigned ccmr_shift(unsigned channel) { return ((channel - 1) % 2) * 8; }
constexpr unsigned ccer_shift(unsigned channel) { return (channel - 1) * 4; }
inline Reg& ccmr(Registers& t, unsigned channel) noexcept { return channel <= 2 ? t.CCMR1 : t.CCMR2; }
inline Reg& ccr(Registers& t, unsigned channel) noexcept {
  switch (channel) {
    case 1: return t.CCR1;
    case 2: return t.CCR2;
    case 3: return t.CCR3;
    default: return t.CCR4;
  }
}

inline Registers& at(std::uintptr_t base) noexcept { return block_at<Registers>(base); }

}  // namespace ldm::hal::stm32::tim
