// A bridge decorator that records every output call with its tick into a fixed buffer (no
// heap), and prints events as text lines: the same trace on the host and on the MCU.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/units.hpp"

namespace ldm::hal {

struct TraceEvent {
  std::uint32_t tick;
  char kind;  // 'C' compare, 'D' direction (value 1 = reverse), 'E' enable, 'X' disable
  std::uint32_t value;
};

template <HBridge Inner, std::size_t N = 512>
class TracingBridge {
 public:
  explicit TracingBridge(Inner& inner) : inner_{inner} {}

  // The tick the next calls belong to (set by the tick handler before the scheduler runs).
  void set_tick(std::uint32_t tick) noexcept { tick_ = tick; }

  std::uint32_t period_counts() const noexcept { return inner_.period_counts(); }
  Status set_compare(std::uint32_t c) noexcept {
    record('C', c);
    return inner_.set_compare(c);
  }
  Status set_direction(Direction d) noexcept {
    record('D', d == Direction::reverse ? 1u : 0u);
    return inner_.set_direction(d);
  }
  Status enable() noexcept {
    record('E', 1);
    return inner_.enable();
  }
  void disable() noexcept {
    record('X', 0);
    inner_.disable();
  }

  std::size_t size() const { return count_; }
  bool overflowed() const { return overflowed_; }
  const TraceEvent& operator[](std::size_t i) const { return events_[i]; }
  Inner& inner() { return inner_; }

 private:
  void record(char kind, std::uint32_t value) noexcept {
    if (count_ == N) {
      overflowed_ = true;
      return;
    }
    events_[count_++] = TraceEvent{tick_, kind, value};
  }

  Inner& inner_;
  std::uint32_t tick_ = 0;
  std::array<TraceEvent, N> events_{};
  std::size_t count_ = 0;
  bool overflowed_ = false;
};

// Writes "TICK KIND VALUE\n" into out (at least 24 chars); returns the length.
inline std::size_t format_event(const TraceEvent& e, char* out) {
  std::size_t n = 0;
  const auto put_u32 = [&](std::uint32_t v) {
    char digits[10];
    std::size_t k = 0;
    do {
      digits[k++] = static_cast<char>('0' + v % 10);
      v /= 10;
    } while (v != 0);
    while (k != 0) out[n++] = digits[--k];
  };
  put_u32(e.tick);
  out[n++] = ' ';
  out[n++] = e.kind;
  out[n++] = ' ';
  put_u32(e.value);
  out[n++] = '\n';
  out[n] = '\0';
  return n;
}

}  // namespace ldm::hal
