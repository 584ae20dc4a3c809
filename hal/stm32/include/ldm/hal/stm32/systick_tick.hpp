// The scheduler tick from the SysTick interrupt (modelled by QEMU on every Cortex-M machine):
// calls one handler at a fixed rate and counts the ticks. Satisfies ldm::hal::TickSource.
#pragma once

#include <atomic>
#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/scs.hpp"
#include "ldm/units.hpp"

namespace ldm::hal::stm32 {

class SysTickSource {
 public:
  using Handler = void (*)() noexcept;

  // Interrupts every CoreHz / TickHz processor clocks and calls `handler` from the interrupt.
  // The board's SysTick_Handler must call isr().
  template <std::uint32_t CoreHz, std::uint32_t TickHz>
  static void start(Handler handler) noexcept {
    constexpr std::uint32_t reload = CoreHz / TickHz;
    static_assert(CoreHz % TickHz == 0, "tick period must be a whole number of core clocks");
    static_assert(reload >= 2 && reload - 1 <= scs::SYST_RVR_MAX);
    scs::SysTickRegisters& s = scs::systick();
    s.CSR = 0;
    handler_.store(handler, std::memory_order_relaxed);
    s.RVR = reload - 1;
    s.CVR = 0;
    s.CSR = scs::SYST_CSR_CLKSOURCE | scs::SYST_CSR_TICKINT | scs::SYST_CSR_ENABLE;
  }
  static void stop() noexcept { scs::systick().CSR = 0; }
  // Sets the handler without starting the counter (a test pends the exception itself).
  static void set_handler(Handler handler) noexcept { handler_.store(handler, std::memory_order_relaxed); }

  // Body of SysTick_Handler. Only the interrupt writes the count, so load + store is enough.
  static void isr() noexcept {
    count_.store(count_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    if (const Handler h = handler_.load(std::memory_order_relaxed)) h();
  }

  // Ticks taken since start (wraps at 2^32).
  TickStamp now() const noexcept { return TickStamp{count_.load(std::memory_order_relaxed)}; }

 private:
  static inline std::atomic<Handler> handler_{nullptr};
  static inline std::atomic<std::uint32_t> count_{0};
};

static_assert(TickSource<SysTickSource>);

}  // namespace ldm::hal::stm32
