// The board-independent firmware application, the same on every target (a board's tick interrupt
// and main loop, Linux's tick and planning threads, the simulator's loop): commands in, the
// scheduler and estimator on the tick, moves planned in the main loop from the state predicted
// at a later tick, the fault latch with its reason, the watchdog, refusals with their reasons,
// and a status block.
#pragma once

#include <atomic>
#include <cstdint>
#include <span>

#include "ldm/command.hpp"
#include "ldm/curve.hpp"
#include "ldm/estimator.hpp"
#include "ldm/hal/bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/mailbox.hpp"
#include "ldm/planner.hpp"
#include "ldm/predict.hpp"
#include "ldm/scheduler.hpp"

namespace ldm {

// How long the main loop may take to plan: the generator's budget (20,000 instructions on the
// Cortex-M3, 0.4 ms at the 50 million instructions per second of a 72 MHz part running from
// flash with wait states) plus the tick interrupt's share of the processor.
inline constexpr std::uint32_t kPlanDeadlineUs = 500;

// Whole ticks covering `us` microseconds (rounded up).
constexpr Ticks ticks_covering(std::uint32_t us, std::uint32_t tick_us) {
  return Ticks{(us + tick_us - 1) / tick_us};
}

struct AppConfig {
  Duty limit = Duty::full();
  // Ticks between the tick that takes a command and the start of its plan: the main loop's
  // time to plan (ticks_covering(kPlanDeadlineUs, tick_us) on a board).
  Ticks lead{5};
  // Ticks a driver with a sleep pin needs after enable before it drives (DRV8876 nSLEEP: about
  // 1 ms); a move from idle starts that much later, and the bridge is enabled at duty 0 first.
  Ticks wake{0};
  // The drive's static duty-to-position curve (curve.hpp), or nullptr for the model's linear
  // gain. It must outlive the App and not change while the App uses it (every context reads it).
  // With one, every place the App turns a position into a duty or back uses it: the estimator's
  // and the prediction's rests, the hold of every move (the optimal one plans with the curve's
  // chord gain, plan_on_curve), the target of an uploaded profile, rest_nm() and hold_duty().
  // The start-up table: set_curve() replaces it at run time.
  const Curve* curve = nullptr;
};

// Why the firmware started: a power-on (or reset pin) starts idle; a reset by the watchdog or
// after a processor fault starts in the fault state with that reason, until a clear command.
enum class StartCause : std::uint8_t { power_on, watchdog_reset, fault_reset };

enum class AppState : std::uint8_t { idle, moving, holding, fault };

// A refused command, for the main loop to report (a CAN Error frame).
struct Refusal {
  CommandKind command = CommandKind::move;
  std::uint8_t tag = 0;  // the command's
  Reject reason = Reject::none;
  PlanError plan_error{};  // when reason is plan_failed
  std::uint32_t tick = 0;  // the tick it was refused at (or taken at, for a plan that failed)
};

struct Status {
  AppState state = AppState::idle;
  Fault fault = Fault::none;
  StartCause start_cause = StartCause::power_on;
  PositionNm target{};     // target of the latest accepted move (pending or playing)
  PositionNm estimate{};   // the estimator's position
  Duty applied{};          // duty of the last tick
  bool move_done = false;  // the latest accepted move plays its hold stage
  std::uint32_t tick = 0;
  std::uint32_t plans = 0;       // profiles handed to the scheduler
  std::uint32_t rejected = 0;    // commands refused, for any reason
  std::uint32_t superseded = 0;  // moves replaced by a later one before they were planned
  Reject last_reject = Reject::none;
  PlanError last_plan_error{};      // valid when last_reject is plan_failed
  std::uint32_t late = 0;           // plans that missed their start tick (then planned again)
  std::uint32_t outdated = 0;       // plans predicted along a playback that had changed (again)
  std::uint32_t refusals_lost = 0;  // refusals not reported one by one (their ring was full)
};

// `Bridge`, `Dog` and `Lock` are the board's (hal/ concepts). Contexts: one producer calls
// submit()/submit_play()/set_curve(); the tick calls on_tick() (and play_sequence() before it);
// the main loop calls poll() and next_refusal(); status() from any.
template <hal::HBridge Bridge, hal::Watchdog Dog, hal::Mutex Lock, std::size_t QueueSize = 8>
class App {
 public:
  using Sched = Scheduler<Bridge, Lock>;

  App(Bridge& bridge, Dog& dog, Lock& lock, const Model& model, const AppConfig& config, State initial = {})
      : model_{model},
        sched_{bridge, lock, config.limit, config.wake},
        est_{model, initial, config.curve},
        dog_{dog},
        lead_{config.lead.count()},
        lead_and_wake_{config.lead.count() + config.wake.count()},
        curve_{config.curve} {}

  // Start (the scheduler has already turned the bridge off): latch the reason of an abnormal
  // reset, then start the watchdog.
  void start(StartCause cause = StartCause::power_on) {
    start_cause_ = cause;
    if (cause == StartCause::watchdog_reset) sched_.fault(Fault::watchdog_reset);
    if (cause == StartCause::fault_reset) sched_.fault(Fault::cpu_fault);
    dog_.start();
  }
  // For a simulation that starts at rest at the initial state: holds it with `hold` from the
  // first tick, as if it had been held before (hold_duty(initial) is the App's own).
  void hold_from_start(Duty hold) { sched_.submit_asap(single_stage(hold)); }

  // Any context: the rest position duty `d` holds, by the App's calibration: the curve's
  // (Curve::rest_nm) when it has one, else the model's gain (Model::rest_nm).
  std::int32_t rest_nm(Duty d) const {
    const Curve* curve = this->curve();
    return curve != nullptr ? curve->rest_nm(d) : model_.rest_nm(d);
  }
  // Any context: the Q16 duty that holds `target`, the hold every move to it plans: the curve's
  // inverse (Curve::hold_q16) or target / gain, rounded to nearest; target_not_holdable when it is
  // not strictly within the limit.
  Expected<Duty, PlanError> hold_duty(PositionNm target) const {
    const std::int64_t q16 = hold_q16_of(target, curve());
    if (fx::abs64(q16) >= sched_.limit().q16())
      return Expected<Duty, PlanError>::failure(PlanError::target_not_holdable);
    return Duty::from_q16(static_cast<std::int32_t>(q16));
  }

  // Any context: the safe state at once (bridge off, latched with `reason`), for a transport's
  // watchdog or an e-stop frame seen in its receive interrupt. The producer still queues its
  // estop command after it, so the tick forgets the move as an e-stop does (the first reason
  // stays).
  void trip(Fault reason) { sched_.fault(reason); }

  // Producer: queues a command for the next tick, or refuses it (counted, and returned).
  Reject submit(const Command& c) {
    if (c.kind == CommandKind::play) return refuse_at_producer(Reject::invalid);  // use submit_play
    if (!queue_.push(c)) return refuse_at_producer(Reject::queue_full);
    return Reject::none;
  }
  // Producer: an explicit staged profile to play as given. The stages go straight to the main
  // loop (the tick has no use for them); the command that times them goes through the tick.
  Reject submit_play(const Profile& stages, std::uint8_t tag = 0) {
    if (stages.empty()) return refuse_at_producer(Reject::invalid);
    if (queue_.full() || uploads_.full()) return refuse_at_producer(Reject::queue_full);
    const std::uint32_t n = ++uploads_made_;
    (void)uploads_.push(Upload{n, stages});  // cannot fail: this is the only producer
    Command c;
    c.kind = CommandKind::play;
    c.tag = tag;
    c.upload = n;
    (void)queue_.push(c);
    return Reject::none;
  }
  // Producer: replaces the static curve (AppConfig::curve, or the one set before) with `c`
  // (nullptr: the model's linear gain), from rest only. Queued for the tick like a command, so the
  // tick interrupt and the planner never see a table change under them: the next tick takes it
  // before any command queued after it, and installs it only at rest (nothing commanded since the
  // start or an e-stop, with the bridge off; or holding the latest move's hold, its plan done; no
  // move taken in the same tick, no plan request unread), else refuses it (next_refusal(): in_fault
  // in the fault state, else not_at_rest; `tag` is the command's). Installed, the estimator's rests
  // are the new table's from that tick, its position moved by the change of the held duty's rest
  // (at rest held by d: the new table's rest of d), and curve(), rest_nm(), hold_duty() and every
  // later plan use it. `c` must outlive its use (until a later set_curve() has been taken, see
  // curve_pending()) and not change. One change at a time: queue_full while one is pending (or
  // the queue is full). Integer-only and wait-free in every context (no lock: the tick is the one
  // writer of the estimator).
  Reject set_curve(const Curve* c, std::uint8_t tag = 0) {
    if (curve_pending() || queue_.full()) return refuse_at_producer(Reject::queue_full);
    next_curve_ = c;  // published to the tick by the push (release); the tick reads it once
    curve_change_.store(1, std::memory_order_relaxed);
    Command cmd;
    cmd.kind = CommandKind::curve;
    cmd.tag = tag;
    (void)queue_.push(cmd);
    return Reject::none;
  }
  // Producer: a set_curve() the tick has not taken yet (installed or refused). Once false, curve()
  // is what the tick installed, and a table no longer current (nor pending) is free to change.
  bool curve_pending() const { return curve_change_.load(std::memory_order_acquire) != 0; }

  // Tick (before on_tick): queues the entries of a built-in sequence whose tick has come, in
  // order; one that finds the queue full waits for the next tick.
  void play_sequence(std::span<const TimedCommand> seq) {
    const std::uint32_t now = sched_.next_tick().raw();
    while (seq_next_ < seq.size() && seq[seq_next_].tick <= now && queue_.push(seq[seq_next_].command))
      ++seq_next_;
  }

  // Tick interrupt: every queued command (an e-stop or clear acts before the scheduler's tick,
  // so the estimator sees the duty the bridge really applied), one scheduler + estimator tick,
  // then a plan request (a snapshot) when a move came or a plan must be made again.
  void on_tick() {
    const std::uint32_t now = sched_.next_tick().raw();
    bool accepted = false;
    queue_.drain([&](const Command& c) { take(c, now, accepted); });
    const Duty applied = sched_.on_tick();
    est_.advance(applied);
    estimate_nm_.store(est_.state().x_nm, std::memory_order_relaxed);
    applied_q16_.store(applied.q16(), std::memory_order_relaxed);
    // A plan the scheduler dropped (late, or predicted along a playback that changed), or one
    // the main loop found outdated before planning it: again, from a new snapshot. (Not a
    // command the planner refused: that would only be refused again.)
    const std::uint32_t dropped = sched_.dropped_profiles();
    bool again = dropped != dropped_seen_;
    dropped_seen_ = dropped;
    if (resnap_.load(std::memory_order_relaxed) != 0) {
      resnap_.store(0, std::memory_order_relaxed);
      again = true;
    }
    if (accepted) {
      request_plan(false);
    } else if (again && current_valid_.load(std::memory_order_relaxed) != 0 &&
               failed_serial_.load(std::memory_order_relaxed) != serial_.load(std::memory_order_relaxed) &&
               !requests_.unread()) {
      request_plan(true);  // (a request still unread will be planned anyway)
    }
  }

  // Main loop: plans the latest request, and feeds the watchdog while the tick is alive.
  void poll() {
    if (requests_.take(request_slot_)) plan(requests_.slot(request_slot_));
    const std::uint32_t t = sched_.next_tick().raw();
    if (t != fed_tick_) {
      fed_tick_ = t;
      dog_.feed();
    }
  }

  // Main loop: the next refusal to report, oldest first; false when there is none.
  bool next_refusal(Refusal& out) { return tick_refusals_.pop(out) || main_refusals_.pop(out); }

  // Any context: every field is read from an atomic (fields written in different contexts are
  // not read as one consistent snapshot).
  Status status() const {
    Status st;
    st.fault = sched_.fault_reason();
    switch (sched_.state()) {
      case SchedulerState::idle: st.state = AppState::idle; break;
      case SchedulerState::waking: st.state = AppState::moving; break;
      case SchedulerState::fault: st.state = AppState::fault; break;
      case SchedulerState::running: st.state = sched_.in_hold() ? AppState::holding : AppState::moving; break;
    }
    // A latest command the main loop refused does not count: the target and the done flag are
    // those of the last one planned, which plays on.
    const std::uint32_t serial = serial_.load(std::memory_order_relaxed);
    const bool refused = failed_serial_.load(std::memory_order_relaxed) == serial;
    st.move_done =
        st.state == AppState::holding && current_valid_.load(std::memory_order_relaxed) != 0 &&
        sched_.active_command() == (refused ? planned_serial_.load(std::memory_order_relaxed) : serial);
    st.start_cause = start_cause_;
    const std::int32_t latest = target_nm_.load(std::memory_order_relaxed);
    st.target = PositionNm{
        refused || latest == kTargetOfPlan ? planned_target_nm_.load(std::memory_order_relaxed) : latest};
    st.estimate = PositionNm{estimate_nm_.load(std::memory_order_relaxed)};
    st.applied = Duty::from_q16(applied_q16_.load(std::memory_order_relaxed));
    st.tick = sched_.next_tick().raw();
    st.plans = plans_.load(std::memory_order_relaxed);
    st.rejected = rejected_.load(std::memory_order_relaxed);
    st.superseded = superseded_.load(std::memory_order_relaxed);
    st.last_reject = last_reject_.load(std::memory_order_relaxed);
    st.last_plan_error = last_plan_error_.load(std::memory_order_relaxed);
    st.late = sched_.late_profiles();
    st.outdated = sched_.outdated_profiles();
    st.refusals_lost = refusals_lost_.load(std::memory_order_relaxed);
    return st;
  }

  // Main loop: the profile last handed to the scheduler (for tools that report what played).
  const Profile& last_plan() const { return last_plan_; }
  TickStamp last_plan_start() const { return last_plan_start_; }
  const Model& model() const { return model_; }
  // Any context: the static curve installed (AppConfig::curve until a set_curve() is taken;
  // nullptr: the model's linear gain).
  const Curve* curve() const { return curve_.load(std::memory_order_acquire); }
  Duty limit() const { return sched_.limit(); }
  // Tick context (or with the tick stopped): the estimator's state.
  State estimate() const { return est_.state(); }
  const Sched& scheduler() const { return sched_; }

 private:
  struct Upload {
    std::uint32_t number = 0;
    Profile stages{};
  };
  // What the main loop needs to plan: the command, and the tick's snapshot when it came.
  struct PlanRequest {
    std::uint32_t serial = 0;  // of the command; its plan carries it back (PlanTag)
    bool again = false;        // the same command again: `command` is not filled in
    Command command{};
    TickStamp next{};   // the tick after the snapshot
    TickStamp start{};  // where the plan starts
    State state{};      // the estimate after the snapshot's tick
    PlaybackSnapshot playback{};
  };

  // Tick: one command.
  void take(const Command& c, std::uint32_t now, bool& accepted) {
    switch (c.kind) {
      case CommandKind::estop:
        sched_.fault(Fault::external);
        current_valid_.store(0, std::memory_order_relaxed);  // over: no plan of it starts again
        return;
      case CommandKind::clear_fault: sched_.clear_fault(); return;
      case CommandKind::curve: take_curve(c, now, accepted); return;
      case CommandKind::move:
      case CommandKind::play: break;
    }
    if (sched_.state_in_tick() == SchedulerState::fault) {
      refuse_at_tick(c.kind, c.tag, Reject::in_fault, now);
      return;
    }
    if (accepted)
      superseded_.store(superseded_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    accepted = true;
    requests_.writer_slot().command = c;  // published with the snapshot after the tick
    current_valid_.store(1, std::memory_order_relaxed);
    serial_.store(serial_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    // An uploaded profile's target (the rest of its hold) is known once the main loop has it.
    target_nm_.store(c.kind == CommandKind::move ? c.target.nm() : kTargetOfPlan, std::memory_order_relaxed);
  }

  // Tick: the curve set_curve() queued, installed at rest (see there) or refused.
  void take_curve(const Command& c, std::uint32_t now, bool accepted) {
    const SchedulerState st = sched_.state_in_tick();
    Reject why = Reject::none;
    if (st == SchedulerState::fault) {
      why = Reject::in_fault;
    } else if (accepted || requests_.unread() || !done_in_tick(st)) {
      why = Reject::not_at_rest;
    }
    if (why != Reject::none) {
      refuse_at_tick(c.kind, c.tag, why, now);
    } else {
      est_.set_curve(next_curve_);
      curve_.store(next_curve_, std::memory_order_release);
    }
    curve_change_.store(0, std::memory_order_release);
  }
  // Tick: nothing commanded since the start or an e-stop (bridge off), or the latest command's
  // plan (the last one planned when the main loop refused it) plays its hold.
  bool done_in_tick(SchedulerState st) const {
    if (current_valid_.load(std::memory_order_relaxed) == 0) return st == SchedulerState::idle;
    if (st != SchedulerState::running || !sched_.in_hold()) return false;
    const std::uint32_t serial = serial_.load(std::memory_order_relaxed);
    const bool refused = failed_serial_.load(std::memory_order_relaxed) == serial;
    return sched_.active_command() == (refused ? planned_serial_.load(std::memory_order_relaxed) : serial);
  }

  // Tick: the snapshot for the current command, published for the main loop (with the command
  // itself, which take() wrote, unless the command is one the main loop already has).
  void request_plan(bool again) {
    PlanRequest& r = requests_.writer_slot();
    r.serial = serial_.load(std::memory_order_relaxed);
    r.again = again;
    r.next = sched_.next_tick();
    r.state = est_.state();
    sched_.snapshot(r.playback);
    r.start = r.next + Ticks{r.playback.running ? lead_ : lead_and_wake_};
    requests_.publish();
  }

  // Main loop: builds the profile of a request from the state predicted at its start, and
  // submits it, or refuses it with the reason.
  void plan(const PlanRequest& req) {
    if (!req.again) {
      last_command_ = req.command;
      last_serial_ = req.serial;
    } else if (req.serial != last_serial_) {
      return;  // a request for a command this loop never saw (cannot happen: the tick checks)
    }
    const PlanRequest& r = req;
    const Command& command = last_command_;
    Playback playing;
    if (!sched_.resolve(r.playback, playing)) {
      resnap_.store(1, std::memory_order_relaxed);  // another profile started: a new snapshot
      return;
    }
    const Curve* curve = this->curve();  // once: the tick installs a new one only at rest
    const State at_start = predict(model_, r.state, playing,
                                   static_cast<std::uint32_t>(r.start.since(r.next)), sched_.limit(), curve);
    Profile profile;
    PositionNm target = command.target;
    if (command.kind == CommandKind::play) {
      const Upload* u = nullptr;
      while ((u = uploads_.front()) != nullptr && u->number < command.upload) uploads_.drop_front();
      if (u == nullptr || u->number != command.upload) {
        // Planned before (a replan): the stages are the last ones taken.
        if (last_upload_.number != command.upload) return refuse_in_main(r, Reject::invalid, PlanError{});
      } else {
        last_upload_ = *u;
        uploads_.drop_front();
      }
      profile = last_upload_.stages;
      const Duty hold = profile.hold_duty().clamped(sched_.limit());
      target = PositionNm{curve != nullptr ? curve->rest_nm(hold) : model_.rest_nm(hold)};
    } else {
      const auto built = build_move(command, at_start, curve);
      if (!built.ok()) return refuse_in_main(r, Reject::plan_failed, built.error());
      profile = built.value();
    }
    if (!sched_.submit(profile, r.start, r.playback.basis, PlanTag{r.serial, target}))
      return refuse_in_main(r, Reject::in_fault, PlanError{});
    last_plan_ = profile;
    last_plan_start_ = r.start;
    planned_target_nm_.store(target.nm(), std::memory_order_relaxed);
    planned_serial_.store(r.serial, std::memory_order_relaxed);
    plans_.store(plans_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }

  // Main loop: the profile of a move command, from the state at its start.
  Expected<Profile, PlanError> build_move(const Command& c, State at_start, const Curve* curve) const {
    using R = Expected<Profile, PlanError>;
    const Duty limit = sched_.limit();
    if (c.profile == MoveProfile::optimal) {
      planner::NoProbe probe;
      const auto p = plan_move(model_, curve, at_start, c.target, limit, probe);
      if (!p.ok()) return R::failure(p.error());
      return p.value().profile;
    }
    // The paper's kinds: the limit toward the target, with the caller's timings.
    const std::int64_t hold_q16 = hold_q16_of(c.target, curve);
    if (fx::abs64(hold_q16) >= limit.q16()) return R::failure(PlanError::target_not_holdable);
    const Duty hold = Duty::from_q16(static_cast<std::int32_t>(hold_q16));
    const Duty drive = c.target.nm() >= at_start.x_nm ? limit : -limit;
    switch (c.profile) {
      case MoveProfile::single: return single_stage(hold);
      case MoveProfile::dual: return dual_stage(drive, c.t1, hold);
      case MoveProfile::triple: return triple_stage(drive, c.t1, c.t2, hold);
      case MoveProfile::quadruple: return quadruple_stage(drive, c.t1, c.t2, c.t3, hold);
      case MoveProfile::optimal: break;
    }
    return R::failure(PlanError::duty_limit_invalid);
  }

  // The hold of a target before the limit's check: the curve's, or target / gain.
  std::int64_t hold_q16_of(PositionNm target, const Curve* curve) const {
    if (curve != nullptr) return curve->hold_q16(target.nm());
    return fx::div_round(std::int64_t{target.nm()} * Duty::kOne, model_.spec().gain_nm_per_duty);
  }

  void count_refusal(Reject why, PlanError e) {
    rejected_.fetch_add(1, std::memory_order_relaxed);
    last_reject_.store(why, std::memory_order_relaxed);
    last_plan_error_.store(e, std::memory_order_relaxed);
  }
  Reject refuse_at_producer(Reject why) {
    count_refusal(why, PlanError{});
    return why;
  }
  void refuse_at_tick(CommandKind k, std::uint8_t tag, Reject why, std::uint32_t now) {
    count_refusal(why, PlanError{});
    if (!tick_refusals_.push(Refusal{k, tag, why, PlanError{}, now}))
      refusals_lost_.fetch_add(1, std::memory_order_relaxed);
  }
  void refuse_in_main(const PlanRequest& r, Reject why, PlanError e) {
    failed_serial_.store(r.serial, std::memory_order_relaxed);
    count_refusal(why, e);
    if (!main_refusals_.push(Refusal{last_command_.kind, last_command_.tag, why, e, r.next.raw()}))
      refusals_lost_.fetch_add(1, std::memory_order_relaxed);
  }

  const Model& model_;
  Sched sched_;
  Estimator est_;
  Dog& dog_;
  const std::uint32_t lead_;
  const std::uint32_t lead_and_wake_;  // a start from idle waits for the driver too
  StartCause start_cause_ = StartCause::power_on;

  // Producer -> tick, producer -> main loop.
  CommandQueue<QueueSize> queue_;
  const Curve* next_curve_ = nullptr;          // set_curve()'s, read by the tick that takes it
  std::atomic<std::uint8_t> curve_change_{0};  // producer sets, the tick clears: one pending
  std::atomic<const Curve*> curve_;            // the tick writes (installs), any context reads
  SpscRing<Upload, 4> uploads_;
  std::uint32_t uploads_made_ = 0;  // producer
  std::size_t seq_next_ = 0;        // tick (sequence player)

  // Tick state.
  // Written by the tick only (atomic: status() reads them). A command is current: one to plan
  // again if its plan is dropped; its serial.
  std::atomic<std::uint8_t> current_valid_{0};  // a bool (atomic<bool> outlines at -Os)
  std::atomic<std::uint32_t> serial_{0};
  std::uint32_t dropped_seen_ = 0;
  Mailbox<PlanRequest, 3> requests_;  // tick -> main loop
  SpscRing<Refusal, 8> tick_refusals_;

  // Main loop state.
  std::uint8_t request_slot_ = Mailbox<PlanRequest, 3>::kReaderFirst;
  Command last_command_{};
  std::uint32_t last_serial_ = 0;
  Upload last_upload_{};
  Profile last_plan_{};
  TickStamp last_plan_start_{};
  SpscRing<Refusal, 8> main_refusals_;  // pushed and popped by the main loop only
  std::uint32_t fed_tick_ = 0;

  // Status, written by one context each (rejected_ and its reason by all three).
  std::atomic<std::int32_t> estimate_nm_{0};
  std::atomic<std::int32_t> applied_q16_{0};
  std::atomic<std::int32_t> target_nm_{0};
  std::atomic<std::uint32_t> plans_{0};
  std::atomic<std::uint32_t> rejected_{0};
  std::atomic<std::uint32_t> superseded_{0};
  std::atomic<Reject> last_reject_{Reject::none};
  std::atomic<PlanError> last_plan_error_{};
  std::atomic<std::uint32_t> refusals_lost_{0};
  std::atomic<std::uint32_t> failed_serial_{0};     // main loop -> tick: the last command refused there
  std::atomic<std::int32_t> planned_target_nm_{0};  // main loop: the last command planned
  // target_nm_ of a play command: the target is that of its plan (no position is this value:
  // |target| < 2^30 nm).
  static constexpr std::int32_t kTargetOfPlan = INT32_MIN;
  std::atomic<std::uint32_t> planned_serial_{0};
  std::atomic<std::uint8_t> resnap_{0};  // main loop -> tick: a snapshot was outdated
};

}  // namespace ldm
