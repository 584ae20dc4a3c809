// STM32F2/F4 GPIO (RM0033 section 6, RM0090 section 8): MODER-style ports with an alternate
// function number per pin. Pin<Port, N> configures one pin and writes it atomically via BSRR.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32::f2f4 {

struct GpioRegisters {
  Reg MODER;    // 0x00
  Reg OTYPER;   // 0x04
  Reg OSPEEDR;  // 0x08
  Reg PUPDR;    // 0x0C
  Reg IDR;      // 0x10
  Reg ODR;      // 0x14
  Reg BSRR;     // 0x18
  Reg LCKR;     // 0x1C
  Reg AFR[2];   // 0x20 AFRL (pins 0-7), 0x24 AFRH (pins 8-15)
};
static_assert(offsetof(GpioRegisters, BSRR) == 0x18);
static_assert(offsetof(GpioRegisters, AFR) == 0x20);

// Ports A..I are 0x400 apart; `port` 0 is A. RCC AHB1ENR bit `port` gates the clock.
constexpr std::uintptr_t gpio_base(unsigned port) { return 0x4002'0000 + 0x400 * std::uintptr_t{port}; }
inline constexpr std::uintptr_t GPIOA_BASE = gpio_base(0);
inline constexpr std::uintptr_t GPIOB_BASE = gpio_base(1);
inline constexpr std::uintptr_t GPIOC_BASE = gpio_base(2);

inline constexpr std::uint32_t MODER_OUTPUT = 0b01;
inline constexpr std::uint32_t MODER_ALTERNATE = 0b10;
inline constexpr std::uint32_t OSPEEDR_LOW = 0b00;
inline constexpr std::uint32_t OSPEEDR_HIGH = 0b10;
inline constexpr unsigned AF1_TIM1_TIM2 = 1;
inline constexpr unsigned AF2_TIM3_TIM4_TIM5 = 2;

template <std::uintptr_t Port, unsigned N>
struct Pin {
  static_assert(N < 16);
  static constexpr std::uintptr_t kPort = Port;
  static constexpr unsigned kNumber = N;

  static GpioRegisters& regs() noexcept { return block_at<GpioRegisters>(Port); }

  // BSRR sets or resets one pin in a single store: safe from any interrupt.
  static void write(bool high) noexcept { regs().BSRR = high ? (1u << N) : (1u << (N + 16)); }

  // Push-pull output at low speed (direction and enable lines).
  static void configure_output() noexcept {
    GpioRegisters& g = regs();
    g.OTYPER = g.OTYPER & ~(1u << N);
    set2(g.OSPEEDR, OSPEEDR_LOW);
    set2(g.PUPDR, 0);
    set2(g.MODER, MODER_OUTPUT);
  }
  // Push-pull output driven by peripheral `af` (the function number from the datasheet's
  // alternate function table); AFR first so the pin never shows another function.
  static void configure_alternate(unsigned af) noexcept {
    GpioRegisters& g = regs();
    Reg& afr = g.AFR[N / 8];
    const unsigned shift = (N % 8) * 4;
    afr = (afr & ~(0xFu << shift)) | ((af & 0xFu) << shift);
    g.OTYPER = g.OTYPER & ~(1u << N);
    set2(g.OSPEEDR, OSPEEDR_HIGH);
    set2(g.PUPDR, 0);
    set2(g.MODER, MODER_ALTERNATE);
  }

 private:
  static void set2(Reg& r, std::uint32_t v) noexcept { r = (r & ~(0b11u << (2 * N))) | (v << (2 * N)); }
};

}  // namespace ldm::hal::stm32::f2f4
