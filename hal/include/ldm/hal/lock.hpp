// The lock that makes a fault win over the tick: whoever enables or writes the bridge holds it
// while checking the fault latch, and a fault holds it while latching and turning the bridge off.
// A capability like the bridge: a Cortex-M masks interrupts, Linux uses a priority-inheriting
// mutex, host tests a spin lock.
#pragma once

#include <atomic>
#include <concepts>
#if defined(__linux__)
#include <sched.h>
#endif

namespace ldm::hal {

// lock() / unlock() around a short critical section (a few register writes). Any context that
// may call the scheduler's fault() must be able to take it: on a microcontroller that means
// masking interrupts, since a fault handler cannot wait for the code it interrupted.
template <class L>
concept Mutex = requires(L& l) {
  { l.lock() }
  noexcept->std::same_as<void>;
  { l.unlock() }
  noexcept->std::same_as<void>;
};

// A test-and-set spin lock: for host tests and simulation, where every context is a thread.
// On Linux a waiter gives up its processor after a few tries: when the threads outnumber the
// processors (a loaded CI machine, one core), spinning through whole time slices while the
// holder waits for a processor made a contended test take minutes instead of a second.
class SpinLock {
 public:
  void lock() noexcept {
    for (unsigned tries = 1; flag_.test_and_set(std::memory_order_acquire); ++tries) {
#if defined(__linux__)
      if (tries % 64 == 0) sched_yield();
#endif
    }
  }
  void unlock() noexcept { flag_.clear(std::memory_order_release); }

 private:
  std::atomic_flag flag_ = ATOMIC_FLAG_INIT;
};

// Holds `L` for its lifetime.
template <Mutex L>
class LockGuard {
 public:
  explicit LockGuard(L& l) noexcept : l_{l} { l_.lock(); }
  ~LockGuard() { l_.unlock(); }
  LockGuard(const LockGuard&) = delete;
  LockGuard& operator=(const LockGuard&) = delete;

 private:
  L& l_;
};

static_assert(Mutex<SpinLock>);

}  // namespace ldm::hal
