// What the bridge backends need from a GPIO pin: a static, interrupt-safe level write.
// Pin types are zero-size (port and number are template arguments); the board configures them.
#pragma once

#include <concepts>

namespace ldm::hal::stm32 {

template <class P>
concept OutputPin = requires(bool high) {
  { P::write(high) }
  noexcept->std::same_as<void>;
};

// A pin that is not wired (e.g. a driver without an enable input). Writes go nowhere.
struct NoPin {
  static void write(bool) noexcept {}
};

}  // namespace ldm::hal::stm32
