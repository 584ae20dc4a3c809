// A free-running 32-bit timer (TIM2 on F2/F4, where it is 32 bits wide) read as a cycle counter.
// Under QEMU with -icount shift=0 its CNT advances exactly one count per instruction.
#pragma once

#include <cstdint>

#include "ldm/hal/stm32/tim.hpp"

namespace ldm::hal::stm32 {

// On hardware it counts timer clocks (PSC 0); under QEMU, instructions. The board enables the
// timer's clock. Not for F1, whose TIM2 is 16 bits.
template <std::uintptr_t Base = tim::TIM2_BASE>
class CycleCounter {
 public:
  static void start() noexcept {
    tim::Registers& t = tim::at(Base);
    t.CR1 = 0;
    t.DIER = 0;
    t.PSC = 0;
    t.ARR = 0xFFFF'FFFF;
    t.EGR = tim::EGR_UG;
    t.CNT = 0;
    t.CR1 = tim::CR1_CEN;
  }
  static std::uint32_t now() noexcept { return tim::at(Base).CNT; }

  // Counts elapsed over `f()`, with compiler barriers so nothing moves across the reads. The
  // figure includes a fixed overhead (the second read): measure an empty call to know it.
  template <class F>
  static std::uint32_t measure(F&& f) noexcept {
    asm volatile("" ::: "memory");
    const std::uint32_t t0 = now();
    asm volatile("" ::: "memory");
    f();
    asm volatile("" ::: "memory");
    const std::uint32_t t1 = now();
    asm volatile("" ::: "memory");
    return t1 - t0;
  }
};

}  // namespace ldm::hal::stm32
