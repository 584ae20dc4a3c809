// Interrupt masking on ARMv7-M through PRIMASK: global enable/disable and a scoped critical
// section that restores the previous mask, so critical sections nest.
#pragma once

#include <cstdint>

namespace ldm::hal::cortexm {

inline void irq_disable() noexcept { asm volatile("cpsid i" ::: "memory"); }
inline void irq_enable() noexcept { asm volatile("cpsie i" ::: "memory"); }

// PRIMASK bit 0: 1 while interrupts are masked.
inline std::uint32_t primask() noexcept {
  std::uint32_t value;
  asm volatile("mrs %0, primask" : "=r"(value)::"memory");
  return value;
}

inline void wait_for_interrupt() noexcept { asm volatile("wfi" ::: "memory"); }

// The scheduler's lock on a single-core Cortex-M (satisfies ldm::hal::Mutex): masks interrupts,
// so no interrupt (a fault raised in one) can come between the check of the fault latch and the
// bridge write. Restores the mask it found, so it nests inside a masked region. While it is
// held nothing can preempt the holder, so one saved mask per lock is enough.
class IrqLock {
 public:
  void lock() noexcept {
    const std::uint32_t was = primask();
    irq_disable();
    was_masked_ = (was & 1u) != 0;
  }
  void unlock() noexcept {
    if (!was_masked_) irq_enable();
  }

 private:
  bool was_masked_ = false;
};

// Masks interrupts for its lifetime; leaves them masked on exit if they were masked on entry.
class CriticalSection {
 public:
  CriticalSection() noexcept : was_masked_{(primask() & 1u) != 0} { irq_disable(); }
  ~CriticalSection() {
    if (!was_masked_) irq_enable();
  }
  CriticalSection(const CriticalSection&) = delete;
  CriticalSection& operator=(const CriticalSection&) = delete;

 private:
  bool was_masked_;
};

}  // namespace ldm::hal::cortexm
