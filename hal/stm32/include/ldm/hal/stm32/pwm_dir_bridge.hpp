// H-bridge backend, PWM + DIR style (phase/enable drivers): one timer channel carries the duty,
// a GPIO the direction, another GPIO the driver's enable. Satisfies ldm::hal::HBridge.
#pragma once

#include <atomic>
#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/pin.hpp"
#include "ldm/hal/stm32/pwm_timer.hpp"

namespace ldm::hal::stm32 {

// `Timer` is a PwmTimer; `Channel` 1..4 drives the driver's PWM (or EN/IN) input, high for
// `compare` counts of each period; `Dir` high means reverse; `En` high enables the driver.
// The backend records what it wrote, because GPIO writes cannot be read back everywhere (QEMU).
// disable() may interrupt any other member (a fault in a higher-priority interrupt): whatever
// it interrupts, the bridge ends up off.
template <class Timer, unsigned Channel, OutputPin Dir, OutputPin En>
class PwmDirBridge {
 public:
  using TimerType = Timer;
  static constexpr unsigned kChannel = Channel;

  // Starts the timer at `period_counts` (2 .. kMaxPwmPeriodCounts) per PWM period and leaves
  // the bridge off, direction forward, compare 0. Call once, before any other member.
  void init(std::uint32_t period_counts) noexcept {
    En::write(false);
    period_ = period_counts;
    Timer::template start<Channel>(period_counts);  // compare 0
    compare_ = 0;
    direction_ = Direction::forward;
    Dir::write(false);
    disable();
  }

  std::uint32_t period_counts() const noexcept { return period_; }

  // Compare in 0 .. period_counts() (larger values clamp). While disabled it is only recorded:
  // the output stays low until enable().
  Status set_compare(std::uint32_t compare) noexcept {
    compare_ = compare > period_ ? period_ : compare;
    if (enabled_.load(std::memory_order_relaxed)) {
      Timer::template set_compare<Channel>(compare_);
      if (!enabled_.load()) Timer::template set_compare<Channel>(0);  // disable() came in between
    }
    return Status::ok;
  }
  Status set_direction(Direction d) noexcept {
    direction_ = d;
    Dir::write(d == Direction::reverse);
    return Status::ok;
  }
  Status enable() noexcept {
    enabled_.store(true);
    Timer::template set_compare<Channel>(compare_);
    En::write(true);
    if (!enabled_.load()) force_off();  // disable() came in between
    return Status::ok;
  }
  // Driver enable low first, then the PWM output low too, in case EN is not wired.
  void disable() noexcept {
    enabled_.store(false);
    force_off();
  }

  // What the backend last wrote (tests read these back).
  Direction direction() const noexcept { return direction_; }
  bool enabled() const noexcept { return enabled_.load(std::memory_order_relaxed); }
  std::uint32_t compare() const noexcept { return compare_; }

 private:
  static void force_off() noexcept {
    En::write(false);
    Timer::template set_compare<Channel>(0);
  }

  std::uint32_t period_ = 0;
  std::uint32_t compare_ = 0;
  Direction direction_ = Direction::forward;
  std::atomic<bool> enabled_{false};
};

static_assert(HBridge<PwmDirBridge<PwmTimer<tim::TIM3_BASE, TimerKind::general>, 1, NoPin, NoPin>>);

}  // namespace ldm::hal::stm32
