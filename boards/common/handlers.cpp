// Exception handlers shared by every board: every unexpected exception forces the bridge off and
// parks the core; SysTick is the scheduler tick.
#include <cstdint>

#include "ldm/hal/cortexm/irq.hpp"
#include "ldm/hal/stm32/systick_tick.hpp"
#include "startup.hpp"

extern "C" __attribute__((weak)) void ldm_fault_hook(std::uint32_t) noexcept {}

extern "C" [[noreturn]] void Default_Handler() noexcept {
  ldm::hal::cortexm::irq_disable();
  ldm::board::force_bridge_off();
  std::uint32_t ipsr;
  asm volatile("mrs %0, ipsr" : "=r"(ipsr));
  ldm_fault_hook(ipsr & 0x1FFu);
  // Parked with the bridge off: the watchdog (if started) resets the MCU.
  for (;;) {
  }
}

extern "C" void SysTick_Handler() noexcept { ldm::hal::stm32::SysTickSource::isr(); }
