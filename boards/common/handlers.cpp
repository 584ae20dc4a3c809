// Exception handlers shared by every board. Every unexpected exception turns the bridge off at
// once, leaves a record for the next boot in .noinit RAM and resets the MCU: the next boot then
// starts latched in the fault state (Fault::cpu_fault) until a clear command. SysTick is the
// scheduler tick; USART1 the serial line's and CAN1 RX0 the CAN controller's, where an image
// defines them.
#include <cstdint>

#include "fault_record.hpp"
#include "ldm/hal/cortexm/irq.hpp"
#include "ldm/hal/stm32/scs.hpp"
#include "ldm/hal/stm32/systick_tick.hpp"
#include "startup.hpp"

namespace {
// In .noinit: Reset_Handler neither copies nor zeroes it. Volatile: written before a reset and
// read after one, which the compiler cannot see.
__attribute__((section(".noinit"))) volatile ldm::board::FaultRecord g_fault_record;
}  // namespace

namespace ldm::board {

void record_fault(std::uint32_t exception, std::uint32_t cfsr) noexcept {
  const FaultRecord r = make_fault_record(exception, cfsr);
  g_fault_record.exception = r.exception;
  g_fault_record.cfsr = r.cfsr;
  g_fault_record.check = r.check;
  g_fault_record.magic = r.magic;
}

bool take_fault_record(FaultRecord& out) noexcept {
  out.magic = g_fault_record.magic;
  out.exception = g_fault_record.exception;
  out.cfsr = g_fault_record.cfsr;
  out.check = g_fault_record.check;
  g_fault_record.magic = 0;
  return valid(out);
}

}  // namespace ldm::board

extern "C" __attribute__((weak)) void ldm_fault_hook(std::uint32_t) noexcept {}

extern "C" [[noreturn]] void Default_Handler() noexcept {
  namespace scs = ldm::hal::stm32::scs;
  ldm::hal::cortexm::irq_disable();
  ldm::board::force_bridge_off();  // first: the outputs off now, whatever else is broken
  std::uint32_t ipsr;
  asm volatile("mrs %0, ipsr" : "=r"(ipsr));
  const std::uint32_t exception = ipsr & 0x1FFu;
  ldm::board::record_fault(exception, scs::scb().CFSR);
  ldm_fault_hook(exception);
  scs::system_reset();  // the next boot finds the record and starts in the fault state
}

extern "C" void SysTick_Handler() noexcept { ldm::hal::stm32::SysTickSource::isr(); }

// The serial line's and the CAN controller's interrupts, for the images that use them
// (app_main.cpp); in the others an unexpected interrupt like any other (Default_Handler reads
// the exception number from IPSR).
extern "C" __attribute__((weak)) void USART1_IRQHandler() noexcept { Default_Handler(); }
extern "C" __attribute__((weak)) void CAN1_RX0_IRQHandler() noexcept { Default_Handler(); }
