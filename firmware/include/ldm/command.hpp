// Commands to the application, the reasons one can be refused, and the lock-free single-producer,
// single-consumer ring that carries commands from their source (a CAN interrupt, a sequence
// player) to the tick, and refusals from the tick to the main loop.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>

#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

enum class CommandKind : std::uint8_t {
  move,         // go to `target` with the profile kind `profile`
  play,         // play an uploaded staged profile as given
  estop,        // bridge off at once, latched until clear_fault
  clear_fault,  // leave the fault state (a no-op when there is no fault)
  curve,        // install the static curve App::set_curve() was given (from rest only)
};

// The profile a move plays: the time-optimal one, or one of the paper's kinds with the timings
// `t1`, `t2`, `t3` (a stage of the limit toward the target, its reversal, the second drive).
enum class MoveProfile : std::uint8_t { optimal, single, dual, triple, quadruple };

// Small on purpose: the tick copies it. A `play` command's stages travel apart (see App).
struct Command {
  CommandKind kind = CommandKind::move;
  MoveProfile profile = MoveProfile::optimal;
  std::uint8_t tag = 0;      // the submitter's, returned with a refusal (a CAN command number)
  PositionNm target{};       // move
  Ticks t1{}, t2{}, t3{};    // move with a paper kind
  std::uint32_t upload = 0;  // play: the number of the uploaded profile to play
};

// Why a command was refused. Every command is either executed or refused with one of these.
enum class Reject : std::uint8_t {
  none,
  queue_full,   // more commands than the queue holds arrived before the tick took them
  in_fault,     // a move while the fault latch is set
  plan_failed,  // the planner could not plan it (the PlanError says why)
  invalid,      // a malformed command (an empty profile, a timing of a kind that takes none)
  not_at_rest,  // a curve change while a move plays or one is pending (App::set_curve)
};

constexpr const char* to_string(Reject r) {
  switch (r) {
    case Reject::none: return "none";
    case Reject::queue_full: return "command queue full";
    case Reject::in_fault: return "in fault: clear it first";
    case Reject::plan_failed: return "plan failed";
    case Reject::invalid: return "invalid command";
    case Reject::not_at_rest: return "not at rest";
  }
  return "unknown";
}

// Capacity N - 1 values (N a power of two). push() from one context, pop() from another; each
// index is written by one side only and published with release, read with acquire.
template <class T, std::size_t N>
class SpscRing {
  static_assert(N >= 2 && (N & (N - 1)) == 0, "capacity must be a power of two");

 public:
  // False, and nothing queued, when full.
  bool push(const T& v) {
    const std::uint32_t head = head_.load(std::memory_order_relaxed);
    const std::uint32_t next = (head + 1) & (N - 1);
    if (next == tail_.load(std::memory_order_acquire)) return false;
    items_[head] = v;
    head_.store(next, std::memory_order_release);
    return true;
  }
  // Producer: whether push() would fail now (only the producer can make it fuller).
  bool full() const {
    const std::uint32_t next = (head_.load(std::memory_order_relaxed) + 1) & (N - 1);
    return next == tail_.load(std::memory_order_acquire);
  }
  // Consumer: the oldest value, or nullptr when empty; it stays queued until drop_front().
  [[gnu::always_inline]] const T* front() const {
    const std::uint32_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return nullptr;
    return &items_[tail];
  }
  // Consumer.
  [[gnu::always_inline]] void drop_front() {
    const std::uint32_t tail = tail_.load(std::memory_order_relaxed);
    tail_.store((tail + 1) & (N - 1), std::memory_order_release);
  }
  // Consumer: hands every value queued now to `f`, oldest first, and frees them all at once
  // (one acquire and one release, however many there are).
  template <class F>
  [[gnu::always_inline]] void drain(F&& f) {
    const std::uint32_t head = head_.load(std::memory_order_acquire);
    std::uint32_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head) return;
    do {
      f(items_[tail]);
      tail = (tail + 1) & (N - 1);
    } while (tail != head);
    tail_.store(tail, std::memory_order_release);
  }
  bool pop(T& out) {
    const T* v = front();
    if (v == nullptr) return false;
    out = *v;
    drop_front();
    return true;
  }

 private:
  std::array<T, N> items_{};
  std::atomic<std::uint32_t> head_{0};
  std::atomic<std::uint32_t> tail_{0};
};

template <std::size_t N>
using CommandQueue = SpscRing<Command, N>;

// A command of a built-in sequence (tests, the demo image): queued at its tick.
struct TimedCommand {
  std::uint32_t tick;
  Command command;
};

}  // namespace ldm
