// The duty-cycle scheduler: driven by the periodic tick, plays the active profile through the
// bridge, starts a new profile only at its start tick (and only if it was predicted along the
// playback still in progress), wakes the driver before a start from idle, clamps every duty to
// the limit, and latches a safe state (bridge off) on a fault until it is cleared.
#pragma once

#include <atomic>
#include <cstdint>

#include "ldm/hal/bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/mailbox.hpp"
#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

enum class Fault : std::uint8_t {
  none = 0,
  external = 1,         // commanded (e-stop) or raised by the application
  bridge_io = 2,        // the bridge reported an error
  invalid_profile = 3,  // an empty profile reached the scheduler
  watchdog_reset = 4,   // the last reset came from the watchdog: the firmware had stopped
  cpu_fault = 5,        // the last reset followed a processor fault (the handler's record)
  comm_timeout = 6,     // no valid command within the transport's watchdog timeout
  bus_fault = 7,        // the command transport failed (CAN bus-off, an interface gone)
};

constexpr const char* to_string(Fault f) {
  switch (f) {
    case Fault::none: return "none";
    case Fault::external: return "external";
    case Fault::bridge_io: return "bridge I/O error";
    case Fault::invalid_profile: return "invalid profile";
    case Fault::watchdog_reset: return "watchdog reset";
    case Fault::cpu_fault: return "processor fault";
    case Fault::comm_timeout: return "command watchdog timeout";
    case Fault::bus_fault: return "command bus failed";
  }
  return "unknown";
}

// idle: bridge off. waking: bridge enabled at duty 0 while the driver wakes for a profile about
// to start. running: a profile plays. fault: bridge off, latched.
enum class SchedulerState : std::uint8_t { idle, waking, running, fault };

// What a plan was predicted along: the playback (Playback::id) and the fault epoch of the
// snapshot. A plan whose basis is no longer current when its start tick comes never plays.
struct Basis {
  std::uint32_t playback = 0;
  std::uint32_t epoch = 0;
};

// What the tick snapshots of the playback in progress: a few words, so a tick can afford it.
// The profile stays in the scheduler; the writer context gets it back with resolve().
struct PlaybackSnapshot {
  bool running = false;      // false: the bridge is off (or waking at duty 0)
  std::uint8_t slot = 0;     // where the active profile is
  std::uint32_t number = 0;  // the submission that filled that slot
  Cursor cursor{};
  Basis basis{};
};

// What a profile was made for, in the submitter's terms (the application's command serial and
// target), reported back while it plays.
struct PlanTag {
  std::uint32_t command = 0;
  PositionNm target{};
};

// One writer context (the main loop, or any one context) submits profiles; the tick plays them.
// They cross through a four-slot mailbox (the tick keeps the active and the waiting profile).
// Every bridge call happens under `Lock` after a check of the fault latch, and fault() latches
// and turns the bridge off under the same lock: once fault() has returned, nothing enables or
// drives the bridge until clear_fault().
template <hal::HBridge Bridge, hal::Mutex Lock>
class Scheduler {
 public:
  // `wake`: ticks the driver needs after enable before it drives (a sleep pin), 0 for none.
  Scheduler(Bridge& bridge, Lock& lock, Duty limit, Ticks wake = Ticks{0})
      : bridge_{bridge}, lock_{lock}, limit_{limit.magnitude().clamped(Duty::full())}, wake_{wake.count()} {
    bridge_.disable();  // power-on: safe state until a profile is played
  }

  // Writer side. Queues `profile` to start at tick `start`, predicted along `basis`: it is
  // dropped (and counted) if its start tick has passed when the tick sees it (late), if the
  // driver cannot be awake by then (late), or if another profile started or a fault came since
  // the basis was taken (outdated). A later submission replaces one that has not started.
  // False, and nothing queued, in the fault state. `tag` comes back from active_tag().
  bool submit(const Profile& profile, TickStamp start, Basis basis, PlanTag tag = {}) {
    return post(profile, start, false, basis.playback, basis.epoch, tag);
  }
  // Writer side: starts `profile` on the first tick that sees it, at once (no wake, no basis;
  // for tests, and a simulation that starts held at rest). False in the fault state.
  bool submit_asap(const Profile& profile, PlanTag tag = {}) {
    return post(profile, TickStamp{}, true, 0, epoch_.load(std::memory_order_acquire), tag);
  }

  // Tick: plays one tick; returns the duty the bridge applies during it (0 when it is off).
  [[gnu::always_inline]] Duty on_tick() {
    const TickStamp now{now_.load(std::memory_order_relaxed)};
    now_.store(now.raw() + 1, std::memory_order_relaxed);
    SchedulerState st = state_.load(std::memory_order_relaxed);
    if (st == SchedulerState::fault) {
      has_staged_ = false;
      return Duty{};
    }
    if (mailbox_.take(staged_)) has_staged_ = true;
    if (has_staged_) {
      if (const int started = try_start(now, st)) return started > 0 ? applied_ : Duty{};
      st = state_.load(std::memory_order_relaxed);
    }
    if (st != SchedulerState::running) return Duty{};
    // Fast path: inside a stage (or in the hold) nothing is written; outputs change only on
    // entering a stage.
    if (cursor_.remaining != 0) {
      --cursor_.remaining;
    } else if (hold_.load(std::memory_order_relaxed) == 0) {
      const Profile& p = mailbox_.slot(active_).profile;
      p.next_tick(cursor_);
      hold_.store(p.in_hold(cursor_) ? 1 : 0, std::memory_order_relaxed);
      if (!enter_stage()) return Duty{};
    }
    return applied_;
  }

  // Enters the safe state: bridge off, latched with its reason until clear_fault(); a second
  // fault while latched keeps the first reason. Any context. Profiles queued before it never
  // play.
  void fault(Fault reason) {
    hal::LockGuard<Lock> guard{lock_};
    fault_locked(reason);
  }
  // Leaves the fault state for idle (false, and nothing changed, when not in it); the bridge
  // stays off until a profile submitted after this call starts. Any context.
  bool clear_fault() {
    hal::LockGuard<Lock> guard{lock_};
    if (state_.load(std::memory_order_relaxed) != SchedulerState::fault) return false;
    fault_.store(Fault::none, std::memory_order_relaxed);
    state_.store(SchedulerState::idle, std::memory_order_release);
    return true;
  }

  SchedulerState state() const { return state_.load(std::memory_order_acquire); }
  // The same from the tick itself, where nothing needs ordering after it (no barrier).
  [[gnu::always_inline]] SchedulerState state_in_tick() const {
    return state_.load(std::memory_order_relaxed);
  }
  Fault fault_reason() const { return fault_.load(std::memory_order_acquire); }
  // Stamp of the next tick on_tick() plays.
  [[gnu::always_inline]] TickStamp next_tick() const {
    return TickStamp{now_.load(std::memory_order_relaxed)};
  }
  Duty limit() const { return limit_; }
  Ticks wake() const { return Ticks{wake_}; }
  // Profiles dropped because their start tick (or the driver's wake) came too late, and because
  // they were predicted along a playback that is no longer the one playing. Any context.
  std::uint32_t late_profiles() const { return late_.load(std::memory_order_relaxed); }
  std::uint32_t outdated_profiles() const { return outdated_.load(std::memory_order_relaxed); }
  // Both together: one load for a tick that only needs to see a change.
  [[gnu::always_inline]] std::uint32_t dropped_profiles() const {
    return dropped_.load(std::memory_order_relaxed);
  }
  // Whether the cursor is in the hold stage (meaningful while running), and the command named
  // by the tag of the active profile. Any context.
  [[gnu::always_inline]] bool in_hold() const { return hold_.load(std::memory_order_relaxed) != 0; }
  std::uint32_t active_command() const { return active_command_.load(std::memory_order_relaxed); }

  // Tick context only: the duty of the tick just played, the tag of the active profile.
  Duty applied() const { return state() == SchedulerState::running ? applied_ : Duty{}; }
  PlanTag active_tag() const { return mailbox_.slot(active_).tag; }
  // Tick: the snapshot of the playback in progress.
  [[gnu::always_inline]] void snapshot(PlaybackSnapshot& out) const {
    out.basis = basis();
    out.running = state_.load(std::memory_order_relaxed) == SchedulerState::running;
    if (!out.running) return;
    const Slot& a = mailbox_.slot(active_);
    out.slot = active_;
    out.number = a.number;
    out.cursor = cursor_;
  }
  // Writer context: the playback a snapshot describes, profile included. False when that
  // profile's slot has been filled again since (so another profile has started since the
  // snapshot: anything predicted from it would be outdated). The writer is the only context
  // that ever writes a slot, so reading one it has not refilled races with nothing.
  bool resolve(const PlaybackSnapshot& s, Playback& out) const {
    out.running = s.running;
    out.id = s.basis.playback;
    out.cursor = Cursor{};
    if (!s.running) return true;
    const Slot& slot = mailbox_.slot(s.slot);
    if (slot.number != s.number) return false;
    out.profile = slot.profile;
    out.cursor = s.cursor;
    return true;
  }
  // Tick: the whole playback (for tests and tools).
  Playback playback() const {
    PlaybackSnapshot s;
    snapshot(s);
    Playback pb;
    pb.running = s.running;
    pb.id = s.basis.playback;
    if (s.running) {
      pb.profile = mailbox_.slot(active_).profile;
      pb.cursor = cursor_;
    }
    return pb;
  }
  Basis basis() const { return Basis{playback_id_, epoch_.load(std::memory_order_acquire)}; }

 private:
  struct Slot {
    Profile profile;
    TickStamp start;
    bool asap;
    std::uint32_t playback;  // basis
    std::uint32_t epoch;
    PlanTag tag;
    std::uint32_t number;  // the writer's count of submissions
  };

  bool post(const Profile& profile, TickStamp start, bool asap, std::uint32_t playback, std::uint32_t epoch,
            PlanTag tag) {
    if (state_.load(std::memory_order_acquire) == SchedulerState::fault) return false;
    Slot& slot = mailbox_.writer_slot();
    slot = Slot{profile, start, asap, playback, epoch, tag, ++posted_};
    mailbox_.publish();
    return true;
  }

  // The waiting profile on tick `now`: 0 when it does not start (dropped, or not yet: the
  // driver may be woken for it), else the result of starting it (+1 playing, -1 faulted).
  int try_start(TickStamp now, SchedulerState st) {
    const Slot& s = mailbox_.slot(staged_);
    const std::int32_t early = s.asap ? 0 : s.start.since(now);
    if (s.epoch != epoch_.load(std::memory_order_acquire)) return drop(nullptr);  // a fault came since
    if (early < 0) return drop(&late_);
    if (early > 0) {
      // The driver needs `wake_` ticks after enable; wake it that long before the start.
      if (st == SchedulerState::idle && wake_ != 0 && static_cast<std::uint32_t>(early) <= wake_)
        wake_up(now);
      return 0;
    }
    if (!s.asap && s.playback != playback_id_) return drop(&outdated_);
    if (!s.asap && wake_ != 0 && st != SchedulerState::running &&
        (st != SchedulerState::waking || static_cast<std::uint32_t>(now.since(woke_at_)) < wake_))
      return drop(&late_);  // the driver would not be awake for the first stage
    has_staged_ = false;
    const std::uint8_t old = active_;
    active_ = staged_;
    staged_ = old;
    const Profile& p = mailbox_.slot(active_).profile;
    if (p.empty()) {
      fault(Fault::invalid_profile);
      return -1;
    }
    ++playback_id_;
    cursor_ = p.first_tick();
    hold_.store(p.in_hold(cursor_) ? 1 : 0, std::memory_order_relaxed);
    active_command_.store(mailbox_.slot(active_).tag.command, std::memory_order_relaxed);
    hal::LockGuard<Lock> guard{lock_};
    st = state_.load(std::memory_order_relaxed);
    if (st == SchedulerState::fault) return -1;  // a fault won the race: nothing is enabled
    if (st == SchedulerState::idle && !enable_bridge()) return -1;
    if (st != SchedulerState::running) state_.store(SchedulerState::running, std::memory_order_release);
    return output(p[cursor_.stage].duty.clamped(limit_)) ? 1 : -1;
  }

  // Drops the waiting profile (counting it in `counter`); a driver woken for it sleeps again.
  int drop(std::atomic<std::uint32_t>* counter) {
    has_staged_ = false;
    if (counter != nullptr) {
      counter->store(counter->load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      dropped_.store(dropped_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    }
    hal::LockGuard<Lock> guard{lock_};
    if (state_.load(std::memory_order_relaxed) == SchedulerState::waking) {
      bridge_.disable();
      state_.store(SchedulerState::idle, std::memory_order_release);
    }
    return 0;
  }

  void wake_up(TickStamp now) {
    hal::LockGuard<Lock> guard{lock_};
    if (state_.load(std::memory_order_relaxed) != SchedulerState::idle || !enable_bridge()) return;
    woke_at_ = now;
    state_.store(SchedulerState::waking, std::memory_order_release);
  }

  // Lock held: compare 0 first, so the bridge never drives what it was last given; the outputs
  // are written in full by the first stage. False (and faulted) on an error.
  bool enable_bridge() {
    if (bridge_.set_compare(0) != hal::Status::ok || bridge_.enable() != hal::Status::ok) return io_fault();
    compare_ = 0;
    outputs_known_ = false;
    return true;
  }

  // Writes the outputs of the stage the cursor just entered, unless a fault has latched.
  bool enter_stage() {
    hal::LockGuard<Lock> guard{lock_};
    if (state_.load(std::memory_order_relaxed) != SchedulerState::running) return false;
    return output(mailbox_.slot(active_).profile[cursor_.stage].duty.clamped(limit_));
  }

  // Lock held. Writes compare value and direction only when they change; false (and faulted)
  // on an error. A reversal goes through compare 0: the bridge backend makes the direction
  // change act at once and never at the old duty (see hal/bridge.hpp).
  bool output(Duty d) {
    const bool reverse = d.q16() < 0;
    const std::uint32_t mag = static_cast<std::uint32_t>(reverse ? -d.q16() : d.q16());
    const std::uint32_t compare =
        static_cast<std::uint32_t>((std::uint64_t{mag} * bridge_.period_counts() + (Duty::kOne / 2)) >> 16);
    const hal::Direction dir = reverse ? hal::Direction::reverse : hal::Direction::forward;
    if (!outputs_known_) {
      // First stage since the bridge was enabled (at compare 0): the direction in full.
      if (bridge_.set_direction(dir) != hal::Status::ok) return io_fault();
      reverse_ = reverse;
      outputs_known_ = true;
    } else if (mag != 0 && reverse != reverse_) {
      if (compare_ != 0 && bridge_.set_compare(0) != hal::Status::ok) return io_fault();
      compare_ = 0;
      if (bridge_.set_direction(dir) != hal::Status::ok) return io_fault();
      reverse_ = reverse;
    }
    if (compare != compare_) {
      if (bridge_.set_compare(compare) != hal::Status::ok) return io_fault();
      compare_ = compare;
    }
    applied_ = d;
    return true;
  }

  // Lock held.
  void fault_locked(Fault reason) {
    if (state_.load(std::memory_order_relaxed) != SchedulerState::fault) {
      fault_.store(reason, std::memory_order_relaxed);
      epoch_.store(epoch_.load(std::memory_order_relaxed) + 1, std::memory_order_release);
      state_.store(SchedulerState::fault, std::memory_order_release);
    }
    bridge_.disable();
  }
  // Lock held: a bridge call failed. Returns false, for the caller to pass on.
  bool io_fault() {
    fault_locked(Fault::bridge_io);
    return false;
  }

  Bridge& bridge_;
  Lock& lock_;
  const Duty limit_;
  const std::uint32_t wake_;
  Mailbox<Slot, 4> mailbox_;  // slot 0: writer, 1: active, 2: staged, 3: ready
  std::uint8_t active_ = Mailbox<Slot, 4>::kReaderFirst;
  std::uint8_t staged_ = Mailbox<Slot, 4>::kReaderFirst + 1;
  bool has_staged_ = false;
  std::atomic<SchedulerState> state_{SchedulerState::idle};
  std::atomic<Fault> fault_{Fault::none};
  std::atomic<std::uint32_t> epoch_{0};
  std::atomic<std::uint32_t> now_{0};
  std::atomic<std::uint32_t> late_{0};
  std::atomic<std::uint32_t> outdated_{0};
  std::atomic<std::uint32_t> dropped_{0};  // late_ + outdated_
  std::atomic<std::uint32_t> active_command_{0};
  std::uint32_t playback_id_ = 0;
  std::uint32_t posted_ = 0;  // writer
  TickStamp woke_at_{};
  Cursor cursor_{};
  std::atomic<std::uint8_t> hold_{0};  // bool: the cursor is in the hold stage (written by the tick)
  std::uint32_t compare_ = 0;
  bool reverse_ = false;
  bool outputs_known_ = false;
  Duty applied_{};
};

}  // namespace ldm
