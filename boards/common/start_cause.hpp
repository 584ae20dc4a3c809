// Why the firmware is starting: the board's reset flags and the fault handler's record, decoded
// into the application's StartCause. decode_start_cause is a pure function (tests/hal/ checks it
// on the host); take_start_cause (start_cause.cpp) reads and clears both sources, once, at the
// top of main.
#pragma once

#include "fault_record.hpp"
#include "ldm/app.hpp"
#include "ldm/hal/stm32/reset_flags.hpp"

namespace ldm::board {

// A power-on (or brown-out) starts idle whatever else is set: RAM holds noise then. A fault
// record left by the fault handler (whose reset is a software reset) means a processor fault,
// also when the watchdog finished the reset. Otherwise a watchdog flag means the firmware had
// stopped feeding it. Everything else starts idle as at power-on: the reset pin, a reset a
// debugger or a firmware update requested (SYSRESETREQ without a record), a low-power reset,
// and no flag at all (QEMU, whose RCC reads 0).
constexpr StartCause decode_start_cause(const hal::stm32::ResetFlags& flags, bool fault_record) {
  if (flags.power_on) return StartCause::power_on;
  if (fault_record) return StartCause::fault_reset;
  if (flags.watchdog) return StartCause::watchdog_reset;
  return StartCause::power_on;
}

// Reads and clears the board's reset flags and the fault record, and decodes them; call once,
// first thing in main. `record`, if given, receives the fault record when there was one.
StartCause take_start_cause(FaultRecord* record = nullptr) noexcept;

}  // namespace ldm::board
