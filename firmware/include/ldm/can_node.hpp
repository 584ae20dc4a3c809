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
#pragma once

#include <array>
#include <atomic>
#include <concepts>
#include <cstdint>
#include <type_traits>

#include "ldm/app.hpp"
#include "ldm/can_protocol.hpp"
#include "ldm/command.hpp"
#include "ldm/hal/can.hpp"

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
// What the node asks: the App's calibration and limit, the rest it starts from, the target and the
// set (omega within +-omega_pct %, zeta within +-zeta_pct % of the calibration's).
struct RobustAsk {
  ModelSpec model{};
  Duty limit{};
  PositionNm start{};  // at rest here, held by start / gain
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

// Robust: the robust profile's planner (above). RxSize: the receive ring (it holds RxSize - 1
// frames between two polls).
template <class AppT, ParamStore Store, RobustPlanner Robust = NullRobustPlanner, std::size_t RxSize = 16>
class Node {
 public:
  // `params` as loaded (or the board's defaults), valid() (the caller checks a loaded file); its
  // node_id is this node's until the next start, as are the calibration, the limit and the tick
  // (the App was built from them). A node id outside 1..63 is taken as 63 (never the broadcast).
  static constexpr std::size_t kRxCapacity = RxSize - 1;  // frames between two polls

  Node(AppT& app, const NodeParams& params, Store& store)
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
  }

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
    if constexpr (Robust::kSupported) {
      if (!motion_unseen(st)) robust_state_.motion_unseen = false;  // (not to wrap round to it)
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
      case Cmd::heartbeat:
      case Cmd::status:
        // Node-to-host messages: a remote frame asks for one.
        if (f.remote) return answer_remote(static_cast<Cmd>(cmd), broadcast);
        break;
      case Cmd::error:
      case Cmd::param_value: break;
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
    if (c.kind == CommandKind::move) moved();
  }
  // A motion command (a move, a stop, a staged profile) went to the App: it replaces a robust
  // Move still being planned, and until the App's tick has taken it the App's status still shows
  // the rest before it (a robust Move then is not from rest).
  void moved() {
    if constexpr (Robust::kSupported) {
      cancel_robust();
      robust_state_.motion_tick = app_.status().tick;  // read after the submission
      robust_state_.motion_unseen = true;
    }
  }
  void cancel_robust() {
    if constexpr (Robust::kSupported) {
      if (robust_state_.pending) robust_.cancel();
      robust_state_.pending = false;
    }
  }

  // The nearest holdable position: |hold| < limit.
  std::int32_t holdable(std::int64_t nm) const {
    const Model& m = app_.model();
    const std::int64_t edge = m.rest_nm(Duty::from_q16(app_.limit().q16() - 1));
    return static_cast<std::int32_t>(nm > edge ? edge : nm < -edge ? -edge : nm);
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
    moved();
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
      const std::int64_t hold_q16 =
          fx::div_round(std::int64_t{target.nm()} * Duty::kOne, m.spec().gain_nm_per_duty);
      if (fx::abs64(hold_q16) >= app_.limit().q16())
        return error(Cmd::move, Reason::not_holdable,
                     static_cast<std::uint16_t>(PlanError::target_not_holdable));
      // At rest: holding a finished move (at the rest of its hold), or the bridge off at the
      // spring's rest (0); and no motion command handed to the App that its tick may not have
      // taken yet (the status would not show it). A robust Move still being planned has not
      // moved anything: the new one replaces it from the same rest.
      PositionNm start{};
      if (motion_unseen(st)) {
        return error(Cmd::move, Reason::busy, kBusyNotAtRest);
      } else if (st.state == AppState::holding && st.move_done) {
        start = st.target;
      } else if (st.state == AppState::idle && st.estimate.nm() <= kRestToleranceNm &&
                 st.estimate.nm() >= -kRestToleranceNm) {
        start = PositionNm{0};
      } else {
        return error(Cmd::move, Reason::busy, kBusyNotAtRest);
      }
      RobustAsk ask;
      ask.model = m.spec();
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
  // A motion command the App's tick may not have taken yet. The tick read after the submission
  // is T: the tick that ends at T + 1 may have drained its queue before the submission, the one
  // after it has taken the command (its serial is stored before the tick count moves on).
  bool motion_unseen(const ldm::Status& st) const {
    if constexpr (Robust::kSupported)
      return robust_state_.motion_unseen && st.tick - robust_state_.motion_tick < 2;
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
  void save() {
    const std::uint16_t code = store_.save(params_);
    if (code != 0) return error(Cmd::save_params, Reason::save_failed, code);
    send(encode(node_, ParamValue{0, 0}));
  }

  void answer_remote(Cmd cmd, bool broadcast) {
    if (broadcast) return error(static_cast<std::uint8_t>(cmd), Reason::not_broadcast, 0);
    const ldm::Status st = app_.status();
    last_valid_ = st.tick;  // a host that asks is alive: the watchdog is fed
    send(cmd == Cmd::status ? status_frame(st) : heartbeat(st));
  }

  static constexpr Reason reason_of(Reject r, PlanError e) {
    switch (r) {
      case Reject::none: return Reason::none;
      case Reject::queue_full: return Reason::busy;
      case Reject::in_fault: return Reason::faulted;
      case Reject::plan_failed:
        return e == PlanError::target_not_holdable ? Reason::not_holdable : Reason::plan_failed;
      case Reject::invalid: return Reason::profile_incomplete;
    }
    return Reason::plan_failed;
  }
  void report(const Refusal& r) {
    error(r.tag, reason_of(r.reason, r.plan_error),
          r.reason == Reject::plan_failed ? static_cast<std::uint16_t>(r.plan_error) : std::uint16_t{0});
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
  // A robust Move under way to the App (main loop), when the node has a robust planner.
  struct RobustProgress {
    bool pending = false;      // asked, no answer yet
    bool handed_over = false;  // its profile went to the App (at motion_tick)
    bool motion_unseen = false;
    std::uint32_t motion_tick = 0;  // the App's tick read after the last motion command went to it
    std::int32_t target_nm = 0;     // the robust Move's
  };
  struct NoRobustProgress {};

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
  [[no_unique_address]] Robust robust_{};
  [[no_unique_address]] std::conditional_t<Robust::kSupported, RobustProgress, NoRobustProgress>
      robust_state_{};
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
