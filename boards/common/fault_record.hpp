// What a fault handler leaves for the next boot: a record in .noinit RAM, which the startup
// never writes, so it survives the system reset the handler requests (RAM keeps its content
// across any reset but a power-on; QEMU's netduino machines keep it too). The next boot reads it
// once (take_fault_record) and clears it. A power-on ignores it: RAM then holds noise.
#pragma once

#include <cstdint>

namespace ldm::board {

struct FaultRecord {
  std::uint32_t magic = 0;
  std::uint32_t exception = 0;  // IPSR exception number (3 HardFault, 4 MemManage, 5 BusFault...)
  std::uint32_t cfsr = 0;       // SCB->CFSR at the fault: why (for a debugger)
  std::uint32_t check = 0;      // ~(exception ^ cfsr): with the magic, noise never passes
};

inline constexpr std::uint32_t kFaultRecordMagic = 0xFA17'5AFE;

constexpr FaultRecord make_fault_record(std::uint32_t exception, std::uint32_t cfsr) {
  return FaultRecord{kFaultRecordMagic, exception, cfsr, ~(exception ^ cfsr)};
}
constexpr bool valid(const FaultRecord& r) {
  return r.magic == kFaultRecordMagic && r.check == ~(r.exception ^ r.cfsr) && r.exception < 512;
}

// Fault handlers (boards/common/handlers.cpp): writes the record.
void record_fault(std::uint32_t exception, std::uint32_t cfsr) noexcept;
// Boot: the record the last fault left, if any (false when none is valid), and clears it.
bool take_fault_record(FaultRecord& out) noexcept;

}  // namespace ldm::board
