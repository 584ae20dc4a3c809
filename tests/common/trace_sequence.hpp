// The fixed command sequence both the host build (fake bridge) and the firmware images (STM32
// backend under QEMU) play, tick for tick: up, down, a retarget mid-move, a fault, its clearing.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "default_calibration.hpp"
#include "ldm/app.hpp"
#include "ldm/command.hpp"
#include "ldm/model.hpp"

namespace ldm::trace {

// The images' calibration of the default plant (w 41.27 rad/s, zeta 0.79 plus its back-EMF
// damping, 15 % -> 10 mm), 100 us ticks, and its duty limit (57.97 %).
inline constexpr ModelSpec kModel = board::default_model(100);
inline constexpr std::int32_t kLimitQ16 = board::kDefaultLimitQ16;
inline constexpr std::uint32_t kLeadTicks = 4;
inline constexpr std::uint32_t kWakeTicks = 10;  // a driver with a sleep pin: 1 ms
inline constexpr AppConfig kConfig{Duty::from_q16(kLimitQ16), Ticks{kLeadTicks}, Ticks{kWakeTicks}};
inline constexpr std::uint32_t kRunTicks = 2600;

constexpr Command move_to(std::int32_t nm) {
  Command c;
  c.target = PositionNm{nm};
  return c;
}
constexpr Command command(CommandKind k) {
  Command c;
  c.kind = k;
  return c;
}

inline constexpr std::array<TimedCommand, 7> kSequence{{
    {10, move_to(10'000'000)},            // up, from idle: the driver wakes first
    {500, move_to(2'000'000)},            // down
    {1000, move_to(12'000'000)},          // up again...
    {1120, move_to(-4'000'000)},          // ...retargeted mid-move, past the start
    {1700, command(CommandKind::estop)},  // bridge off, latched
    {1800, command(CommandKind::clear_fault)},
    {1900, move_to(5'000'000)},  // moves again after clearing (from idle: wakes again)
}};

// The fewest bridge events (trace lines) a sequence must produce, derived from its commands:
// the scheduler's power-on disable; per move started from idle (the first, and the first after
// a clear), the driver's wake (compare 0, enable) and the first stage's direction and compare;
// per move at least one reversal, compare 0, direction, compare (a rest-to-rest move brakes
// against its motion; a retarget turns toward its new target or brakes later); per e-stop a
// disable. Moves refused in the fault state count nothing. A floor, not the count (holds and
// trims add more): it makes a silent or truncated trace fail the comparison even when both
// sides are equally empty.
constexpr std::uint32_t min_trace_events(std::span<const TimedCommand> seq) {
  std::uint32_t n = 1;  // power-on disable
  bool idle = true;
  bool fault = false;
  for (const TimedCommand& tc : seq) {
    switch (tc.command.kind) {
      case CommandKind::move:
      case CommandKind::play:
        if (fault) break;
        if (idle) n += 4;  // compare 0, enable, direction, compare
        idle = false;
        n += 3;  // compare 0, direction, compare
        break;
      case CommandKind::estop:
        if (!fault) n += 1;  // disable
        fault = true;
        break;
      case CommandKind::clear_fault:
        if (fault) idle = true;
        fault = false;
        break;
      case CommandKind::curve: break;
    }
  }
  return n;
}
inline constexpr std::uint32_t kMinTraceEvents = min_trace_events(kSequence);
static_assert(kMinTraceEvents == 1 + 2 * 4 + 5 * 3 + 1, "two starts from idle, five moves, one e-stop");

// The trace's last line, written the same way by the host program and the images (no printf
// on the MCU): "status state S fault F target T estimate E plans P rejected R late L outdated D overflow O".
// `out` needs 160 chars; returns the length.
inline std::size_t format_status(const Status& st, bool overflowed, char* out) {
  std::size_t n = 0;
  const auto put_text = [&](const char* t) {
    while (*t != '\0') out[n++] = *t++;
  };
  const auto put_u32 = [&](std::uint32_t v) {
    char digits[10];
    std::size_t k = 0;
    do {
      digits[k++] = static_cast<char>('0' + v % 10);
      v /= 10;
    } while (v != 0);
    while (k != 0) out[n++] = digits[--k];
  };
  const auto put_i32 = [&](std::int32_t v) {
    if (v < 0) out[n++] = '-';
    put_u32(v < 0 ? static_cast<std::uint32_t>(-(v + 1)) + 1u : static_cast<std::uint32_t>(v));
  };
  put_text("status state ");
  put_u32(static_cast<std::uint32_t>(st.state));
  put_text(" fault ");
  put_u32(static_cast<std::uint32_t>(st.fault));
  put_text(" target ");
  put_i32(st.target.nm());
  put_text(" estimate ");
  put_i32(st.estimate.nm());
  put_text(" plans ");
  put_u32(st.plans);
  put_text(" rejected ");
  put_u32(st.rejected);
  put_text(" late ");
  put_u32(st.late);
  put_text(" outdated ");
  put_u32(st.outdated);
  put_text(" overflow ");
  put_u32(overflowed ? 1u : 0u);
  out[n++] = '\n';
  out[n] = '\0';
  return n;
}

}  // namespace ldm::trace
