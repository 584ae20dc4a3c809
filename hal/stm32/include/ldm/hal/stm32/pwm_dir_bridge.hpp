// H-bridge backend, PWM + DIR style (phase/enable drivers): one timer channel carries the duty,
// a GPIO the direction, another GPIO the driver's enable. Satisfies ldm::hal::HBridge.
#pragma once

#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/stm32/gated_bridge.hpp"
#include "ldm/hal/stm32/pin.hpp"
#include "ldm/hal/stm32/pwm_timer.hpp"

namespace ldm::hal::stm32 {

// `Timer` (a PwmTimer) channel `Channel` drives the driver's PWM (EN/IN) input, high for
// `compare` counts of each period; `Dir` high means reverse.
//
// The compare register is preloaded: a value written acts at the next update event, the end of
// the PWM period. A plain duty change may wait for it (glitch-free, at most one PWM period).
// A direction change may not: "compare 0, then DIR" would drive the new direction at the old
// duty until that update. So a reversal loads compare 0 at once (an update event), turns DIR
// while the output is low, and the next duty, which then starts from a low output, is loaded at
// once too: the new direction runs at the new duty from the reversal on, never at the old one.
template <CompareTimer Timer, unsigned Channel, OutputPin Dir>
class PwmDirOutputs {
 public:
  using TimerType = Timer;
  static constexpr unsigned kChannel = Channel;

  void start(std::uint32_t period_counts) noexcept {
    Timer::template start<Channel>(period_counts);  // compare 0, loaded: the output is low
    Dir::write(false);
    reverse_ = false;
    high_ = false;
  }

  void drive(std::uint32_t period, std::uint32_t compare, Direction d) noexcept {
    drive_direction(period, compare, d);
    drive_compare(period, compare, d);
  }
  void drive_direction(std::uint32_t /*period*/, std::uint32_t /*compare*/, Direction d) noexcept {
    const bool reverse = d == Direction::reverse;
    if (reverse == reverse_) return;
    Timer::template set_compare<Channel>(0);
    Timer::force_update();  // the 0 acts now: the output is low before DIR turns
    Dir::write(reverse);
    reverse_ = reverse;
    high_ = false;
  }
  void drive_compare(std::uint32_t /*period*/, std::uint32_t compare, Direction /*d*/) noexcept {
    Timer::template set_compare<Channel>(compare);  // acts at the end of this PWM period...
    if (!high_ && compare != 0) {
      // ...unless the output is known to be low for the whole period (after a reversal or off()):
      // then starting the new duty at once is glitch-free, and the stage starts on its tick
      // rather than up to a PWM period later.
      Timer::force_update();
      high_ = true;
    }
  }

  void off() noexcept {
    Timer::template set_compare<Channel>(0);
    Timer::force_update();
    high_ = false;
  }

 private:
  bool reverse_ = false;  // the level written to Dir
  // False when the compare in use is known to be 0 (loaded by an update): the output is low.
  bool high_ = false;
};

template <CompareTimer Timer, unsigned Channel, OutputPin Dir, OutputPin En>
using PwmDirBridge = GatedBridge<PwmDirOutputs<Timer, Channel, Dir>, En>;

static_assert(HBridge<PwmDirBridge<PwmTimer<tim::TIM3_BASE, TimerKind::general>, 1, NoPin, NoPin>>);

}  // namespace ldm::hal::stm32
