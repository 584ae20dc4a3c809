// Independent watchdog (RM0008 section 19, RM0033 section 16, RM0090 section 21; the same block
// at the same address on F1, F2 and F4), clocked by the LSI oscillator. Satisfies Watchdog.
#pragma once

#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/mmio.hpp"

namespace ldm::hal::stm32 {

struct IwdgRegisters {
  Reg KR;   // 0x00
  Reg PR;   // 0x04
  Reg RLR;  // 0x08
  Reg SR;   // 0x0C
};

inline constexpr std::uintptr_t IWDG_BASE = 0x4000'3000;

inline constexpr std::uint32_t KR_KEY_START = 0xCCCC;
inline constexpr std::uint32_t KR_KEY_UNLOCK = 0x5555;  // unlocks PR and RLR
inline constexpr std::uint32_t KR_KEY_RELOAD = 0xAAAA;
inline constexpr std::uint32_t IWDG_SR_PVU = 1u << 0;
inline constexpr std::uint32_t IWDG_SR_RVU = 1u << 1;

// Resets the MCU unless fed within `TimeoutMs` (at the nominal LSI frequency `LsiHz`; the LSI
// is an RC oscillator, so the real timeout varies with it: RM0008 gives 30..60 kHz around 40).
template <std::uint32_t LsiHz, std::uint32_t TimeoutMs>
class Iwdg {
 public:
  // The smallest prescaler (4 << PR) whose 12-bit reload reaches the timeout: finest resolution.
  static constexpr std::uint32_t kPrescalerCode = [] {
    std::uint32_t pr = 0;
    while (pr < 6 && std::uint64_t{LsiHz} * TimeoutMs / (1000u * (4u << pr)) > 0x1000) ++pr;
    return pr;
  }();
  static constexpr std::uint32_t kReload =
      static_cast<std::uint32_t>(std::uint64_t{LsiHz} * TimeoutMs / (1000u * (4u << kPrescalerCode)) - 1);
  static_assert(kReload >= 1 && kReload <= 0xFFF, "timeout outside what the IWDG can count");
  // Bounded wait on the PR/RLR update flags (a few LSI periods on hardware; QEMU reads 0).
  static constexpr std::uint32_t kUpdateWaitLoops = 100'000;

  // Starts the watchdog (it cannot be stopped again) with the timeout above, then feeds it.
  void start() noexcept {
    IwdgRegisters& w = regs();
    w.KR = KR_KEY_START;  // also starts the LSI
    w.KR = KR_KEY_UNLOCK;
    w.PR = kPrescalerCode;
    w.RLR = kReload;
    for (std::uint32_t i = 0; i < kUpdateWaitLoops && (w.SR & (IWDG_SR_PVU | IWDG_SR_RVU)) != 0; ++i) {
    }
    w.KR = KR_KEY_RELOAD;
  }
  // Reloads the counter. Any context; one store.
  void feed() noexcept { regs().KR = KR_KEY_RELOAD; }

  static IwdgRegisters& regs() noexcept { return block_at<IwdgRegisters>(IWDG_BASE); }
};

static_assert(Watchdog<Iwdg<40'000, 100>>);

}  // namespace ldm::hal::stm32
