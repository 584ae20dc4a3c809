// The start cause of this boot, from the board's reset flags and the fault record (start_cause.hpp).
#include "start_cause.hpp"

#include "board.hpp"

namespace ldm::board {

StartCause take_start_cause(FaultRecord* record) noexcept {
  const hal::stm32::ResetFlags flags = take_reset_flags();
  FaultRecord found;
  const bool faulted = take_fault_record(found);
  if (faulted && record != nullptr) *record = found;
  return decode_start_cause(flags, faulted);
}

}  // namespace ldm::board
