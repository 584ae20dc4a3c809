// HAL capabilities as small C++20 concepts: the H-bridge (PWM compare + direction) and the
// tick source. Firmware is templated over these; every backend satisfies the same concepts.
#pragma once

#include <concepts>
#include <cstdint>

#include "ldm/units.hpp"

namespace ldm::hal {

enum class Direction : std::uint8_t { forward, reverse };

// Result of a hardware operation. Register backends always succeed; Linux backends may not.
enum class [[nodiscard]] Status : std::uint8_t{ok, io_error};

// An H-bridge driven by a PWM compare value (0 .. period_counts(), the fraction of the PWM
// period the bridge conducts) and a direction. disable() turns every switch off (the safe
// state); enable() lets the compare value drive it again. All may be called from the tick ISR.
//
// What a backend may assume of its caller (the Scheduler does all of it):
// - Calls never overlap: one at a time, never re-entered, never interrupted by another call on
//   the same bridge (the scheduler holds its lock, hal::Mutex, around every call). So a backend
//   needs no atomics and no re-checks; a fault only reaches it as a disable() between calls.
//   (A fault handler that never returns may turn the outputs off behind the backend's back,
//   through the board's registers, and then reset the MCU.)
// - enable() comes with compare 0 (set_compare(0) before it): the driver wakes at duty 0.
// - A reversal is set_compare(0), set_direction(new), set_compare(new).
// What a backend must guarantee:
// - disable() takes effect at once, not at the end of a PWM period, whether or not the driver's
//   enable pin is wired; set_compare() and set_direction() while disabled only record.
// - A change of direction never drives the new direction at the old duty: if the hardware
//   latches compares at period ends (STM32 preload), the backend makes the 0 act before the
//   direction turns, or changes both as a whole at one period end.
// - Otherwise a new compare may act up to one PWM period late (a glitch-free period end).
template <class B>
concept HBridge = requires(B& b, const B& cb, std::uint32_t compare, Direction d) {
  { cb.period_counts() }
  noexcept->std::same_as<std::uint32_t>;
  { b.set_compare(compare) }
  noexcept->std::same_as<Status>;
  { b.set_direction(d) }
  noexcept->std::same_as<Status>;
  { b.enable() }
  noexcept->std::same_as<Status>;
  { b.disable() }
  noexcept->std::same_as<void>;  // must not fail: it is the fault path
};

// An independent watchdog: once started it resets the MCU unless fed in time. Never stops.
template <class W>
concept Watchdog = requires(W& w) {
  { w.start() }
  noexcept->std::same_as<void>;
  { w.feed() }
  noexcept->std::same_as<void>;
};

// A free-running count of scheduler ticks (wraps at 2^32).
template <class T>
concept TickSource = requires(const T& t) {
  { t.now() }
  noexcept->std::same_as<TickStamp>;
};

}  // namespace ldm::hal
