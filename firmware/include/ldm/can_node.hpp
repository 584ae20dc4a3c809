// A CAN node: the protocol of can_protocol.hpp in front of the App, the same on every target
// (a board's CAN or serial-line interrupt and main loop, ldm-node's receive and main loops).
//
// Contexts. receive() runs where frames arrive (an interrupt, or the thread that reads the
// socket): it queues the frame, and an Estop for this node acts there at once (App::trip). The
// main loop's poll() does the rest: decodes and checks each frame, is the App's one command
// producer, answers (ParamValue, Status, Error), reports every refusal the App makes as an Error
// frame, sends the heartbeat and the periodic status, runs the command watchdog and watches the
// port's bus state. Time is the App's tick (no other clock).
//
// Every frame for this node (or the broadcast) is executed or answered with an Error frame that
// says why; a frame for another node is ignored. Nothing moves on a refused command.
//
// The calibration recording (Calibrate, RecordRead, RecordInfo, RecordExcitation, RecordScale;
// can_protocol.hpp has the protocol and the alignment of samples and duties) is a compile-time
// hook like the robust planner: the node's recorder (recorder.hpp), the boards' NullRecorder
// (answered unsupported, no room taken), a host node's Recorder<N> fed by the tick context's
// record_tick() from a hal::CurrentSense.
//
// The static curve's upload (Curve, CurveInfo; can_protocol.hpp): the node keeps two tables, 384
// bytes: the one the App may be using, and the other, which an upload fills in place (a point at
// a time, Curve::set_point) and App::set_curve() hands over once complete.
#pragma once

#include <array>
#include <atomic>
#include <concepts>
#include <cstdint>
#include <type_traits>

#include "ldm/app.hpp"
#include "ldm/can_protocol.hpp"
#include "ldm/command.hpp"
#include "ldm/curve.hpp"
#include "ldm/hal/can.hpp"
#include "ldm/hal/current_sense.hpp"
#include "ldm/mailbox.hpp"
#include "ldm/recorder.hpp"

namespace ldm::can {

// The parameters a node keeps, in the wire's units (kParams has their ranges).
struct NodeParams {
  std::int32_t omega_urad_s = 0;
  std::int32_t zeta_ppm = 0;
  std::int32_t gain_nm_per_duty = 0;
  std::int32_t duty_limit_pct_x100 = 0;
  std::int32_t tick_us = 0;
  std::int32_t watchdog_ms = kDefaultWatchdogMs;
  std::int32_t heartbeat_ms = kDefaultHeartbeatMs;
  std::int32_t status_ms = kDefaultStatusMs;
  std::int32_t node_id = 1;

  constexpr std::int32_t* field(Param p) {
    switch (p) {
      case Param::omega_urad_s: return &omega_urad_s;
      case Param::zeta_ppm: return &zeta_ppm;
      case Param::gain_nm_per_duty: return &gain_nm_per_duty;
      case Param::duty_limit_pct_x100: return &duty_limit_pct_x100;
      case Param::tick_us: return &tick_us;
      case Param::watchdog_ms: return &watchdog_ms;
      case Param::heartbeat_ms: return &heartbeat_ms;
      case Param::status_ms: return &status_ms;
      case Param::node_id: return &node_id;
      case Param::saved: break;
    }
    return nullptr;
  }
  constexpr std::int32_t get(Param p) const {
    switch (p) {
      case Param::omega_urad_s: return omega_urad_s;
      case Param::zeta_ppm: return zeta_ppm;
      case Param::gain_nm_per_duty: return gain_nm_per_duty;
      case Param::duty_limit_pct_x100: return duty_limit_pct_x100;
      case Param::tick_us: return tick_us;
      case Param::watchdog_ms: return watchdog_ms;
      case Param::heartbeat_ms: return heartbeat_ms;
      case Param::status_ms: return status_ms;
      case Param::node_id: return node_id;
      case Param::saved: break;
    }
    return 0;
  }
  // Every value within its range.
  constexpr bool valid() const {
    for (const ParamInfo& info : kParams) {
      const std::int32_t v = get(info.id);
      if (v < info.min || v > info.max) return false;
    }
    return true;
  }
  friend constexpr bool operator==(const NodeParams&, const NodeParams&) = default;
};

// Where SaveParams stores them: save() returns 0 on success, else a code of the store's own
// (sent as the Error's detail).
template <class S>
concept ParamStore = requires(S& s, const NodeParams& p) {
  { s.save(p) } -> std::same_as<std::uint16_t>;
};
// A board without storage: every save fails with code 1.
struct NoParamStore {
  static constexpr std::uint16_t kNotSupported = 1;
  std::uint16_t save(const NodeParams&) { return kNotSupported; }
};

// The robust profile (Move profile 5): a staged profile that settles every plant of an
// uncertainty set, from rest. Its planner is a compile-time hook: the boards' NullRobustPlanner
// answers Error unsupported (the LP behind it is far beyond a microcontroller), ldm-node and ldmd
// plan on the host (host/node's ThreadedRobustPlanner, on a worker thread). No heap, no virtual
// call: the node holds its planner by value.
//
// What the node asks: the App's calibration (its model and its static curve, if any) and limit,
// the rest it starts from, the target and the set (omega within +-omega_pct %, zeta within
// +-zeta_pct % of the calibration's).
struct RobustAsk {
  ModelSpec model{};
  // The App's static curve (App::curve(): AppConfig::curve or a table uploaded since), or nullptr.
  // Valid while the ask is pending (no table is installed meanwhile); a planner that reads it
  // later, after a cancel, copies it in ask().
  // With one, a position's duty is the curve's (its hold and the planner's map onto the model's
  // line, plan_on_curve), else position / gain.
  const Curve* curve = nullptr;
  Duty limit{};
  PositionNm start{};  // at rest here, held by the curve's duty for it, or start / gain
  PositionNm target{};
  std::uint8_t omega_pct = 0;  // 0..kMaxRobustPct
  std::uint8_t zeta_pct = 0;
};
// The answer: the profile to play (at most Profile::kCapacity stages, the last holding the
// target), or the refusal's Error reason and detail.
struct RobustAnswer {
  Profile profile{};
  Reason reason = Reason::none;
  std::uint16_t detail = 0;
};
enum class RobustState : std::uint8_t {
  planned,  // `profile` is the answer
  refused,  // `reason` and `detail` say why
  pending,  // not yet: the node asks collect() again on its next poll
};
// Main loop only (the node calls every member from its poll()). ask() starts a plan and may answer
// at once; it replaces an ask still pending, whose answer is then never given. collect() gives the
// latest ask's answer once there is one (pending until then); cancel() forgets the ask pending, if
// any. kSupported false: the node answers profile 5 with Error unsupported (detail 5) and never
// calls the others.
template <class P>
concept RobustPlanner = requires(P& p, const RobustAsk& ask, RobustAnswer& out) {
  { P::kSupported } -> std::convertible_to<bool>;
  { p.ask(ask, out) } -> std::same_as<RobustState>;
  { p.collect(out) } -> std::same_as<RobustState>;
  { p.cancel() } -> std::same_as<void>;
};
// The boards': no robust planner.
struct NullRobustPlanner {
  static constexpr bool kSupported = false;
  RobustState ask(const RobustAsk&, RobustAnswer& out) {
    out.reason = Reason::unsupported;
    out.detail = kRobustProfile;
    return RobustState::refused;
  }
  RobustState collect(RobustAnswer& out) { return ask(RobustAsk{}, out); }
  void cancel() {}
};
// The bridge-off rest (the safe state) counts as rest within this of 0.
inline constexpr std::int32_t kRestToleranceNm = 1000;

// The calibration recording's recorder (recorder.hpp): Recorder<N>, or NullRecorder (capacity 0:
// the node answers the recording's messages unsupported). Producer calls from the tick context
// (record_tick()), reads from the main loop.
template <class R>
concept CurrentRecorder = requires(R& r, const R& cr, std::uint16_t v, std::size_t k) {
  { R::kCapacity } -> std::convertible_to<std::size_t>;
  { r.arm(v, v) } -> std::same_as<bool>;
  { r.push(v) } -> std::same_as<bool>;
  { r.stop() } -> std::same_as<void>;
  { cr.progress() } -> std::same_as<RecorderProgress>;
  { cr.at(k) } -> std::same_as<std::uint16_t>;
};
// RecordData frames a poll sends at most (after every answer and periodic frame, while the port
// takes them): a read-out never crowds out the node's answers.
inline constexpr unsigned kRecordFramesPerPoll = 8;

struct NodeCounters {
  std::uint32_t received = 0;     // frames for this node or the broadcast
  std::uint32_t ignored = 0;      // frames for other nodes
  std::uint32_t rx_overruns = 0;  // frames lost because the receive ring was full
  std::uint32_t errors = 0;       // Error frames queued
  std::uint32_t tx_dropped = 0;   // frames not sent: the port and the node's own queue were full
  std::uint32_t heartbeats = 0;
  std::uint32_t watchdog_trips = 0;
};

// The heartbeat's fault codes are the scheduler's, and the node's two after them.
static_assert(static_cast<int>(FaultCode::estop) == static_cast<int>(Fault::external) &&
              static_cast<int>(FaultCode::cpu_fault) == static_cast<int>(Fault::cpu_fault) &&
              static_cast<int>(FaultCode::watchdog) == static_cast<int>(Fault::comm_timeout) &&
              static_cast<int>(FaultCode::bus_off) == static_cast<int>(Fault::bus_fault));

// Robust: the robust profile's planner (above). Rec: the calibration recording's recorder
// (above). RxSize: the receive ring (it holds RxSize - 1 frames between two polls).
template <class AppT, ParamStore Store, RobustPlanner Robust = NullRobustPlanner,
          CurrentRecorder Rec = NullRecorder, std::size_t RxSize = 16>
class Node {
  static constexpr bool kRecords = Rec::kCapacity != 0;
  // What a robust Move and a Calibrate need to know: whether a motion command went to the App
  // that its tick may not have taken yet.
  static constexpr bool kWatchesMotion = Robust::kSupported || kRecords;

 public:
  // `params` as loaded (or the board's defaults), valid() (the caller checks a loaded file); its
  // node_id is this node's until the next start, as are the calibration, the limit and the tick
  // (the App was built from them). A node id outside 1..63 is taken as 63 (never the broadcast).
  static constexpr std::size_t kRxCapacity = RxSize - 1;  // frames between two polls
  static constexpr std::size_t kRecordCapacity = Rec::kCapacity;

  // A node without a recorder.
  Node(AppT& app, const NodeParams& params, Store& store) requires(!kRecords)
      : Node(app, params, store, hal::CurrentScale{}, 0) {}
  // A node with a recorder: `scale` is that of the current sense whose codes record_tick() is given
  // (hal::CurrentSense::scale(), fixed for its life; RecordScale reports it). Before the tick runs
  // (the recording starts from the scheduler's playback as it is now).
  Node(AppT& app, const NodeParams& params, Store& store, const hal::CurrentScale& scale) requires(kRecords)
      : Node(app, params, store, scale, 0) {}

 private:
  Node(AppT& app, const NodeParams& params, Store& store, const hal::CurrentScale& scale, int)
      : app_{app},
        store_{store},
        params_{params},
        node_{static_cast<std::uint8_t>(params.node_id >= 1 && params.node_id <= kMaxNode ? params.node_id
                                                                                          : kMaxNode)},
        limit_centi_{
            static_cast<std::int32_t>(fx::div_round(std::int64_t{app.limit().q16()} * 10'000, Duty::kOne))} {
    const std::uint32_t now = app_.status().tick;
    last_valid_ = now;
    apply_periods(now);
    next_heartbeat_ = now;
    if constexpr (kRecords) {
      recording_.scale = scale;
      const Basis basis = app_.scheduler().basis();
      recording_.tick_playback = basis.playback;
      recording_.tick_epoch = basis.epoch;
    } else {
      (void)scale;
    }
  }

 public:
  std::uint8_t node_id() const { return node_; }
  const NodeParams& params() const { return params_; }  // main loop
  const NodeCounters& counters() const { return counters_; }
  Robust& robust_planner() { return robust_; }  // main loop
  // Main loop: a robust Move is being planned (accepted, not yet handed to the App).
  bool robust_pending() const {
    if constexpr (Robust::kSupported)
      return robust_state_.pending;
    else
      return false;
  }
  const Rec& recorder() const { return recorder_; }  // main loop (reader)

  // Tick context, once per tick right after the App's tick (app.on_tick()), when the node has a
  // recorder: this tick's sample, `sense.latest()`, the conversion the tick reads while the duty
  // the scheduler has just applied plays. The recording the main loop armed begins on the tick its
  // doublet's first stage started (that stage's duty applied: sample 0), and takes one sample a
  // tick until it is full; it stops early on the tick another profile starts, or in the fault state.
  template <hal::CurrentSense Sense>
  void record_tick(Sense& sense) noexcept {
    if constexpr (kRecords) {
      RecordingState& r = recording_;
      const auto& sched = app_.scheduler();
      const Basis basis = sched.basis();
      if (r.requests.take(r.request_slot)) {
        const RecordRequest& q = r.requests.slot(r.request_slot);
        // A withdrawal of a run already begun changes nothing: it ends as any run does. Otherwise
        // the run waits for its doublet; a fault since the last tick (the epoch then) kills it.
        if (q.samples != 0 || q.run != r.begun_run) {
          r.waiting = true;
          r.request_epoch = r.tick_epoch;
        }
      }
      const bool started = basis.playback != r.tick_playback;  // a profile started on this tick
      const bool faulted = sched.state_in_tick() == SchedulerState::fault;
      r.tick_playback = basis.playback;
      r.tick_epoch = basis.epoch;
      if (r.waiting) {
        const RecordRequest& q = r.requests.slot(r.request_slot);
        // A profile that starts while the run waits is its doublet, or one that replaced it; after
        // a fault the doublet never plays (the scheduler drops what was planned before it).
        const bool doublet = started && sched.playback().profile == q.doublet;
        if (q.samples == 0 || faulted || basis.epoch != r.request_epoch || (started && !doublet)) {
          (void)recorder_.arm(0, q.run);  // withdrawn, or it will not play: stopped, empty
          r.waiting = false;
        } else if (doublet) {
          (void)recorder_.arm(q.samples, q.run);
          r.begun_run = q.run;
          r.waiting = false;
        }
      } else if (started || faulted) {
        recorder_.stop();  // another profile, or the bridge off: the run ends
      }
      (void)recorder_.push(sense.latest());
    } else {
      (void)sense;
    }
  }

  // Receive context (one): a frame off the bus. For this node or the broadcast: queued for
  // poll(), and an Estop acts at once. Other nodes' frames are ignored.
  void receive(const CanFrame& f) {
    const std::uint8_t to = node_of(f.id);
    if (f.id > CanFrame::kMaxId || (to != node_ && to != kBroadcast)) {
      ignored_.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    // An e-stop is never refused: any data frame with its id, whatever its length.
    if (command_of(f.id) == static_cast<std::uint8_t>(Cmd::estop) && !f.remote) app_.trip(Fault::external);
    if (!rx_.push(f)) rx_overruns_.fetch_add(1, std::memory_order_relaxed);
  }

  // Main loop: every queued frame, then refusals, the watchdog, the bus, the heartbeat and
  // status; frames go out through `port` (kept for the next poll when it is full).
  template <hal::CanPort Port>
  void poll(Port& port) {
    CanFrame f;
    while (rx_.pop(f)) {
      handle(f);
      flush(port);  // answers go out as they come, so a burst needs no more room than the port's
    }
    if constexpr (Robust::kSupported) collect_robust();
    Refusal r;
    while (app_.next_refusal(r)) report(r);
    const ldm::Status st = app_.status();
    const std::uint32_t now = st.tick;
    if constexpr (kWatchesMotion) {
      if (!motion_unseen(st)) motion_.unseen = false;  // (not to wrap round to it)
    }
    watch_bus(port.bus_state());
    if (params_.watchdog_ms > 0 && st.state != AppState::fault &&
        static_cast<std::int32_t>(now - last_valid_) >= static_cast<std::int32_t>(watchdog_ticks_)) {
      ++counters_.watchdog_trips;
      app_.trip(Fault::comm_timeout);
      cancel_robust();
      submit_kind(CommandKind::estop, Cmd::estop);
      last_valid_ = now;
    }
    // The periodic frames: on their deadlines (no drift), at most one of each waiting for the
    // port (a newer one replaces it), sent after the answers.
    if (due(now, next_heartbeat_, heartbeat_ticks_)) {
      ++counters_.heartbeats;
      heartbeat_ = heartbeat(app_.status());
      heartbeat_waiting_ = true;
    }
    if (status_ticks_ != 0 && due(now, next_status_, status_ticks_)) {
      status_ = status_frame(st);
      status_waiting_ = true;
    }
    flush(port);
    if (tx_count_ == 0 && heartbeat_waiting_ && port.try_send(heartbeat_)) heartbeat_waiting_ = false;
    if (tx_count_ == 0 && status_waiting_ && port.try_send(status_)) status_waiting_ = false;
    if constexpr (kRecords) stream_record(port);
    counters_.received = received_;
    counters_.ignored = ignored_.load(std::memory_order_relaxed);
    counters_.rx_overruns = rx_overruns_.load(std::memory_order_relaxed);
  }

  // The heartbeat of a status (also for a remote frame). A robust Move being planned, or handed
  // to the App and not yet taken by its tick, is the latest accepted move: not done.
  CanFrame heartbeat(const ldm::Status& st) {
    Heartbeat hb;
    hb.state = node_state(st.state);
    hb.fault = static_cast<FaultCode>(st.fault);
    hb.move_done = st.move_done && !robust_unseen(st);
    hb.seq = seq_++;
    return encode(node_, hb);
  }
  CanFrame status_frame(const ldm::Status& st) const {
    Status s;
    s.position_um = um_of(st.estimate.nm());
    s.target_um = um_of(robust_unseen(st) ? robust_state_target() : st.target.nm());
    s.duty_pct_x100 =
        static_cast<std::int16_t>(fx::div_round(std::int64_t{st.applied.q16()} * 10'000, Duty::kOne));
    return encode(node_, s);
  }

  static constexpr NodeState node_state(AppState s) {
    switch (s) {
      case AppState::idle: return NodeState::safe;
      case AppState::holding: return NodeState::idle;
      case AppState::moving: return NodeState::moving;
      case AppState::fault: return NodeState::fault;
    }
    return NodeState::fault;
  }

 private:
  static constexpr std::int32_t um_of(std::int32_t nm) {
    return static_cast<std::int32_t>(fx::div_round(nm, 1000));
  }

  // A deadline passed: the next one a period later, or a period from now when it fell behind.
  static bool due(std::uint32_t now, std::uint32_t& next, std::uint32_t period) {
    if (static_cast<std::int32_t>(now - next) < 0) return false;
    next += period;
    if (static_cast<std::int32_t>(now - next) >= 0) next = now + period;
    return true;
  }
  // The periods from the parameters; a changed period counts from now.
  void apply_periods(std::uint32_t now) {
    watchdog_ticks_ = ticks_of_ms(params_.watchdog_ms);
    const std::uint32_t hb = ticks_of_ms(params_.heartbeat_ms);
    const std::uint32_t heartbeat = hb == 0 ? 1 : hb;
    const std::uint32_t s = ticks_of_ms(params_.status_ms);
    const std::uint32_t status = params_.status_ms > 0 && s == 0 ? 1 : s;
    if (heartbeat != heartbeat_ticks_) next_heartbeat_ = now + heartbeat;
    if (status != status_ticks_) next_status_ = now + status;
    heartbeat_ticks_ = heartbeat;
    status_ticks_ = status;
  }
  // Whole ticks nearest `ms` (ms <= 60,000: no overflow).
  std::uint32_t ticks_of_ms(std::int32_t ms) const {
    const std::uint32_t tick_us = app_.model().spec().tick_us;
    return (static_cast<std::uint32_t>(ms) * 1000u + tick_us / 2) / tick_us;
  }

  // The command's flags come from the table at compile time (take<T>), so an image carries
  // no table.
  void handle(const CanFrame& f) {
    ++received_;
    const std::uint8_t cmd = command_of(f.id);
    const bool broadcast = node_of(f.id) == kBroadcast;
    switch (static_cast<Cmd>(cmd)) {
      case Cmd::estop:
        if (f.remote) return error(Cmd::estop, Reason::unsupported, 0);
        last_valid_ = app_.status().tick;  // any length: the payload is ignored
        cancel_robust();
        return submit_kind(CommandKind::estop, Cmd::estop);
      case Cmd::clear_fault:
        return take<ClearFault>(f, broadcast, [&](const ClearFault&) {
          upload_.count = 0;
          cancel_robust();
          submit_kind(CommandKind::clear_fault, Cmd::clear_fault);
        });
      case Cmd::stop: return take<Stop>(f, broadcast, [&](const Stop&) { stop(); });
      case Cmd::move: return take<Move>(f, broadcast, [&](const Move& mv) { move(mv); });
      case Cmd::paper_times: return take<PaperTimes>(f, broadcast, [&](const PaperTimes& t) { times_ = t; });
      case Cmd::stages: return take<Stages>(f, broadcast, [&](const Stages& s) { stage(s); });
      case Cmd::get_param: return take<GetParam>(f, broadcast, [&](const GetParam& g) { get(g.param); });
      case Cmd::set_param: return take<SetParam>(f, broadcast, [&](const SetParam& s) { set(s); });
      case Cmd::save_params: return take<SaveParams>(f, broadcast, [&](const SaveParams&) { save(); });
      case Cmd::curve: return take<CurveEntry>(f, broadcast, [&](const CurveEntry& e) { curve_point(e); });
      case Cmd::calibrate:
      case Cmd::record_read:
        // Without a recorder: unsupported, whatever the frame (no decoding: a board's image keeps
        // its size, and the watchdog is not fed by a command the node cannot take).
        if constexpr (!kRecords) return error(cmd, Reason::unsupported, 0);
        if (static_cast<Cmd>(cmd) == Cmd::calibrate)
          return take<Calibrate>(f, broadcast, [&](const Calibrate& c) { calibrate(c); });
        return take<RecordRead>(f, broadcast, [&](const RecordRead& r) { record_read(r); });
      case Cmd::heartbeat:
      case Cmd::status:
      case Cmd::record_info:
      case Cmd::record_excitation:
      case Cmd::record_scale:
      case Cmd::curve_info:
        // Node-to-host messages: a remote frame asks for one.
        if (f.remote) return answer_remote(static_cast<Cmd>(cmd), broadcast);
        break;
      case Cmd::error:
      case Cmd::param_value:
      case Cmd::record_data: break;
    }
    return error(cmd, Reason::unknown_command, cmd);
  }

  // Checks a frame of a host-to-node command (not a remote frame; from the broadcast only if the
  // command is taken from it), decodes it (feeding the watchdog) and acts on it, or answers why
  // not.
  template <class T, class F>
  void take(const CanFrame& f, bool broadcast, F&& act) {
    constexpr Message m = message_of(T::kCmd);
    static_assert(m.sender == Sender::host);
    if (f.remote) return error(T::kCmd, Reason::unsupported, 0);
    if (broadcast && !m.broadcast) return error(T::kCmd, Reason::not_broadcast, 0);
    const Decoded<T> d = decode<T>(f);
    if (d.reason == Reason::wrong_length) return error(T::kCmd, d.reason, f.len);
    if (!d.ok()) return error(T::kCmd, d.reason, d.bad);
    last_valid_ = app_.status().tick;
    act(d.msg);
  }

  void submit_kind(CommandKind k, Cmd cmd) {
    Command c;
    c.kind = k;
    c.tag = static_cast<std::uint8_t>(cmd);
    submit(c);
  }
  void submit(const Command& c) {
    const Reject r = app_.submit(c);
    if (r != Reject::none) return error(c.tag, reason_of(r, PlanError{}), 0);
    if (c.kind == CommandKind::move) moved(static_cast<Cmd>(c.tag));
  }
  // A motion command (a move, a stop, a staged profile, a doublet) went to the App: it replaces a
  // robust Move still being planned and withdraws a recording whose doublet has not started (the
  // App may never play that one now), and until the App's tick has taken it the App's status
  // still shows the rest before it (a robust Move or a Calibrate then is not from rest).
  void moved(Cmd cmd) {
    if constexpr (Robust::kSupported) cancel_robust();
    if constexpr (kRecords) {
      if (cmd != Cmd::calibrate) withdraw_run();
    } else {
      (void)cmd;
    }
    if constexpr (kWatchesMotion) {
      motion_.tick = app_.status().tick;  // read after the submission
      motion_.unseen = true;
    }
  }
  void cancel_robust() {
    if constexpr (Robust::kSupported) {
      if (robust_state_.pending) robust_.cancel();
      robust_state_.pending = false;
    }
  }

  // The nearest holdable position: |hold| < limit (the rests of the duties just inside it, by the
  // App's calibration: the curve's, which need not be symmetric, or the model's gain).
  std::int32_t holdable(std::int64_t nm) const {
    const std::int32_t inside = app_.limit().q16() - 1;
    const std::int64_t high = app_.rest_nm(Duty::from_q16(inside));
    const std::int64_t low = app_.rest_nm(Duty::from_q16(-inside));
    return static_cast<std::int32_t>(nm > high ? high : nm < low ? low : nm);
  }
  void stop() {
    Command c;
    c.kind = CommandKind::move;
    c.tag = static_cast<std::uint8_t>(Cmd::stop);
    c.target = PositionNm{holdable(app_.status().estimate.nm())};
    submit(c);
  }

  Ticks ticks_of_us(std::uint32_t us) const {
    const std::uint32_t tick_us = app_.model().spec().tick_us;
    return Ticks{static_cast<std::uint32_t>(fx::udiv64(std::uint64_t{us} + tick_us / 2, tick_us))};
  }

  void move(const Move& mv) {
    if (mv.profile == kRobustProfile) return robust(mv);
    // The robust profile's fields are 0 for the other kinds (detail: the field's index).
    if (mv.robust_omega_pct != 0) return error(Cmd::move, Reason::out_of_range, 2);
    if (mv.robust_zeta_pct != 0) return error(Cmd::move, Reason::out_of_range, 3);
    Command c;
    c.kind = CommandKind::move;
    c.tag = static_cast<std::uint8_t>(Cmd::move);
    c.profile = static_cast<MoveProfile>(mv.profile);
    c.target = PositionNm{mv.target_um * 1000};
    // The paper's kinds take their times from the last PaperTimes: each one the kind uses must
    // be at least a tick (detail 256 + the time's index when not).
    const std::uint32_t times[3] = {times_.t1_us, times_.t2_us, times_.t3_us};
    Ticks* const fields[3] = {&c.t1, &c.t2, &c.t3};
    const unsigned used = mv.profile >= 2 ? mv.profile - 1u : 0u;
    for (unsigned i = 0; i < used; ++i) {
      *fields[i] = ticks_of_us(times[i]);
      if (fields[i]->count() == 0)
        return error(Cmd::move, Reason::out_of_range, static_cast<std::uint16_t>(256 + i));
    }
    submit(c);
  }

  void stage(const Stages& s) {
    if (s.index == 0) {
      if (upload_.count != 0) error(Cmd::stages, Reason::profile_incomplete, upload_.next);  // the old one
      upload_ = Upload{};
      upload_.count = s.count;
    } else if (upload_.count == 0 || s.index != upload_.next || s.count != upload_.count) {
      const std::uint16_t expected = upload_.count == 0 ? 0 : upload_.next;
      upload_.count = 0;
      return error(Cmd::stages, Reason::profile_incomplete, expected);
    }
    const bool last = s.index + 1 == s.count;
    // Within the limit as the node reports it (duty_limit_pct_x100, rounded to 0.01 %), then
    // clamped to the limit the scheduler holds.
    const Duty duty = Duty::from_centi_pct(s.duty_pct_x100).clamped(app_.limit());
    const Ticks length = last ? Ticks{0} : ticks_of_us(s.duration_us);
    if ((s.duty_pct_x100 < 0 ? -s.duty_pct_x100 : s.duty_pct_x100) > limit_centi_) {
      upload_.count = 0;
      return error(Cmd::stages, Reason::out_of_range, 2);
    }
    if (!last && length.count() == 0) {
      upload_.count = 0;
      return error(Cmd::stages, Reason::out_of_range, 3);
    }
    (void)upload_.profile.push(duty, length);
    ++upload_.next;
    if (!last) return;
    upload_.count = 0;
    (void)play(upload_.profile, Cmd::stages);
  }
  // A staged profile to the App as a whole (an upload, or a robust Move's plan); false when the
  // App refused it (the Error is sent).
  bool play(const Profile& p, Cmd cmd) {
    const Reject r = app_.submit_play(p, static_cast<std::uint8_t>(cmd));
    if (r != Reject::none) {
      error(cmd, reason_of(r, PlanError{}), 0);
      return false;
    }
    moved(cmd);
    return true;
  }

  // Profile 5: checked here (the fault latch, a holdable target, a start at rest), then asked of
  // the planner; its answer is played (or refused) by collect_robust() once there is one.
  void robust(const Move& mv) {
    if constexpr (!Robust::kSupported) {
      return error(Cmd::move, Reason::unsupported, kRobustProfile);
    } else {
      const ldm::Status st = app_.status();
      if (st.state == AppState::fault) return error(Cmd::move, Reason::faulted, 0);
      const Model& m = app_.model();
      const PositionNm target{mv.target_um * 1000};
      // The hold every move to the target plans (the curve's, or target / gain).
      if (!app_.hold_duty(target).ok())
        return error(Cmd::move, Reason::not_holdable,
                     static_cast<std::uint16_t>(PlanError::target_not_holdable));
      // A robust Move still being planned has not moved anything: the new one replaces it from the
      // same rest.
      PositionNm start{};
      Duty held{};
      if (!at_rest(st, start, held)) return error(Cmd::move, Reason::busy, kBusyNotAtRest);
      RobustAsk ask;
      ask.model = m.spec();
      ask.curve = app_.curve();
      ask.limit = app_.limit();
      ask.start = start;
      ask.target = target;
      ask.omega_pct = mv.robust_omega_pct;
      ask.zeta_pct = mv.robust_zeta_pct;
      RobustAnswer answer;
      robust_state_.pending = true;  // (ask() replaces the one pending, if any)
      robust_state_.target_nm = target.nm();
      robust_state_.handed_over = false;
      answer_robust(robust_.ask(ask, answer), answer);
    }
  }
  // Main loop: the planner's answer, when there is one.
  void collect_robust() {
    if constexpr (Robust::kSupported) {
      if (!robust_state_.pending) return;
      RobustAnswer answer;
      answer_robust(robust_.collect(answer), answer);
    }
  }
  void answer_robust(RobustState state, const RobustAnswer& answer) {
    if constexpr (Robust::kSupported) {
      if (state == RobustState::pending) return;
      robust_state_.pending = false;
      if (state == RobustState::refused) return error(Cmd::move, answer.reason, answer.detail);
      if (answer.profile.empty()) return error(Cmd::move, Reason::plan_failed, kRobustPlannerFailed);
      robust_state_.handed_over = play(answer.profile, Cmd::move);  // (moved() stamped the tick)
    }
  }
  // At rest: holding a finished move (at the rest of its hold, `start`, with its duty, `held`), or
  // the bridge off at the spring's rest (0, held by 0); and no motion command handed to the App
  // that its tick may not have taken yet (the status would not show it).
  bool at_rest(const ldm::Status& st, PositionNm& start, Duty& held) const {
    if (motion_unseen(st)) return false;
    if (st.state == AppState::holding && st.move_done) {
      start = st.target;
      held = st.applied;  // the hold stage's duty, as the scheduler applies it
      return true;
    }
    if (st.state == AppState::idle && st.estimate.nm() <= kRestToleranceNm &&
        st.estimate.nm() >= -kRestToleranceNm) {
      start = PositionNm{0};
      held = Duty{};
      return true;
    }
    return false;
  }
  // A motion command the App's tick may not have taken yet. The tick read after the submission
  // is T: the tick that ends at T + 1 may have drained its queue before the submission, the one
  // after it has taken the command (its serial is stored before the tick count moves on).
  bool motion_unseen(const ldm::Status& st) const {
    if constexpr (kWatchesMotion)
      return motion_.unseen && st.tick - motion_.tick < 2;
    else
      return false;
  }
  // A robust Move the App's status does not show yet: being planned, or handed over and not yet
  // taken by the App's tick.
  bool robust_unseen(const ldm::Status& st) const {
    if constexpr (Robust::kSupported)
      return robust_state_.pending || (robust_state_.handed_over && motion_unseen(st));
    else
      return false;
  }
  std::int32_t robust_state_target() const {
    if constexpr (Robust::kSupported)
      return robust_state_.target_nm;
    else
      return 0;
  }

  void get(std::uint16_t id) {
    ParamLimits p;
    if (!param_limits(id, p)) return error(Cmd::get_param, Reason::unknown_param, id);
    send(encode(node_, ParamValue{id, params_.get(p.id)}));
  }
  void set(const SetParam& s) {
    ParamLimits p;
    if (!param_limits(s.param, p)) return error(Cmd::set_param, Reason::unknown_param, s.param);
    if (s.value < p.min || s.value > p.max) return error(Cmd::set_param, Reason::out_of_range, 1);
    *params_.field(p.id) = s.value;
    if (p.applies_now) apply_periods(app_.status().tick);
    send(encode(node_, ParamValue{s.param, s.value}));
  }
  // A store that keeps the static curve too (ldm-node's and ldmd's file) is given the installed one.
  void save() {
    std::uint16_t code = 0;
    if constexpr (requires(Store & s, const NodeParams& p, const Curve* c) {
                    { s.save(p, c) } -> std::same_as<std::uint16_t>;
                  })
      code = store_.save(params_, app_.curve());
    else
      code = store_.save(params_);
    if (code != 0) return error(Cmd::save_params, Reason::save_failed, code);
    send(encode(node_, ParamValue{0, 0}));
  }

  void answer_remote(Cmd cmd, bool broadcast) {
    if (broadcast) return error(static_cast<std::uint8_t>(cmd), Reason::not_broadcast, 0);
    const bool record = cmd == Cmd::record_info || cmd == Cmd::record_excitation || cmd == Cmd::record_scale;
    if constexpr (!kRecords) {
      if (record) return error(cmd, Reason::unsupported, 0);
    }
    const ldm::Status st = app_.status();
    last_valid_ = st.tick;  // a host that asks is alive: the watchdog is fed
    if constexpr (kRecords) {
      if (record) return send(record_frame(cmd));
    }
    if (cmd == Cmd::curve_info) return send(curve_info_frame());
    send(cmd == Cmd::status ? status_frame(st) : heartbeat(st));
  }

  // ---- the static curve's upload (main loop) ----

  // One point of a table, in order (as Stages): the table checked on its last point, then
  // installed from rest; index 0 count 0 clears the table.
  // The points go straight into the table the App does not use (both are in use only while a
  // table handed over is pending: then busy, detail 0, and the upload does not begin).
  void curve_point(const CurveEntry& e) {
    CurveUpload& u = curve_upload_;
    if (e.index == 0) {
      if (u.count != 0) error(Cmd::curve, Reason::profile_incomplete, u.next);  // the old one
      u.count = 0;
      if (app_.curve_pending()) return error(Cmd::curve, Reason::busy, 0);
      if (e.count == 0) return install_curve(nullptr);
      u.count = e.count;
      u.next = 0;
      u.table = app_.curve() == &curves_[0] ? &curves_[1] : &curves_[0];
    } else if (u.count == 0 || e.index != u.next || e.count != u.count) {
      const std::uint16_t expected = u.count == 0 ? 0 : u.next;
      u.count = 0;
      return error(Cmd::curve, Reason::profile_incomplete, expected);
    }
    u.table->set_point(u.next, CurvePoint{Duty::from_q16(e.duty_q16), PositionNm{e.rest_nm}});
    ++u.next;
    if (u.next < u.count) return;
    u.count = 0;
    CurveError rule{};
    std::size_t bad = 0;
    if (!u.table->complete(u.next, rule, bad))
      return error(Cmd::curve, Reason::out_of_range,
                   static_cast<std::uint16_t>(kCurveRuleDetail * (static_cast<unsigned>(rule) + 1u) + bad));
    install_curve(u.table);
  }
  // From rest (idle with the latest move done, or safe; no motion command or robust Move
  // pending), the table (nullptr: none) to the App; its tick checks the rest again (a refusal
  // there comes back as the Error busy kBusyNotAtRest).
  void install_curve(const Curve* table) {
    const ldm::Status st = app_.status();
    if (st.state == AppState::fault) return error(Cmd::curve, Reason::faulted, 0);
    const bool rest = (st.state == AppState::holding && st.move_done) || st.state == AppState::idle;
    if (!rest || motion_unseen(st) || robust_unseen(st))
      return error(Cmd::curve, Reason::busy, kBusyNotAtRest);
    const Reject r = app_.set_curve(table, static_cast<std::uint8_t>(Cmd::curve));
    if (r != Reject::none) error(Cmd::curve, reason_of(r, PlanError{}), 0);
  }
  CanFrame curve_info_frame() const {
    CurveInfo info;
    info.pending = app_.curve_pending();  // first: once not pending, curve() is what was installed
    const Curve* c = app_.curve();
    info.count = static_cast<std::uint8_t>(c != nullptr ? c->size() : 0);
    info.checksum = curve_checksum(c);
    return encode(node_, info);
  }

  // ---- the calibration recording (main loop) ----

  // The latest run's state, and the samples it has recorded (readable) so far.
  RecordState run_state(std::uint16_t& count) const {
    count = 0;
    if constexpr (kRecords) {
      if (recording_.run == 0) return RecordState::none;
      const RecorderProgress p = recorder_.progress();
      if (p.run != recording_.run) return RecordState::armed;  // the tick has not begun it
      count = p.count;
      switch (p.state) {
        case RecorderState::recording: return RecordState::recording;
        case RecorderState::full: return RecordState::done;
        case RecorderState::stopped: return RecordState::stopped;
      }
    }
    return RecordState::none;
  }
  CanFrame record_frame(Cmd cmd) const {
    if constexpr (kRecords) {
      const RecordingState& r = recording_;
      if (cmd == Cmd::record_info) {
        RecordInfo info;
        info.state = run_state(info.count);
        info.samples = r.run == 0 ? 0 : r.samples;
        info.capacity = static_cast<std::uint16_t>(Rec::kCapacity);
        return encode(node_, info);
      }
      if (cmd == Cmd::record_excitation) {
        RecordExcitation e = r.excitation;
        e.tick_us = static_cast<std::uint16_t>(app_.model().spec().tick_us);
        return encode(node_, e);
      }
      return encode(
          node_, RecordScale{r.scale.bits, r.scale.zero_code, static_cast<std::uint32_t>(r.scale.span_ma)});
    } else {
      (void)cmd;
      return CanFrame{};
    }
  }

  // From rest: the doublet as an uploaded profile (+D for T ticks, -D for T ticks, then the held
  // duty, which holds), and the run that records it, handed to the tick (a Mailbox) before the
  // App has the profile, so the tick knows the run when the doublet starts.
  void calibrate(const Calibrate& c) {
    if constexpr (!kRecords) {
      (void)c;
      return error(Cmd::calibrate, Reason::unsupported, 0);
    } else {
      const ldm::Status st = app_.status();
      if (st.state == AppState::fault) return error(Cmd::calibrate, Reason::faulted, 0);
      // Within the limit as the node reports it (as a stage's duty), then clamped to the limit the
      // scheduler holds.
      if ((c.duty_pct_x100 < 0 ? -c.duty_pct_x100 : c.duty_pct_x100) > limit_centi_)
        return error(Cmd::calibrate, Reason::out_of_range, 0);
      if (c.samples > Rec::kCapacity) return error(Cmd::calibrate, Reason::out_of_range, 2);
      std::uint16_t count = 0;
      const RecordState state = run_state(count);
      if (state == RecordState::armed || state == RecordState::recording)
        return error(Cmd::calibrate, Reason::busy, kBusyRecording);
      PositionNm start{};
      Duty held{};
      if (robust_unseen(st) || !at_rest(st, start, held))
        return error(Cmd::calibrate, Reason::busy, kBusyNotAtRest);
      const Duty d = Duty::from_centi_pct(c.duty_pct_x100).clamped(app_.limit());
      Profile doublet;
      (void)doublet.push(d, Ticks{c.doublet_ticks});
      (void)doublet.push(-d, Ticks{c.doublet_ticks});
      (void)doublet.push(held, Ticks{0});
      RecordingState& r = recording_;
      r.run = static_cast<std::uint16_t>(r.run == Rec::kRunMask ? 1 : r.run + 1);
      r.samples = c.samples;
      r.excitation = RecordExcitation{c.duty_pct_x100, c.doublet_ticks, centi_of(held), 0};
      r.stream_next = r.stream_end = 0;  // a read-out of the last run ends (its samples are going)
      RecordRequest& q = r.requests.writer_slot();
      q.run = r.run;
      q.samples = c.samples;
      q.doublet = doublet;
      r.requests.publish();
      if (!play(doublet, Cmd::calibrate)) withdraw_run();
    }
  }
  // The latest run, if its doublet has not started: it never will (the App refused it, or a later
  // motion command went to the App); the tick ends it, empty. Harmless for a run already begun.
  void withdraw_run() {
    if constexpr (kRecords) {
      std::uint16_t count = 0;
      if (run_state(count) != RecordState::armed) return;
      RecordRequest& q = recording_.requests.writer_slot();
      q.run = recording_.run;
      q.samples = 0;
      recording_.requests.publish();
    }
  }
  // Streams RecordData frames of samples [index, index + 3 x frames), up to those recorded now.
  void record_read(const RecordRead& rr) {
    if constexpr (!kRecords) {
      (void)rr;
      return error(Cmd::record_read, Reason::unsupported, 0);
    } else {
      std::uint16_t count = 0;
      (void)run_state(count);
      if (rr.index >= count) return error(Cmd::record_read, Reason::out_of_range, 0);
      const std::uint32_t end = std::uint32_t{rr.index} + kRecordCodesPerFrame * rr.frames;
      recording_.stream_next = rr.index;
      recording_.stream_end = end < count ? end : count;
    }
  }
  // After every answer and periodic frame: the read-out's next frames, while the port takes them.
  template <class Port>
  void stream_record(Port& port) {
    if constexpr (kRecords) {
      RecordingState& r = recording_;
      for (unsigned i = 0; i < kRecordFramesPerPoll && r.stream_next < r.stream_end && tx_count_ == 0; ++i) {
        RecordData d;
        d.index = static_cast<std::uint16_t>(r.stream_next);
        for (unsigned k = 0; k < kRecordCodesPerFrame; ++k) {
          const std::uint32_t at = r.stream_next + k;
          d.codes[k] = at < r.stream_end ? recorder_.at(at) : std::uint16_t{0};
        }
        if (!port.try_send(encode(node_, d))) break;
        r.stream_next += kRecordCodesPerFrame;
      }
    } else {
      (void)port;
    }
  }
  static constexpr std::int16_t centi_of(Duty d) {
    return static_cast<std::int16_t>(fx::div_round(std::int64_t{d.q16()} * 10'000, Duty::kOne));
  }

  static constexpr Reason reason_of(Reject r, PlanError e) {
    switch (r) {
      case Reject::none: return Reason::none;
      case Reject::queue_full: return Reason::busy;
      case Reject::in_fault: return Reason::faulted;
      case Reject::plan_failed:
        return e == PlanError::target_not_holdable ? Reason::not_holdable : Reason::plan_failed;
      case Reject::invalid: return Reason::profile_incomplete;
      case Reject::not_at_rest: return Reason::busy;
    }
    return Reason::plan_failed;
  }
  void report(const Refusal& r) {
    if (kRecords && r.tag == static_cast<std::uint8_t>(Cmd::calibrate)) withdraw_run();  // never plays
    error(r.tag, reason_of(r.reason, r.plan_error),
          r.reason == Reject::plan_failed   ? static_cast<std::uint16_t>(r.plan_error)
          : r.reason == Reject::not_at_rest ? kBusyNotAtRest
                                            : std::uint16_t{0});
  }

  void watch_bus(hal::CanBusState s) {
    const bool failed = s == hal::CanBusState::bus_off || s == hal::CanBusState::gone;
    if (failed && !bus_failed_) {
      app_.trip(Fault::bus_fault);
      cancel_robust();
      submit_kind(CommandKind::estop, Cmd::estop);
    }
    bus_failed_ = failed;
  }

  void error(Cmd cmd, Reason why, std::uint16_t detail) {
    error(static_cast<std::uint8_t>(cmd), why, detail);
  }
  void error(std::uint8_t cmd, Reason why, std::uint16_t detail) {
    ++counters_.errors;
    send(encode(node_, Error{cmd, why, detail}));
  }

  // The node's transmit queue, in front of the port's.
  void send(const CanFrame& f) {
    if (tx_count_ == tx_.size()) {
      ++counters_.tx_dropped;
      return;
    }
    tx_[(tx_head_ + tx_count_) % tx_.size()] = f;
    ++tx_count_;
  }
  template <class Port>
  void flush(Port& port) {
    while (tx_count_ != 0 && port.try_send(tx_[tx_head_])) {
      tx_head_ = static_cast<std::uint8_t>((tx_head_ + 1) % tx_.size());
      --tx_count_;
    }
  }

  struct Upload {
    Profile profile{};
    std::uint8_t count = 0;  // 0: none in progress
    std::uint8_t next = 0;
  };
  struct CurveUpload {
    Curve* table = nullptr;  // the one of curves_ being filled
    std::uint8_t count = 0;  // 0: none in progress
    std::uint8_t next = 0;
  };
  // A robust Move under way to the App (main loop), when the node has a robust planner.
  struct RobustProgress {
    bool pending = false;        // asked, no answer yet
    bool handed_over = false;    // its profile went to the App (at motion_.tick)
    std::int32_t target_nm = 0;  // the robust Move's
  };
  struct NoRobustProgress {};
  // The last motion command to the App (main loop), when a robust Move or a Calibrate needs it.
  struct MotionWatch {
    bool unseen = false;
    std::uint32_t tick = 0;  // the App's tick read after it went to the App
  };
  struct NoMotionWatch {};
  // The calibration recording, when the node has a recorder.
  struct RecordRequest {
    std::uint16_t run = 0;
    std::uint16_t samples = 0;  // 0: the run is withdrawn
    Profile doublet{};          // what the scheduler plays when it starts
  };
  struct RecordingState {
    // Main loop.
    hal::CurrentScale scale{};
    std::uint16_t run = 0;  // the latest Calibrate's, 1..kRunMask (0: none since start)
    std::uint16_t samples = 0;
    RecordExcitation excitation{};                  // (tick_us filled in when sent)
    std::uint32_t stream_next = 0, stream_end = 0;  // a RecordRead's samples still to send
    // Main loop -> tick.
    Mailbox<RecordRequest, 3> requests;
    // Tick.
    std::uint8_t request_slot = Mailbox<RecordRequest, 3>::kReaderFirst;
    bool waiting = false;  // a run waits for its doublet to start
    std::uint16_t begun_run = 0;
    std::uint32_t tick_playback = 0;  // the scheduler's playback and fault epoch at the last tick
    std::uint32_t tick_epoch = 0;
    std::uint32_t request_epoch = 0;  // the epoch before the tick that took the waiting run
  };
  struct NoRecordingState {};

  AppT& app_;
  Store& store_;
  NodeParams params_;
  const std::uint8_t node_;
  const std::int32_t limit_centi_;  // the running limit in 0.01 %
  std::uint32_t watchdog_ticks_ = 0, heartbeat_ticks_ = 0, status_ticks_ = 0;
  std::uint32_t last_valid_ = 0, next_heartbeat_ = 0, next_status_ = 0;
  std::uint8_t seq_ = 0;
  bool bus_failed_ = false;
  PaperTimes times_{};
  CanFrame heartbeat_{}, status_{};
  bool heartbeat_waiting_ = false, status_waiting_ = false;
  Upload upload_{};
  CurveUpload curve_upload_{};
  std::array<Curve, 2> curves_{};  // the uploaded tables: the App uses at most one of them
  [[no_unique_address]] Robust robust_{};
  [[no_unique_address]] std::conditional_t<Robust::kSupported, RobustProgress, NoRobustProgress>
      robust_state_{};
  [[no_unique_address]] std::conditional_t<kWatchesMotion, MotionWatch, NoMotionWatch> motion_{};
  [[no_unique_address]] Rec recorder_{};  // producer: the tick (record_tick()); reader: the main loop
  [[no_unique_address]] std::conditional_t<kRecords, RecordingState, NoRecordingState> recording_{};
  NodeCounters counters_{};
  std::uint32_t received_ = 0;

  // Receive context -> main loop.
  SpscRing<CanFrame, RxSize> rx_;
  std::atomic<std::uint32_t> ignored_{0};
  std::atomic<std::uint32_t> rx_overruns_{0};

  // Main loop.
  std::array<CanFrame, 16> tx_{};
  std::uint8_t tx_head_ = 0;
  std::uint8_t tx_count_ = 0;
};

}  // namespace ldm::can
