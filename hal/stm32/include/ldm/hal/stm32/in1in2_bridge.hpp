// H-bridge backend, IN1/IN2 style (DRV8833/DRV8871/L298-like drivers): two channels of one
// timer, one per bridge input; direction is which input switches. Satisfies ldm::hal::HBridge.
#pragma once

#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/gated_bridge.hpp"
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
//   reverse swaps IN1 and IN2; off: both low (every switch off, at once).
// Both compare registers are preloaded and load at the same update event, so a change of duty
// or direction takes effect as a whole at the end of the PWM period: the inputs never show half
// of the old setting and half of the new one, and a reversal never runs at the old duty.
template <CompareTimer Timer, unsigned In1Channel, unsigned In2Channel, Decay kDecay>
class In1In2Outputs {
 public:
  using TimerType = Timer;
  static constexpr unsigned kIn1Channel = In1Channel;
  static constexpr unsigned kIn2Channel = In2Channel;
  static constexpr Decay kDecayMode = kDecay;

  // Compare registers of IN1 and IN2 in the forward direction (reverse swaps them).
  static constexpr std::uint32_t forward_in1_ccr(std::uint32_t period, std::uint32_t compare) {
    return kDecay == Decay::slow ? period : compare;
  }
  static constexpr std::uint32_t forward_in2_ccr(std::uint32_t period, std::uint32_t compare) {
    return kDecay == Decay::slow ? period - compare : 0;
  }

  void start(std::uint32_t period_counts) noexcept {
    Timer::template start<In1Channel, In2Channel>(period_counts);  // both compares 0, loaded
  }
  void drive(std::uint32_t period, std::uint32_t compare, Direction d) noexcept {
    const std::uint32_t a = forward_in1_ccr(period, compare);
    const std::uint32_t b = forward_in2_ccr(period, compare);
    if (d == Direction::forward) {
      write_inputs(a, b);
    } else {
      write_inputs(b, a);
    }
  }
  void drive_compare(std::uint32_t period, std::uint32_t compare, Direction d) noexcept {
    drive(period, compare, d);
  }
  void drive_direction(std::uint32_t period, std::uint32_t compare, Direction d) noexcept {
    drive(period, compare, d);
  }
  void off() noexcept {
    write_inputs(0, 0);
    Timer::force_update();  // both low now, not at the end of the period
  }

 private:
  static void write_inputs(std::uint32_t in1, std::uint32_t in2) noexcept {
    Timer::template set_compare<In1Channel>(in1);
    Timer::template set_compare<In2Channel>(in2);
  }
};

template <CompareTimer Timer, unsigned In1Channel, unsigned In2Channel, OutputPin En,
          Decay kDecay = Decay::slow>
using In1In2Bridge = GatedBridge<In1In2Outputs<Timer, In1Channel, In2Channel, kDecay>, En>;

static_assert(HBridge<In1In2Bridge<PwmTimer<tim::TIM3_BASE, TimerKind::general>, 1, 2, NoPin>>);
static_assert(HBridge<In1In2Bridge<PwmTimer<tim::TIM3_BASE, TimerKind::general>, 1, 2, NoPin, Decay::fast>>);

}  // namespace ldm::hal::stm32
