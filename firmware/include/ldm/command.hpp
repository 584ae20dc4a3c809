// Move commands and the lock-free single-producer, single-consumer queue that carries them from
// their source (a CAN interrupt, a built-in sequence) to the tick.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>

#include "ldm/units.hpp"

namespace ldm {

enum class CommandKind : std::uint8_t { move, fault, clear_fault };

struct Command {
  CommandKind kind = CommandKind::move;
  PositionNm target{};  // move only
};

// Capacity N - 1 commands (N a power of two). push() from one context, pop() from another.
template <std::size_t N>
class CommandQueue {
  static_assert(N >= 2 && (N & (N - 1)) == 0, "capacity must be a power of two");

 public:
  // False, and nothing queued, when full.
  bool push(const Command& c) {
    const std::uint32_t head = head_.load(std::memory_order_relaxed);
    const std::uint32_t next = (head + 1) & (N - 1);
    if (next == tail_.load(std::memory_order_acquire)) return false;
    items_[head] = c;
    head_.store(next, std::memory_order_release);
    return true;
  }
  bool pop(Command& out) {
    const std::uint32_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return false;
    out = items_[tail];
    tail_.store((tail + 1) & (N - 1), std::memory_order_release);
    return true;
  }

 private:
  std::array<Command, N> items_{};
  std::atomic<std::uint32_t> head_{0};
  std::atomic<std::uint32_t> tail_{0};
};

// A built-in command sequence for tests and demos: each command is pushed at its tick.
struct TimedCommand {
  std::uint32_t tick;
  Command command;
};

}  // namespace ldm
