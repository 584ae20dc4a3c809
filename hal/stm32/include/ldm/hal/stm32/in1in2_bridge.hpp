// H-bridge backend, IN1/IN2 style (DRV8833/DRV8871/L298-like drivers): two channels of one
// timer, one per bridge input; direction is which input switches. Satisfies ldm::hal::HBridge.
#pragma once

#include <atomic>
#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/pin.hpp"
#include "ldm/hal/stm32/pwm_timer.hpp"

namespace ldm::hal::stm32 {

// Off-time behaviour. slow: both inputs high (brake: the coil is shorted and its current keeps
// flowing), so the mean coil voltage is duty x supply, as in the plant model's sign-magnitude PWM.
// fast: both inputs low (coast): the current decays into the supply, the mean voltage is lower.
enum class Decay : std::uint8_t { slow, fast };

// Inputs per direction, for `compare` counts of conduction out of `period`:
//   slow, forward: IN1 high, IN2 low for `compare` counts  (CCR_IN1 = period, CCR_IN2 = period - compare)
//   fast, forward: IN1 high for `compare` counts, IN2 low  (CCR_IN1 = compare, CCR_IN2 = 0)
//   reverse swaps IN1 and IN2; disabled: both low (every switch off) and En low.
// disable() may interrupt any other member (a fault in a higher-priority interrupt): whatever
// it interrupts, the bridge ends up off.
template <class Timer, unsigned In1Channel, unsigned In2Channel, OutputPin En, Decay kDecay = Decay::slow>
class In1In2Bridge {
 public:
  using TimerType = Timer;
  static constexpr unsigned kIn1Channel = In1Channel;
  static constexpr unsigned kIn2Channel = In2Channel;
  static constexpr Decay kDecayMode = kDecay;

  // Starts the timer at `period_counts` (2 .. kMaxPwmPeriodCounts) per PWM period and leaves
  // the bridge off, direction forward, compare 0. Call once, before any other member.
  void init(std::uint32_t period_counts) noexcept {
    En::write(false);
    period_ = period_counts;
    Timer::template start<In1Channel, In2Channel>(period_counts);  // both compares 0
    compare_ = 0;
    direction_ = Direction::forward;
    disable();
  }

  std::uint32_t period_counts() const noexcept { return period_; }

  // Compare in 0 .. period_counts() (larger values clamp). While disabled it is only recorded.
  Status set_compare(std::uint32_t compare) noexcept {
    compare_ = compare > period_ ? period_ : compare;
    apply();
    return Status::ok;
  }
  Status set_direction(Direction d) noexcept {
    direction_ = d;
    apply();
    return Status::ok;
  }
  Status enable() noexcept {
    enabled_.store(true);
    apply();
    En::write(true);
    if (!enabled_.load()) force_off();  // disable() came in between
    return Status::ok;
  }
  // Enable low first, then both inputs low (coast: every switch off), in case EN is not wired.
  void disable() noexcept {
    enabled_.store(false);
    force_off();
  }

  // What the backend last wrote (tests read these back).
  Direction direction() const noexcept { return direction_; }
  bool enabled() const noexcept { return enabled_.load(std::memory_order_relaxed); }
  std::uint32_t compare() const noexcept { return compare_; }
  // Compare registers of IN1 and IN2 in the forward direction (reverse swaps them).
  static constexpr std::uint32_t forward_in1_ccr(std::uint32_t period, std::uint32_t compare) {
    return kDecay == Decay::slow ? period : compare;
  }
  static constexpr std::uint32_t forward_in2_ccr(std::uint32_t period, std::uint32_t compare) {
    return kDecay == Decay::slow ? period - compare : 0;
  }

 private:
  void apply() noexcept {
    if (!enabled_.load(std::memory_order_relaxed)) return;  // inputs stay low until enable()
    const std::uint32_t a = forward_in1_ccr(period_, compare_);
    const std::uint32_t b = forward_in2_ccr(period_, compare_);
    if (direction_ == Direction::forward) {
      write_inputs(a, b);
    } else {
      write_inputs(b, a);
    }
    if (!enabled_.load()) write_inputs(0, 0);  // disable() came in between
  }
  static void force_off() noexcept {
    En::write(false);
    write_inputs(0, 0);
  }
  static void write_inputs(std::uint32_t in1, std::uint32_t in2) noexcept {
    Timer::template set_compare<In1Channel>(in1);
    Timer::template set_compare<In2Channel>(in2);
  }

  std::uint32_t period_ = 0;
  std::uint32_t compare_ = 0;
  Direction direction_ = Direction::forward;
  std::atomic<bool> enabled_{false};
};

static_assert(HBridge<In1In2Bridge<PwmTimer<tim::TIM3_BASE, TimerKind::general>, 1, 2, NoPin>>);
static_assert(HBridge<In1In2Bridge<PwmTimer<tim::TIM3_BASE, TimerKind::general>, 1, 2, NoPin, Decay::fast>>);

}  // namespace ldm::hal::stm32
