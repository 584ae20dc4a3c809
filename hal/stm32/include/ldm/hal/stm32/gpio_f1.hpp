// STM32F1 GPIO (RM0008 section 9): CRL/CRH hold a 4-bit CNF/MODE field per pin.
// Pin<Port, N> configures one pin and writes it atomically through BSRR.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32::f1 {

struct GpioRegisters {
  Reg CRL;   // 0x00, pins 0-7
  Reg CRH;   // 0x04, pins 8-15
  Reg IDR;   // 0x08
  Reg ODR;   // 0x0C
  Reg BSRR;  // 0x10
  Reg BRR;   // 0x14
  Reg LCKR;  // 0x18
};
static_assert(offsetof(GpioRegisters, BSRR) == 0x10);

inline constexpr std::uintptr_t GPIOA_BASE = 0x4001'0800;
inline constexpr std::uintptr_t GPIOB_BASE = 0x4001'0C00;
inline constexpr std::uintptr_t GPIOC_BASE = 0x4001'1000;

// The CNF[1:0] MODE[1:0] nibble of one pin.
inline constexpr std::uint32_t MODE_INPUT = 0b00;
inline constexpr std::uint32_t MODE_OUTPUT_10MHZ = 0b01;
inline constexpr std::uint32_t MODE_OUTPUT_2MHZ = 0b10;
inline constexpr std::uint32_t MODE_OUTPUT_50MHZ = 0b11;
inline constexpr std::uint32_t CNF_OUTPUT_PUSH_PULL = 0b00u << 2;
inline constexpr std::uint32_t CNF_AF_PUSH_PULL = 0b10u << 2;
inline constexpr std::uint32_t CNF_INPUT_FLOATING = 0b01u << 2;

template <std::uintptr_t Port, unsigned N>
struct Pin {
  static_assert(N < 16);
  static constexpr std::uintptr_t kPort = Port;
  static constexpr unsigned kNumber = N;

  static GpioRegisters& regs() noexcept { return block_at<GpioRegisters>(Port); }

  // BSRR sets or resets one pin in a single store: safe from any interrupt.
  static void write(bool high) noexcept { regs().BSRR = high ? (1u << N) : (1u << (N + 16)); }

  static void configure(std::uint32_t cnf_mode) noexcept {
    Reg& cr = N < 8 ? regs().CRL : regs().CRH;
    const unsigned shift = (N % 8) * 4;
    cr = (cr & ~(0xFu << shift)) | (cnf_mode << shift);
  }
  // Push-pull output; 2 MHz is plenty for direction and enable lines and rings less.
  static void configure_output() noexcept { configure(CNF_OUTPUT_PUSH_PULL | MODE_OUTPUT_2MHZ); }
  // Push-pull output driven by the pin's peripheral (a timer channel): fast edges for PWM.
  static void configure_alternate() noexcept { configure(CNF_AF_PUSH_PULL | MODE_OUTPUT_50MHZ); }
};

}  // namespace ldm::hal::stm32::f1
