// The HBridge API both STM32 bridge styles share, written once: what the backend last wrote
// (period, compare, direction, enable) and the gate that keeps the outputs off while disabled.
// A style (PwmDirOutputs, In1In2Outputs) only turns (compare, direction) into its timer channels
// and pins. Satisfies ldm::hal::HBridge with the assumptions stated in hal/bridge.hpp: calls
// never overlap (the caller serializes them; the scheduler holds its lock around each), so no
// member needs to re-check anything after a write.
#pragma once

#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/pin.hpp"

namespace ldm::hal::stm32 {

// What a style provides (the driver enable pin belongs to the gate); the three drive calls come
// only while enabled, with `c` of `period` counts of drive in direction `d`:
//   void start(period)                  timer running, every output off, direction forward
//   void drive(period, c, d)            all of it (enable)
//   void drive_compare(period, c, d)    only the compare changed
//   void drive_direction(period, c, d)  only the direction may have changed
//   void off()                          every output off now (not at the end of the PWM period)
template <class Outputs, OutputPin En>
class GatedBridge {
 public:
  using OutputsType = Outputs;

  // Starts the timer at `period_counts` (2 .. kMaxPwmPeriodCounts) per PWM period and leaves
  // the bridge off, direction forward, compare 0. Call once, before any other member.
  void init(std::uint32_t period_counts) noexcept {
    En::write(false);
    period_ = period_counts;
    compare_ = 0;
    direction_ = Direction::forward;
    enabled_ = false;
    outputs_.start(period_counts);
  }

  std::uint32_t period_counts() const noexcept { return period_; }

  // Compare in 0 .. period_counts() (larger values clamp). While disabled it is only recorded:
  // the outputs stay off until enable() (whether or not the driver's enable pin is wired).
  Status set_compare(std::uint32_t compare) noexcept {
    compare_ = compare > period_ ? period_ : compare;
    if (enabled_) outputs_.drive_compare(period_, compare_, direction_);
    return Status::ok;
  }
  // While disabled only recorded too; enable() applies it.
  Status set_direction(Direction d) noexcept {
    direction_ = d;
    if (enabled_) outputs_.drive_direction(period_, compare_, direction_);
    return Status::ok;
  }
  // Outputs first, then the driver's enable pin.
  Status enable() noexcept {
    enabled_ = true;
    outputs_.drive(period_, compare_, direction_);
    En::write(true);
    return Status::ok;
  }
  // The driver's enable pin low first, then every output off at once, in case EN is not wired.
  void disable() noexcept {
    enabled_ = false;
    En::write(false);
    outputs_.off();
  }

  // What the backend last wrote or was given (tests read these back: QEMU has no GPIO).
  Direction direction() const noexcept { return direction_; }
  bool enabled() const noexcept { return enabled_; }
  std::uint32_t compare() const noexcept { return compare_; }

 private:
  Outputs outputs_{};
  std::uint32_t period_ = 0;
  std::uint32_t compare_ = 0;
  Direction direction_ = Direction::forward;
  bool enabled_ = false;
};

}  // namespace ldm::hal::stm32
