// The duty-cycle scheduler: driven by the periodic tick, plays the active profile through the
// bridge, swaps in a new profile only at a tick boundary, clamps every duty to the limit, and
// latches a safe state (bridge off) on a fault until it is cleared.
#pragma once

#include <atomic>
#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

enum class Fault : std::uint8_t {
  none = 0,
  external = 1,         // commanded by the application (e-stop, watchdog, ...)
  bridge_io = 2,        // the bridge reported an error
  invalid_profile = 3,  // an empty profile reached the scheduler
};

enum class SchedulerState : std::uint8_t { idle, running, fault };

// Mailbox of four profile slots shared lock-free between one writer (any context, e.g. a CAN
// interrupt) and the tick ISR: the writer fills its own slot and exchanges it into `ready`; the
// ISR exchanges its spare slot for the ready one. Slots are never touched by both sides at once.
template <hal::HBridge Bridge>
class Scheduler {
 public:
  Scheduler(Bridge& bridge, Duty limit) : bridge_{bridge}, limit_{limit.magnitude().clamped(Duty::full())} {
    bridge_.disable();  // power-on: safe state until a profile is played
  }

  // Writer side (one context only). Queues `profile` to start at tick `start`; a profile that
  // finds its start tick already past is dropped and counted as stale. False in fault state.
  bool submit(const Profile& profile, TickStamp start) { return post(profile, start, false); }
  // Writer side: queues `profile` to start at the first tick that sees it.
  bool submit_asap(const Profile& profile) { return post(profile, TickStamp{}, true); }

  // Tick ISR: plays one tick; returns the duty the bridge applies during it (0 when off).
  Duty on_tick() {
    const TickStamp now{now_.load(std::memory_order_relaxed)};
    now_.store(now.raw() + 1, std::memory_order_relaxed);
    if (state_.load(std::memory_order_relaxed) == SchedulerState::fault) return Duty{};
    if ((ready_.load(std::memory_order_acquire) & kFresh) != 0) {
      staged_ = ready_.exchange(staged_, std::memory_order_acq_rel) & kIndexMask;
      has_staged_ = true;
    }
    if (has_staged_) {
      const Slot& staged = slots_[staged_];
      const std::int32_t early = staged.asap ? 0 : staged.start.since(now);
      if (staged.epoch != epoch_.load(std::memory_order_acquire)) {
        has_staged_ = false;  // posted before the last fault or clear: never plays
      } else if (early < 0) {
        has_staged_ = false;
        ++stale_;
      } else if (early == 0) {
        has_staged_ = false;
        const std::uint8_t old = active_;
        active_ = staged_;
        staged_ = old;
        if (!start_profile()) return Duty{};
        if (stage_ != last_stage_) --remaining_;
        return applied_;
      }
    }
    if (state_.load(std::memory_order_relaxed) != SchedulerState::running) return Duty{};
    // Fast path: inside a stage nothing is written; outputs change only on entering one.
    if (stage_ != last_stage_) {
      if (remaining_ == 0 && !enter_next_stage()) return Duty{};
      if (stage_ != last_stage_) --remaining_;
    }
    return applied_;
  }

  // Enter the safe state: bridge off, latched with its reason until clear_fault(). Any context.
  // Profiles queued before it never play.
  void fault(Fault reason) {
    epoch_.fetch_add(1);
    fault_.store(reason);
    state_.store(SchedulerState::fault);
    bridge_.disable();
  }
  // Leave the fault state for idle; the bridge stays off until a profile submitted after this
  // call starts. Any context.
  void clear_fault() {
    SchedulerState expected = SchedulerState::fault;
    epoch_.fetch_add(1);
    if (state_.compare_exchange_strong(expected, SchedulerState::idle)) fault_.store(Fault::none);
  }

  SchedulerState state() const { return state_.load(std::memory_order_acquire); }
  Fault fault_reason() const { return fault_.load(std::memory_order_relaxed); }
  // Stamp of the next tick on_tick() plays.
  TickStamp next_tick() const { return TickStamp{now_.load(std::memory_order_relaxed)}; }
  Duty limit() const { return limit_; }
  Duty applied() const { return state() == SchedulerState::running ? applied_ : Duty{}; }  // tick context
  std::uint32_t stale_profiles() const { return stale_; }
  std::size_t stage_index() const { return stage_; }
  bool in_hold_stage() const { return stage_ == last_stage_; }  // tick context

  // Where playback stands, for predicting the ticks ahead (tick context only): the active
  // profile, its stage and the ticks left in it; nothing when the bridge is off.
  struct Cursor {
    bool running;
    Profile profile;
    std::size_t stage;
    std::uint32_t remaining;
  };
  Cursor cursor() const {
    if (state_.load(std::memory_order_relaxed) != SchedulerState::running) return Cursor{false, {}, 0, 0};
    return Cursor{true, slots_[active_].profile, stage_, remaining_};
  }

 private:
  static constexpr std::uint8_t kFresh = 0x80;
  static constexpr std::uint8_t kIndexMask = 0x03;
  struct Slot {
    Profile profile;
    TickStamp start;
    bool asap;
    std::uint32_t epoch;
  };

  bool post(const Profile& profile, TickStamp start, bool asap) {
    const std::uint32_t epoch = epoch_.load();
    if (state_.load() == SchedulerState::fault) return false;
    Slot& slot = slots_[writer_];
    slot.profile = profile;
    slot.start = start;
    slot.asap = asap;
    slot.epoch = epoch;
    const std::uint8_t prev =
        ready_.exchange(static_cast<std::uint8_t>(writer_ | kFresh), std::memory_order_acq_rel);
    writer_ = prev & kIndexMask;
    return true;
  }

  bool start_profile() {
    const Profile& p = slots_[active_].profile;
    if (p.empty()) {
      fault(Fault::invalid_profile);
      return false;
    }
    if (state_.load() != SchedulerState::running) {
      if (bridge_.enable() != hal::Status::ok) {
        fault(Fault::bridge_io);
        return false;
      }
      outputs_known_ = false;
      // A fault raised while enabling wins: the bridge goes off again.
      SchedulerState expected = SchedulerState::idle;
      if (!state_.compare_exchange_strong(expected, SchedulerState::running)) {
        bridge_.disable();
        return false;
      }
    }
    last_stage_ = p.size() - 1;
    stage_ = 0;
    remaining_ = p[0].length.count();
    if (remaining_ == 0 && stage_ != last_stage_) return enter_next_stage();
    return output(p[0].duty.clamped(limit_));
  }

  // Moves to the next stage of non-zero length (or the hold) and writes its outputs.
  bool enter_next_stage() {
    const Profile& p = slots_[active_].profile;
    do {
      ++stage_;
      remaining_ = p[stage_].length.count();
    } while (stage_ != last_stage_ && remaining_ == 0);
    return output(p[stage_].duty.clamped(limit_));
  }

  // Writes compare value and direction only when they change; false (and faulted) on an error.
  bool output(Duty d) {
    const bool reverse = d.q16() < 0;
    const std::uint32_t mag = static_cast<std::uint32_t>(reverse ? -d.q16() : d.q16());
    const std::uint32_t compare =
        static_cast<std::uint32_t>((std::uint64_t{mag} * bridge_.period_counts() + (Duty::kOne / 2)) >> 16);
    if (!outputs_known_) {
      // First stage after the bridge was enabled: write both outputs unconditionally.
      if (bridge_.set_compare(0) != hal::Status::ok) return io_fault();
      if (bridge_.set_direction(reverse ? hal::Direction::reverse : hal::Direction::forward) !=
          hal::Status::ok)
        return io_fault();
      compare_ = 0;
      reverse_ = reverse;
      outputs_known_ = true;
    }
    if (mag != 0 && reverse != reverse_) {
      // Compare to 0 first so the bridge never drives the old direction at the new duty.
      if (compare_ != 0 && bridge_.set_compare(0) != hal::Status::ok) return io_fault();
      compare_ = 0;
      if (bridge_.set_direction(reverse ? hal::Direction::reverse : hal::Direction::forward) !=
          hal::Status::ok)
        return io_fault();
      reverse_ = reverse;
    }
    if (compare != compare_) {
      if (bridge_.set_compare(compare) != hal::Status::ok) return io_fault();
      compare_ = compare;
    }
    applied_ = d;
    return true;
  }
  bool io_fault() {
    fault(Fault::bridge_io);
    applied_ = Duty{};
    return false;
  }

  Bridge& bridge_;
  const Duty limit_;
  Slot slots_[4]{};
  std::atomic<std::uint8_t> ready_{2};  // slot 0: writer, 1: active, 2: ready, 3: staged
  std::uint8_t writer_ = 0;
  std::uint8_t active_ = 1;
  std::uint8_t staged_ = 3;
  bool has_staged_ = false;
  std::atomic<SchedulerState> state_{SchedulerState::idle};
  std::atomic<Fault> fault_{Fault::none};
  std::atomic<std::uint32_t> epoch_{0};
  std::atomic<std::uint32_t> now_{0};
  std::size_t stage_ = 0;
  std::size_t last_stage_ = 0;
  std::uint32_t remaining_ = 0;
  std::uint32_t compare_ = 0;
  bool reverse_ = false;
  bool outputs_known_ = false;
  Duty applied_{};
  std::uint32_t stale_ = 0;
};

}  // namespace ldm
