// Why the MCU last reset, from the RCC reset flags (F1: RCC_CSR at offset 0x24, RM0008; F2/F4:
// RCC_CSR at 0x74, RM0033, RM0090): the family's bits decoded into one struct, so the decision
// built on it is family-independent (and testable on the host).
#pragma once

#include <cstdint>

#include "ldm/hal/stm32/rcc_f1.hpp"
#include "ldm/hal/stm32/rcc_f2f4.hpp"

namespace ldm::hal::stm32 {

struct ResetFlags {
  bool power_on = false;   // PORRSTF, or BORRSTF (F2/F4): the supply came up or dipped
  bool pin = false;        // PINRSTF: set for every reset, since internal resets pulse NRST too
  bool software = false;   // SFTRSTF: SYSRESETREQ (the fault handler, a debugger, an update)
  bool watchdog = false;   // IWDGRSTF or WWDGRSTF
  bool low_power = false;  // LPWRRSTF
  friend constexpr bool operator==(const ResetFlags&, const ResetFlags&) = default;
};

constexpr ResetFlags f1_reset_flags(std::uint32_t csr) {
  ResetFlags f;
  f.power_on = (csr & f1::CSR_PORRSTF) != 0;
  f.pin = (csr & f1::CSR_PINRSTF) != 0;
  f.software = (csr & f1::CSR_SFTRSTF) != 0;
  f.watchdog = (csr & (f1::CSR_IWDGRSTF | f1::CSR_WWDGRSTF)) != 0;
  f.low_power = (csr & f1::CSR_LPWRRSTF) != 0;
  return f;
}

constexpr ResetFlags f2f4_reset_flags(std::uint32_t csr) {
  ResetFlags f;
  f.power_on = (csr & (f2f4::CSR_PORRSTF | f2f4::CSR_BORRSTF)) != 0;
  f.pin = (csr & f2f4::CSR_PINRSTF) != 0;
  f.software = (csr & f2f4::CSR_SFTRSTF) != 0;
  f.watchdog = (csr & (f2f4::CSR_IWDGRSTF | f2f4::CSR_WWDGRSTF)) != 0;
  f.low_power = (csr & f2f4::CSR_LPWRRSTF) != 0;
  return f;
}

}  // namespace ldm::hal::stm32
