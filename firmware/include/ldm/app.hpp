// The board-independent firmware application: power-on into the safe state, the scheduler and
// estimator on the tick, move commands planned in the main loop from the predicted state at a
// later tick, watchdog, fault latch with its reason, and a small status block.
#pragma once

#include <atomic>
#include <cstdint>
#include <span>

#include "ldm/command.hpp"
#include "ldm/controller.hpp"
#include "ldm/hal/bridge.hpp"
#include "ldm/planner.hpp"
#include "ldm/predict.hpp"

namespace ldm {

enum class AppState : std::uint8_t { idle, moving, holding, fault };

// Why the last refused command was refused.
enum class Reject : std::uint8_t { none, in_fault, plan_failed };

struct Status {
  AppState state = AppState::idle;
  Fault fault = Fault::none;
  PositionNm target{};
  PositionNm estimate{};
  Duty applied{};
  std::uint32_t tick = 0;
  std::uint32_t plans = 0;     // profiles handed to the scheduler
  std::uint32_t rejected = 0;  // move commands refused
  Reject last_reject = Reject::none;
  PlanError last_plan_error{};  // valid when last_reject is plan_failed
  std::uint32_t stale = 0;      // plans that missed their start tick (then replanned)
};

template <hal::HBridge Bridge, hal::Watchdog Dog, std::size_t QueueSize = 8>
class App {
 public:
  // `lead` ticks separate a command's tick from its plan's start: the main loop's time to plan.
  App(Bridge& bridge, Dog& dog, const Model& model, Duty limit, State initial = {}, Ticks lead = Ticks{4})
      : ctl_{bridge, model, limit, initial}, dog_{dog}, lead_{lead} {}

  // Power-on: the scheduler has already turned the bridge off; start the watchdog.
  void start() { dog_.start(); }

  // Commands in; any one context (CAN interrupt, sequence player).
  CommandQueue<QueueSize>& commands() { return queue_; }
  // Plays the built-in sequence: call from the tick, before on_tick(). Entries are in tick order;
  // one whose tick has passed (a late start) is queued at once.
  void play_sequence(std::span<const TimedCommand> seq) {
    while (seq_next_ < seq.size() && seq[seq_next_].tick <= tick_) queue_.push(seq[seq_next_++].command);
  }

  // Tick ISR: at most one command, then one scheduler + estimator tick. Fault and clear act
  // before the tick so the estimator sees the duty the bridge really applied; a move is
  // snapshotted after it, for a plan starting `lead` ticks later.
  void on_tick() {
    Scheduler<Bridge>& s = ctl_.scheduler();
    Command c;
    bool replan = false;
    if (queue_.pop(c)) {
      switch (c.kind) {
        case CommandKind::move:
          if (s.state() == SchedulerState::fault) {
            reject(Reject::in_fault, PlanError{});
          } else {
            target_ = c.target;
            has_target_ = true;
            replan = true;
          }
          break;
        case CommandKind::fault:
          s.fault(Fault::external);
          has_target_ = false;
          break;
        case CommandKind::clear_fault: s.clear_fault(); break;
      }
    }
    ctl_.on_tick();
    tick_ = tick_ + 1;
    if (s.stale_profiles() != stale_seen_) {  // a plan came too late: plan again from now
      stale_seen_ = s.stale_profiles();
      replan = has_target_;
    }
    if (replan) request_plan(target_);
  }

  // Main loop: plans a pending request, and feeds the watchdog while the tick is alive.
  void poll() {
    const std::uint32_t seq = req_seq_.load(std::memory_order_acquire);
    if (seq != handled_seq_ && (seq & 1u) == 0) {
      const PlanRequest r = req_;
      if (req_seq_.load(std::memory_order_acquire) == seq) {  // not rewritten meanwhile
        handled_seq_ = seq;
        plan(r);
      }
    }
    const std::uint32_t t = tick_;
    if (t != fed_tick_) {
      fed_tick_ = t;
      dog_.feed();
    }
  }

  // Status block; read from the tick context or with the tick masked.
  Status status() const {
    const Scheduler<Bridge>& s = ctl_.scheduler();
    Status st;
    st.fault = s.fault_reason();
    switch (s.state()) {
      case SchedulerState::idle: st.state = AppState::idle; break;
      case SchedulerState::fault: st.state = AppState::fault; break;
      case SchedulerState::running:
        st.state = s.in_hold_stage() ? AppState::holding : AppState::moving;
        break;
    }
    st.target = target_;
    st.estimate = PositionNm{ctl_.estimate().x_nm};
    st.applied = s.applied();
    st.tick = tick_;
    st.plans = plans_;
    st.rejected = rejected_;
    st.last_reject = last_reject_;
    st.last_plan_error = last_error_;
    st.stale = s.stale_profiles();
    return st;
  }

  Controller<Bridge>& controller() { return ctl_; }

 private:
  struct PlanRequest {
    TickStamp start;
    State state;
    typename Scheduler<Bridge>::Cursor cursor;
    PositionNm target;
  };

  // Tick context: snapshot what the plan needs (a seqlock: odd while being written).
  void request_plan(PositionNm target) {
    const std::uint32_t seq = req_seq_.load(std::memory_order_relaxed);
    req_seq_.store(seq + 1, std::memory_order_relaxed);
    std::atomic_signal_fence(std::memory_order_release);
    const Scheduler<Bridge>& s = ctl_.scheduler();
    req_ = PlanRequest{s.next_tick() + lead_, ctl_.estimate(), s.cursor(), target};
    req_seq_.store(seq + 2, std::memory_order_release);
  }

  void plan(const PlanRequest& r) {
    const Scheduler<Bridge>& s = ctl_.scheduler();
    const State at_start = predict(ctl_.model(), r.state, r.cursor.running, r.cursor.profile, r.cursor.stage,
                                   r.cursor.remaining, lead_.count(), s.limit());
    const auto p = plan_optimal(ctl_.model(), at_start, r.target, s.limit());
    if (!p.ok()) {
      reject(Reject::plan_failed, p.error());
      return;
    }
    if (ctl_.scheduler().submit(p.value().profile, r.start)) plans_ = plans_ + 1;
  }

  void reject(Reject why, PlanError e) {
    last_reject_ = why;
    last_error_ = e;
    rejected_ = rejected_ + 1;
  }

  Controller<Bridge> ctl_;
  Dog& dog_;
  const Ticks lead_;
  CommandQueue<QueueSize> queue_;
  std::size_t seq_next_ = 0;
  volatile std::uint32_t tick_ = 0;
  std::uint32_t fed_tick_ = 0;
  std::uint32_t stale_seen_ = 0;
  PositionNm target_{};
  bool has_target_ = false;
  PlanRequest req_{};
  std::atomic<std::uint32_t> req_seq_{0};
  std::uint32_t handled_seq_ = 0;
  std::uint32_t plans_ = 0;
  std::uint32_t rejected_ = 0;
  Reject last_reject_ = Reject::none;
  PlanError last_error_{};
};

}  // namespace ldm
