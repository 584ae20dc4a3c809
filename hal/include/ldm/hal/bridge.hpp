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
