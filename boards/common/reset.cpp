// Reset_Handler, shared by every board: FPU on (when built for one), the bridge pins driven low,
// .data copied from flash, .bss zeroed (.noinit left alone), static constructors run, then main.
#include <cstdint>

#include "ldm/hal/stm32/scs.hpp"
#include "startup.hpp"

extern "C" {
extern std::uint32_t _sidata[], _sdata[], _edata[], _sbss[], _ebss[];
extern void (*__preinit_array_start[])();
extern void (*__preinit_array_end[])();
extern void (*__init_array_start[])();
extern void (*__init_array_end[])();
// The application's main, called through its symbol: ISO C++ does not let a program call main.
int ldm_application_main() asm("main");
}

extern "C" [[noreturn]] void Reset_Handler() noexcept {
#if defined(__ARM_FP)
  // Built for hardware floating point: the compiler may use FPU registers anywhere, so the FPU
  // must be on before the first C++ statement that could.
  namespace scs = ldm::hal::stm32::scs;
  scs::cpacr() = scs::cpacr() | scs::CPACR_CP10_CP11_FULL;
  asm volatile("dsb\n\tisb" ::: "memory");
#endif
  // Before anything slow (the clock bring-up takes milliseconds, ~100 ms without a crystal):
  // from here on the driver sees its enable and inputs low, not floating pins.
  ldm::board::drive_bridge_pins_low();
  for (std::uint32_t *src = _sidata, *dst = _sdata; dst < _edata;) *dst++ = *src++;
  for (std::uint32_t* dst = _sbss; dst < _ebss;) *dst++ = 0;
  for (auto* f = __preinit_array_start; f < __preinit_array_end; ++f) (*f)();
  for (auto* f = __init_array_start; f < __init_array_end; ++f) (*f)();
  ldm_application_main();
  for (;;) {
  }
}

// The firmware never returns from main, so destructors of static objects never run: registering
// them is a no-op (and keeps newlib's atexit machinery out of the image).
extern "C" {
void* __dso_handle = nullptr;
int __aeabi_atexit(void*, void (*)(void*), void*) noexcept { return 0; }
}
