// Shared startup pieces every board's startup.cpp uses: the vector table layout and builder,
// the handlers in boards/common, and the per-board hook that forces the bridge off on a fault.
#pragma once

#include <cstddef>
#include <cstdint>

extern "C" {
[[noreturn]] void Reset_Handler() noexcept;
[[noreturn]] void Default_Handler() noexcept;
void SysTick_Handler() noexcept;
// Called by Default_Handler with the exception number (IPSR) after the bridge is off. Weak and
// empty here; test images override it to report the fault and exit.
void ldm_fault_hook(std::uint32_t exception_number) noexcept;
extern std::uint32_t _estack[];  // top of RAM, from the linker script
}

namespace ldm::board {

// Drives the bridge's outputs off straight through the registers (no object state), so fault
// handlers can call it whatever state the program is in. Defined by each board.
void force_bridge_off() noexcept;

namespace startup {

using Handler = void (*)() noexcept;

// ARMv7-M vector table: initial stack pointer, 15 system exceptions, then the device's IRQs.
template <std::size_t IrqCount>
struct VectorTable {
  const void* initial_sp;
  Handler system[15];
  Handler irq[IrqCount];
};

// Every entry Default_Handler except Reset and SysTick (the scheduler tick).
template <std::size_t IrqCount>
constexpr VectorTable<IrqCount> make_vector_table() {
  VectorTable<IrqCount> t{};
  t.initial_sp = _estack;
  for (Handler& h : t.system) h = Default_Handler;
  t.system[0] = Reset_Handler;                                      // exception 1
  t.system[6] = t.system[7] = t.system[8] = t.system[9] = nullptr;  // reserved, 7-10
  t.system[12] = nullptr;                                           // reserved, 13
  t.system[14] = SysTick_Handler;                                   // exception 15
  for (Handler& h : t.irq) h = Default_Handler;
  return t;
}

}  // namespace startup
}  // namespace ldm::board
