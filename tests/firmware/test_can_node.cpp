// The CAN node (can_node.hpp) in front of the real application, on the fake bridge and the
// exact host plant: every command of the protocol, its answer, and the Error frame with its
// reason for every bad one (nothing moves then); the heartbeat and status periods; the command
// watchdog; the bus going off.
#include <gtest/gtest.h>

#include <cmath>
#include <deque>
#include <memory>
#include <type_traits>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/fake_can.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/host/plant.hpp"

namespace {

using namespace ldm;
using namespace ldm::can;

constexpr double kGain = 0.010 / 0.15;  // m per full duty
constexpr std::uint8_t kNode = 5;

using Dog = hal::FakeWatchdog;
using TestApp = App<hal::FakeBridge, Dog, hal::SpinLock>;

// A port that records what the node sends; it can be made full or bus-off.
using Port = hal::FakeCanPort;

struct Store {
  std::uint16_t code = 0;
  int saves = 0;
  NodeParams saved{};
  std::uint16_t save(const NodeParams& p) {
    ++saves;
    if (code == 0) saved = p;
    return code;
  }
};

NodeParams params_for(std::uint8_t node) {
  NodeParams p;
  p.omega_urad_s = 50'000'000;
  p.zeta_ppm = 300'000;
  p.gain_nm_per_duty = 66'666'667;
  p.duty_limit_pct_x100 = 6000;
  p.tick_us = 100;
  p.node_id = node;
  return p;
}

// A robust planner for the tests: it records every ask and cancel, and answers the latest ask
// after `delay` more collect() calls (0: at once, from ask()) with `answer_as`: planned (the
// firmware's own optimal move from the ask's start to its target, on the ask's model and limit:
// so the node's ask must be right for the coil to arrive), or refused with `reason`, `detail`.
struct FakePlanner {
  static constexpr bool kSupported = true;
  RobustState answer_as = RobustState::planned;
  Reason reason = Reason::infeasible;
  std::uint16_t detail = 0;
  int delay = 0;
  std::vector<RobustAsk> asks;
  int cancels = 0;
  int collects = 0;
  int left = -1;  // collect()s before the answer; -1: none pending

  RobustState ask(const RobustAsk& a, RobustAnswer& out) {
    asks.push_back(a);
    left = delay;
    return answer(out);
  }
  RobustState collect(RobustAnswer& out) {
    ++collects;
    EXPECT_GE(left, 0) << "collect() with no ask pending";
    if (left > 0) --left;
    return answer(out);
  }
  void cancel() {
    ++cancels;
    left = -1;
  }

 private:
  RobustState answer(RobustAnswer& out) {
    if (left != 0) return RobustState::pending;
    left = -1;
    if (answer_as == RobustState::refused) {
      out.reason = reason;
      out.detail = detail;
      return RobustState::refused;
    }
    const RobustAsk& a = asks.back();
    const Model m = make_model(a.model).value();
    const auto plan = plan_optimal(m, State{a.start.nm(), 0}, a.target, a.limit);
    EXPECT_TRUE(plan.ok());
    if (plan.ok()) out.profile = plan.value().profile;
    return RobustState::planned;
  }
};

// The recording tests' code source: the number of the tick that reads it, so that sample k says
// which tick's conversion it is.
struct TickCodes {
  std::uint16_t tick = 0;
  hal::Status start() noexcept { return hal::Status::ok; }
  std::uint16_t latest() noexcept { return tick; }
  hal::CurrentScale scale() const noexcept { return {14, 8000, 20'000}; }
};
static_assert(hal::CurrentSense<TickCodes>);

// Capacity: the node's recorder (0: none, the boards').
template <class Planner = NullRobustPlanner, std::size_t Capacity = 0>
struct RigOf {
  using NodeT = Node<TestApp, Store, Planner, Recorder<Capacity>>;
  NodeParams params = params_for(kNode);
  Model model = make_model(ModelSpec{50'000'000, 300'000, 66'666'667, 100}).value();
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, 65536};
  hal::SpinLock lock;
  Dog dog;
  TestApp app{bridge, dog, lock, model, AppConfig{Duty::from_centi_pct(6000), Ticks{4}, Ticks{0}}};
  Store store;
  TickCodes codes;
  NodeT node = make_node();
  Port port;
  std::unique_ptr<host::Plant> plant = host::make_ideal_plant(host::plant_from_dynamics(50.0, 0.3, kGain));
  std::vector<double> duty_of_tick;  // the bridge's duty during each tick, by the tick's number

  RigOf() {
    plant->reset({});
    app.start();
  }
  NodeT make_node() {
    if constexpr (Capacity == 0)
      return NodeT{app, params, store};
    else
      return NodeT{app, params, store, codes.scale()};
  }
  // As a board's tick and main loop: the App's tick, the node's recording (the tick context),
  // then the main loops; the plant runs the tick with the duty the bridge applies.
  void tick(int n = 1) {
    for (int i = 0; i < n; ++i) {
      app.on_tick();
      node.record_tick(codes);
      duty_of_tick.push_back(bridge.applied_duty());
      ++codes.tick;
      app.poll();
      node.poll(port);
      plant->advance(100e-6, bridge.applied_duty());
      clock.advance();
    }
  }
  template <class T>
  void send(const T& msg, std::uint8_t to = kNode) {
    node.receive(encode(to, msg));
  }
  void raw(std::uint16_t id, std::initializer_list<std::uint8_t> bytes, bool remote = false) {
    CanFrame f;
    f.id = id;
    f.remote = remote;
    f.len = static_cast<std::uint8_t>(bytes.size());
    std::size_t i = 0;
    for (std::uint8_t b : bytes) f.data[i++] = b;
    node.receive(f);
  }
  // The frames of one command sent since the last call, decoded.
  template <class T>
  std::vector<T> take() {
    std::vector<T> out;
    std::vector<CanFrame> rest;
    for (const CanFrame& f : port.sent) {
      if (f.id == frame_id(kNode, T::kCmd)) {
        const Decoded<T> d = decode<T>(f);
        EXPECT_TRUE(d.ok()) << "the node sent a frame its own codec refuses";
        out.push_back(d.msg);
      } else {
        rest.push_back(f);
      }
    }
    port.sent = rest;
    return out;
  }
  Error only_error() {
    const auto errors = take<Error>();
    EXPECT_EQ(errors.size(), 1u);
    return errors.empty() ? Error{} : errors.front();
  }
  double x_mm() const { return plant->state().x_m * 1e3; }
  Planner& planner() { return node.robust_planner(); }
};
using Rig = RigOf<>;
using RobustRig = RigOf<FakePlanner>;

TEST(CanNode, MoveGoesToTheTargetAndTheHeartbeatSaysDone) {
  Rig r;
  r.tick(2);
  auto hb = r.take<Heartbeat>();
  ASSERT_FALSE(hb.empty());
  EXPECT_EQ(hb.back().state, NodeState::safe);
  r.send(Move{5000, 0});
  r.tick(3000);  // 0.3 s
  EXPECT_NEAR(r.x_mm(), 5.0, 0.002);
  EXPECT_TRUE(r.take<Error>().empty());
  hb = r.take<Heartbeat>();
  ASSERT_GE(hb.size(), 2u);
  EXPECT_EQ(hb.back().state, NodeState::idle);
  EXPECT_TRUE(hb.back().move_done);
  EXPECT_EQ(static_cast<std::uint8_t>(hb.back().seq - hb.front().seq), hb.size() - 1);  // counts on
}

TEST(CanNode, HeartbeatAndStatusComeAtTheirPeriods) {
  Rig r;
  r.send(SetParam{static_cast<std::uint16_t>(Param::status_ms), 20});
  r.tick(1);
  const auto ack = r.take<ParamValue>();
  ASSERT_EQ(ack.size(), 1u);
  EXPECT_EQ(ack[0].value, 20);
  r.take<Heartbeat>();
  r.take<can::Status>();
  r.tick(10'000);  // one second of 100 us ticks
  const auto hb = r.take<Heartbeat>();
  const auto st = r.take<can::Status>();
  std::printf("figure can_node_heartbeats_per_s %zu frames (limit 10)\n", hb.size());
  std::printf("figure can_node_status_per_s %zu frames (limit 50)\n", st.size());
  EXPECT_EQ(hb.size(), 10u);
  EXPECT_EQ(st.size(), 50u);
}

TEST(CanNode, StatusAnswersARemoteFrameOnce) {
  Rig r;
  r.send(Move{-3000, 0});
  r.tick(3000);
  r.port.sent.clear();
  r.raw(frame_id(kNode, Cmd::status), {}, true);
  r.tick(1);
  const auto st = r.take<can::Status>();
  ASSERT_EQ(st.size(), 1u);
  EXPECT_NEAR(st[0].position_um, -3000, 2);
  EXPECT_EQ(st[0].target_um, -3000);
  EXPECT_NEAR(st[0].duty_pct_x100, -450, 1);  // 3 mm of 66.7 mm per full duty
  EXPECT_TRUE(r.take<Error>().empty());
}

TEST(CanNode, StopComesToRestNearThePresentEstimate) {
  Rig r;
  r.send(Move{8000, 0});
  r.tick(40);  // under way
  const double x_at_stop = r.x_mm();
  r.send(Stop{});
  r.tick(3000);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_GT(r.x_mm(), 0.0);
  EXPECT_LT(std::fabs(r.x_mm() - x_at_stop), 0.5);  // near where the stop came, not at 8 mm
  EXPECT_LT(std::fabs(r.plant->state().v_mps), 1e-4);
}

TEST(CanNode, EstopActsInTheReceiveContextAndLatchesUntilClear) {
  Rig r;
  r.send(Move{5000, 0});
  r.tick(50);
  ASSERT_NE(r.bridge.applied_duty(), 0.0);
  r.send(Estop{});
  EXPECT_EQ(r.bridge.applied_duty(), 0.0) << "the bridge is off before the main loop runs";
  r.tick(2);
  r.send(Move{1000, 0});
  r.tick(5);
  const Error e = r.only_error();
  EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::move));
  EXPECT_EQ(e.reason, Reason::faulted);
  auto hb = r.take<Heartbeat>();
  r.tick(1000);
  hb = r.take<Heartbeat>();
  ASSERT_FALSE(hb.empty());
  EXPECT_EQ(hb.back().state, NodeState::fault);
  EXPECT_EQ(hb.back().fault, FaultCode::estop);
  r.send(ClearFault{});
  r.send(Move{1000, 0});
  r.tick(4000);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_NEAR(r.x_mm(), 1.0, 0.002);
}

TEST(CanNode, BroadcastEstopStopsEveryNodeButBroadcastMovesAreRefused) {
  Rig r;
  r.send(Move{5000, 0});
  r.tick(50);
  r.send(Move{1000, 0}, kBroadcast);
  r.tick(1);
  const Error e = r.only_error();
  EXPECT_EQ(e.reason, Reason::not_broadcast);
  r.send(Estop{}, kBroadcast);
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
}

TEST(CanNode, StagesPlayOnceCompleteAndNeverWhenIncomplete) {
  Rig r;
  // Incomplete: 0 of 3, then 2 of 3 (1 is missing): refused, nothing plays.
  r.send(Stages{0, 3, 6000, 2000});
  r.send(Stages{2, 3, 750, 0});
  r.tick(500);
  Error e = r.only_error();
  EXPECT_EQ(e.reason, Reason::profile_incomplete);
  EXPECT_EQ(e.detail, 1);
  EXPECT_EQ(r.x_mm(), 0.0);
  // Complete: plays, and holds at the last stage's duty.
  r.send(Stages{0, 3, 6000, 2000});
  r.send(Stages{1, 3, -6000, 1000});
  r.send(Stages{2, 3, 750, 0});
  r.tick(6000);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_NEAR(r.x_mm(), kGain * 0.075 * 1e3, 0.002);
}

TEST(CanNode, BadFramesGetTheirReasonAndNothingMoves) {
  Rig r;
  struct Case {
    CanFrame frame;
    Reason reason;
    std::uint8_t command;
  };
  std::vector<Case> cases;
  CanFrame f = encode(kNode, Move{5000, 0});
  f.len = 4;
  cases.push_back({f, Reason::wrong_length, static_cast<std::uint8_t>(Cmd::move)});
  cases.push_back(
      {encode(kNode, Move{2'000'000, 0}), Reason::out_of_range, static_cast<std::uint8_t>(Cmd::move)});
  cases.push_back({encode(kNode, Move{5000, 9}), Reason::out_of_range, static_cast<std::uint8_t>(Cmd::move)});
  cases.push_back({encode(kNode, Move{5000, 5}), Reason::unsupported, static_cast<std::uint8_t>(Cmd::move)});
  cases.push_back(
      {encode(kNode, Move{60'000, 0}), Reason::not_holdable, static_cast<std::uint8_t>(Cmd::move)});
  cases.push_back({encode(kNode, Move{5000, 2}), Reason::out_of_range, static_cast<std::uint8_t>(Cmd::move)});
  CanFrame unknown;
  unknown.id = frame_id(kNode, static_cast<Cmd>(0x1F));
  cases.push_back({unknown, Reason::unknown_command, 0x1F});
  cases.push_back(
      {encode(kNode, Heartbeat{}), Reason::unknown_command, static_cast<std::uint8_t>(Cmd::heartbeat)});
  cases.push_back(
      {encode(kNode, GetParam{77}), Reason::unknown_param, static_cast<std::uint8_t>(Cmd::get_param)});
  cases.push_back({encode(kNode, SetParam{static_cast<std::uint16_t>(Param::heartbeat_ms), 5}),
                   Reason::out_of_range, static_cast<std::uint8_t>(Cmd::set_param)});
  cases.push_back({encode(kNode, Stages{1, 2, 0, 0}), Reason::profile_incomplete,
                   static_cast<std::uint8_t>(Cmd::stages)});
  cases.push_back({encode(kNode, Stages{0, 2, 9000, 1000}), Reason::out_of_range,
                   static_cast<std::uint8_t>(Cmd::stages)});
  CanFrame remote_move = encode(kNode, Move{});
  remote_move.remote = true;
  cases.push_back({remote_move, Reason::unsupported, static_cast<std::uint8_t>(Cmd::move)});
  r.tick(1);
  for (const Case& c : cases) {
    r.port.sent.clear();
    r.node.receive(c.frame);
    r.tick(20);
    const Error e = r.only_error();
    EXPECT_EQ(e.reason, c.reason) << "frame id " << c.frame.id;
    EXPECT_EQ(e.command, c.command) << "frame id " << c.frame.id;
  }
  // A frame for another node: ignored, no answer.
  r.port.sent.clear();
  r.send(Move{5000, 0}, kNode + 1);
  r.tick(200);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_EQ(r.node.counters().ignored, 1u);
  r.tick(2000);
  EXPECT_EQ(r.x_mm(), 0.0) << "a refused command moved the coil";
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
}

TEST(CanNode, ParametersSetGetAndSave) {
  Rig r;
  r.send(GetParam{static_cast<std::uint16_t>(Param::node_id)});
  r.send(SetParam{static_cast<std::uint16_t>(Param::omega_urad_s), 60'000'000});
  r.send(SaveParams{});
  r.tick(1);
  const auto v = r.take<ParamValue>();
  ASSERT_EQ(v.size(), 3u);
  EXPECT_EQ(v[0].param, static_cast<std::uint16_t>(Param::node_id));
  EXPECT_EQ(v[0].value, kNode);
  EXPECT_EQ(v[1].value, 60'000'000);
  EXPECT_EQ(v[2].param, 0);  // saved
  EXPECT_EQ(r.store.saved.omega_urad_s, 60'000'000);
  r.store.code = 7;
  r.send(SaveParams{});
  r.tick(1);
  const Error e = r.only_error();
  EXPECT_EQ(e.reason, Reason::save_failed);
  EXPECT_EQ(e.detail, 7);
}

TEST(CanNode, WatchdogPutsASilentNodeInItsSafeStateWithinTheTimeout) {
  Rig r;
  r.send(SetParam{static_cast<std::uint16_t>(Param::watchdog_ms), 50});
  r.send(Move{5000, 0});
  r.tick(1);
  int ticks = 1;
  while (r.app.status().state != AppState::fault && ticks < 2000) {
    r.tick(1);
    ++ticks;
  }
  std::printf("figure can_node_watchdog_trip %d ticks (limit 501)\n", ticks);
  EXPECT_LE(ticks, 501);  // 50 ms of 100 us ticks, plus one
  EXPECT_GE(ticks, 500);
  EXPECT_EQ(r.app.status().fault, Fault::comm_timeout);
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
  r.tick(1000);
  const auto hb = r.take<Heartbeat>();
  ASSERT_FALSE(hb.empty());
  EXPECT_EQ(hb.back().fault, FaultCode::watchdog);
}

TEST(CanNode, BusOffTripsTheNodeAndSaysWhy) {
  Rig r;
  r.send(Move{5000, 0});
  r.tick(50);
  r.port.state = hal::CanBusState::bus_off;
  r.tick(1);
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
  EXPECT_EQ(r.app.status().fault, Fault::bus_fault);
  r.port.state = hal::CanBusState::active;  // recovered (bxCAN's ABOM): the heartbeat tells
  r.tick(1000);
  const auto hb = r.take<Heartbeat>();
  ASSERT_FALSE(hb.empty());
  EXPECT_EQ(hb.back().fault, FaultCode::bus_off);
}

// Answers wait for a full port (seconds of heartbeats do not crowd them out: one heartbeat
// waits, the newest); a burst as large as the receive ring is answered whole.
TEST(CanNode, AFullPortLosesNoAnswerAndKeepsOneHeartbeat) {
  Rig r;
  r.port.full = true;
  for (int i = 0; i < 5; ++i) r.send(GetParam{static_cast<std::uint16_t>(Param::tick_us)});
  r.tick(20'000);  // two seconds: twenty heartbeats due
  EXPECT_TRUE(r.port.sent.empty());
  r.port.full = false;
  r.tick(1);
  EXPECT_EQ(r.take<ParamValue>().size(), 5u);
  EXPECT_EQ(r.take<Heartbeat>().size(), 1u);
  EXPECT_EQ(r.node.counters().tx_dropped, 0u);
  for (int i = 0; i < 15; ++i)
    r.send(GetParam{static_cast<std::uint16_t>(Param::node_id)});  // the ring holds 15
  r.tick(1);
  EXPECT_EQ(r.take<ParamValue>().size(), 15u);
  EXPECT_EQ(r.node.counters().rx_overruns, 0u);
  EXPECT_EQ(r.node.counters().tx_dropped, 0u);
}

// A new period counts from when it is set, not from the old deadline.
TEST(CanNode, AChangedPeriodTakesEffectAtOnce) {
  Rig r;
  r.send(SetParam{static_cast<std::uint16_t>(Param::heartbeat_ms), 10'000});
  r.tick(2);
  r.take<Heartbeat>();
  r.send(SetParam{static_cast<std::uint16_t>(Param::heartbeat_ms), 10});
  r.tick(101);
  EXPECT_EQ(r.take<Heartbeat>().size(), 1u);
}

}  // namespace

namespace {

// An e-stop is never refused: a data frame with the Estop id stops whatever its length.
TEST(CanNode, EstopOfAnyLengthStops) {
  Rig r;
  r.send(Move{5000, 0});
  r.tick(50);
  ASSERT_NE(r.bridge.applied_duty(), 0.0);
  r.raw(frame_id(kNode, Cmd::estop), {0x00, 0x11});
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
  r.tick(2);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_EQ(r.app.status().fault, Fault::external);
}

// A stage at the limit as the node reports it (duty_limit_pct_x100, rounded to 0.01 %) is taken,
// clamped to the limit the scheduler holds; 0.01 % above it is refused.
TEST(CanNode, AStageAtTheReportedLimitIsTaken) {
  Rig r;
  r.send(GetParam{static_cast<std::uint16_t>(Param::duty_limit_pct_x100)});
  r.tick(1);
  const auto limit = r.take<ParamValue>();
  ASSERT_EQ(limit.size(), 1u);
  const auto at = static_cast<std::int16_t>(limit[0].value);
  r.send(Stages{0, 1, static_cast<std::int16_t>(at + 1), 0});
  r.tick(5);
  EXPECT_EQ(r.only_error().reason, Reason::out_of_range);
  r.send(Stages{0, 1, at, 0});
  r.tick(5000);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_NEAR(r.x_mm(), kGain * 0.6 * 1e3, 0.01);
}

// ---- the static curve's upload (Curve, CurveInfo) ----

// A bent table: 12 mm at -50 %, 0 at 0, 9 mm at +50 % (its checksum is the protocol example's).
const CurvePoint kBent[] = {{Duty::from_q16(-32'768), PositionNm{-12'000'000}},
                            {Duty::from_q16(0), PositionNm{0}},
                            {Duty::from_q16(32'768), PositionNm{9'000'000}}};

template <class R>
void upload(R& r, std::span<const CurvePoint> points) {
  const auto n = static_cast<std::uint8_t>(points.size());
  for (std::uint8_t i = 0; i < n; ++i) r.send(CurveEntry{i, n, points[i].duty.q16(), points[i].rest.nm()});
}
template <class R>
CurveInfo curve_info(R& r) {
  r.raw(frame_id(kNode, Cmd::curve_info), {}, true);
  r.tick(1);
  const auto info = r.template take<CurveInfo>();
  EXPECT_EQ(info.size(), 1u);
  return info.empty() ? CurveInfo{} : info.front();
}

// Uploaded in order from rest (safe, then holding a finished move): installed; the hold of every
// target is the table's from then on, the estimate at rest is the table's rest of the held duty,
// CurveInfo says so; a start-up table (AppConfig::curve) is replaced the same way.
TEST(CanNodeCurve, AnUploadInOrderFromRestIsInstalledAndTheHoldsFollowIt) {
  Rig r;
  r.tick(2);
  const Duty linear_hold = r.app.hold_duty(PositionNm{6'000'000}).value();
  EXPECT_EQ(curve_info(r).count, 0);
  upload(r, kBent);
  r.tick(2);
  EXPECT_TRUE(r.take<Error>().empty());
  ASSERT_NE(r.app.curve(), nullptr);
  const Curve expected = make_curve(kBent).value();
  EXPECT_EQ(r.app.curve()->size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(r.app.curve()->point(i), kBent[i]);
  CurveInfo info = curve_info(r);
  EXPECT_EQ(info.count, 3);
  EXPECT_EQ(info.checksum, curve_checksum(kBent));
  EXPECT_EQ(info.checksum, 0xF582);
  EXPECT_FALSE(info.pending);
  // 6 mm: 66.7 mm per full duty says 9.00 %; the table (9 mm at 50 %) says 33.33 %.
  const Duty table_hold = r.app.hold_duty(PositionNm{6'000'000}).value();
  EXPECT_EQ(table_hold.q16(), expected.hold_q16(6'000'000));
  EXPECT_NE(table_hold, linear_hold);
  std::printf("figure can_node_curve_hold_6mm %.3f %% (limit %.3f)\n", table_hold.q16() * 100.0 / Duty::kOne,
              static_cast<double>(expected.hold_q16(6'000'000)) * 100.0 / Duty::kOne);
  // A move plans the table's hold, and from there a second table moves the estimate to its rest
  // of that duty (the coil does not move).
  r.send(Move{6000, 0});
  r.tick(10'000);  // 1 s: the estimate settled at the table's rest of the hold (to a nanometre)
  ASSERT_TRUE(r.take<Error>().empty());
  EXPECT_EQ(r.app.status().applied, table_hold.clamped(r.app.limit()));
  // (the fixed-point model's own rest lies within a few hundred nm of the one it is given)
  const std::int32_t e_before = r.app.status().estimate.nm();
  EXPECT_NEAR(e_before, expected.rest_nm(table_hold), 200);
  const double x_before = r.x_mm();
  const CurvePoint steeper[] = {{Duty::from_q16(-65'536), PositionNm{-20'000'000}},
                                {Duty::from_q16(65'536), PositionNm{20'000'000}}};
  upload(r, steeper);
  r.tick(2);
  EXPECT_TRUE(r.take<Error>().empty());
  ASSERT_NE(r.app.curve(), nullptr);
  EXPECT_EQ(r.app.curve()->size(), 2u);
  const Curve s2 = make_curve(steeper).value();
  // The estimate moved by the change of the held duty's rest: as far from the new rest as from the old.
  const std::int32_t e_after = r.app.status().estimate.nm();
  EXPECT_NEAR(e_after - s2.rest_nm(table_hold), e_before - expected.rest_nm(table_hold), 2);
  std::printf("figure can_node_curve_estimate_shift %d nm (limit %d)\n", e_after - e_before,
              s2.rest_nm(table_hold) - expected.rest_nm(table_hold));
  EXPECT_NEAR(r.x_mm(), x_before, 1e-4);  // (the plant still settling by nanometres)
  EXPECT_EQ(curve_info(r).checksum, curve_checksum(steeper));
}

// A node on an App of the test's own (its configuration differs from the Rig's) with the Rig's
// port and clock: `n` ticks of the App, its main loop and the node's, no plant.
template <class R, class A, class N>
void tick_without_plant(R& r, A& app, N& node, int n) {
  for (int i = 0; i < n; ++i) {
    app.on_tick();
    app.poll();
    node.poll(r.port);
    r.clock.advance();
  }
}

TEST(CanNodeCurve, AStartUpTableIsReplacedAndClearedByUploads) {
  const Curve start = make_curve(kBent).value();
  Rig r;
  TestApp app{r.bridge, r.dog, r.lock, r.model,
              AppConfig{Duty::from_centi_pct(6000), Ticks{4}, Ticks{0}, &start}};
  app.start();
  Rig::NodeT node{app, r.params, r.store};
  auto tick = [&](int n) { tick_without_plant(r, app, node, n); };
  tick(2);
  EXPECT_EQ(app.curve(), &start);
  const CurvePoint two[] = {{Duty::from_q16(-65'536), PositionNm{-20'000'000}},
                            {Duty::from_q16(65'536), PositionNm{20'000'000}}};
  for (std::uint8_t i = 0; i < 2; ++i)
    node.receive(encode(kNode, CurveEntry{i, 2, two[i].duty.q16(), two[i].rest.nm()}));
  tick(2);
  ASSERT_NE(app.curve(), nullptr);
  EXPECT_NE(app.curve(), &start);
  EXPECT_EQ(app.curve()->point(1), two[1]);
  node.receive(encode(kNode, CurveEntry{0, 0, 0, 0}));
  tick(2);
  EXPECT_EQ(app.curve(), nullptr);
  EXPECT_TRUE(r.take<Error>().empty());
}

// Out of sequence: profile_incomplete with the index expected, and nothing of it is used.
TEST(CanNodeCurve, OutOfSequenceIsRefusedAndNothingIsUsed) {
  Rig r;
  r.tick(2);
  r.send(CurveEntry{1, 3, 0, 0});  // no upload begun
  r.tick(1);
  Error e = r.only_error();
  EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::curve));
  EXPECT_EQ(e.reason, Reason::profile_incomplete);
  EXPECT_EQ(e.detail, 0);
  r.send(CurveEntry{0, 3, kBent[0].duty.q16(), kBent[0].rest.nm()});
  r.send(CurveEntry{2, 3, kBent[2].duty.q16(), kBent[2].rest.nm()});  // 1 skipped
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::profile_incomplete);
  EXPECT_EQ(e.detail, 1);
  r.send(CurveEntry{0, 3, kBent[0].duty.q16(), kBent[0].rest.nm()});
  r.send(CurveEntry{1, 4, kBent[1].duty.q16(), kBent[1].rest.nm()});  // the count changed
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::profile_incomplete);
  EXPECT_EQ(e.detail, 1);
  r.send(CurveEntry{2, 3, kBent[2].duty.q16(), kBent[2].rest.nm()});  // the rest of a dropped one
  r.tick(3);
  EXPECT_EQ(r.only_error().detail, 0);
  EXPECT_EQ(r.app.curve(), nullptr);
  EXPECT_EQ(curve_info(r).count, 0);
  // A new index 0 over an unfinished upload: that one is refused, the new one installed.
  r.send(CurveEntry{0, 3, kBent[0].duty.q16(), kBent[0].rest.nm()});
  upload(r, kBent);
  r.tick(2);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::profile_incomplete);
  EXPECT_EQ(e.detail, 1);
  EXPECT_EQ(curve_info(r).count, 3);
}

// A table make_curve refuses: out_of_range, detail 256 x (rule + 1) + point, and the table
// installed before stays, bit for bit.
TEST(CanNodeCurve, ABadTableIsRefusedWithItsRuleAndNothingChanges) {
  Rig r;
  r.tick(2);
  upload(r, kBent);
  r.tick(2);
  ASSERT_TRUE(r.take<Error>().empty());
  const Curve* before = r.app.curve();
  ASSERT_NE(before, nullptr);
  const Curve copy = *before;
  const struct {
    std::vector<CurvePoint> points;
    CurveError rule;
    unsigned point;
  } cases[] = {
      {{kBent[0]}, CurveError::too_few_points, 0},
      {{kBent[0], kBent[1], {Duty::from_q16(0), PositionNm{9'000'000}}},
       CurveError::duties_not_increasing,
       2},
      {{kBent[0], {Duty::from_q16(0), PositionNm{-12'000'000}}}, CurveError::positions_not_increasing, 1},
      {{kBent[0], kBent[1], {Duty::from_q16(65'536), PositionNm{1}}}, CurveError::slope_out_of_range, 2},
      {{{Duty::from_q16(-100), PositionNm{-1'000'000'000}}, {Duty::from_q16(100), PositionNm{1'000'000'000}}},
       CurveError::slope_out_of_range,
       1},
      {{{Duty::from_q16(0), PositionNm{600'000'000}}, {Duty::from_q16(2'000), PositionNm{616'000'000}}},
       CurveError::reach_out_of_range,
       0},
  };
  int refused = 0;
  for (const auto& c : cases) {
    upload(r, c.points);
    r.tick(2);
    const Error e = r.only_error();
    EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::curve));
    EXPECT_EQ(e.reason, Reason::out_of_range);
    EXPECT_EQ(e.detail, kCurveRuleDetail * (static_cast<unsigned>(c.rule) + 1) + c.point)
        << to_string(c.rule);
    EXPECT_EQ(r.app.curve(), before);
    for (std::size_t i = 0; i < copy.size(); ++i) EXPECT_EQ(r.app.curve()->point(i), copy.point(i));
    EXPECT_EQ(r.app.curve()->segment_gain(0), copy.segment_gain(0));
    refused += e.reason == Reason::out_of_range ? 1 : 0;
  }
  EXPECT_EQ(curve_info(r).checksum, curve_checksum(kBent));
  std::printf("figure can_node_curve_bad_tables_refused %d tables (limit 6)\n", refused);
}

// Not at rest: busy detail 1 while a move plays (the node sees it), and when the move came in the
// same tick as the table (the App's tick sees it: the Error a tick later); faulted in the fault
// state. Nothing changes.
TEST(CanNodeCurve, WhileMovingOrFaultedTheTableIsRefused) {
  Rig r;
  r.send(Move{8000, 0});
  r.tick(40);
  upload(r, kBent);
  r.tick(2);
  Error e = r.only_error();
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyNotAtRest);
  EXPECT_EQ(r.app.curve(), nullptr);
  r.tick(3000);
  r.take<Error>();
  r.send(Move{2000, 0});
  upload(r, kBent);  // the node's status still says done: the App's tick refuses it
  r.tick(3);
  e = r.only_error();
  EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::curve));
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyNotAtRest);
  EXPECT_EQ(r.app.curve(), nullptr);
  r.tick(3000);
  EXPECT_NEAR(r.x_mm(), 2.0, 0.002);  // the move played on the linear gain
  r.send(Estop{});
  r.tick(2);
  upload(r, kBent);
  r.tick(2);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::faulted);
  EXPECT_EQ(r.app.curve(), nullptr);
  EXPECT_EQ(curve_info(r).count, 0);
}

// Clear (index 0 count 0) restores the linear gain bit for bit: the holds, the rests and the
// plan of a move are those of a node that never had a table.
TEST(CanNodeCurve, ClearRestoresTheLinearGainBitForBit) {
  Rig with;
  Rig without;
  with.tick(2);
  without.tick(2);
  upload(with, kBent);
  with.tick(2);
  ASSERT_NE(with.app.curve(), nullptr);
  with.send(CurveEntry{0, 0, 0, 0});
  with.tick(2);
  EXPECT_TRUE(with.take<Error>().empty());
  EXPECT_EQ(with.app.curve(), nullptr);
  const CurveInfo info = curve_info(with);
  EXPECT_EQ(info.count, 0);
  EXPECT_EQ(info.checksum, 0xFFFF);
  int compared = 0;
  for (std::int32_t x = -30'000'000; x <= 30'000'000; x += 1'234'567, ++compared) {
    const auto a = with.app.hold_duty(PositionNm{x});
    const auto b = without.app.hold_duty(PositionNm{x});
    ASSERT_EQ(a.ok(), b.ok());
    if (a.ok()) {
      EXPECT_EQ(a.value(), b.value());
    }
    const Duty d = Duty::from_q16(x / 1000);
    EXPECT_EQ(with.app.rest_nm(d), without.app.rest_nm(d));
  }
  with.tick(1);
  without.tick(6);  // both at tick 8
  ASSERT_EQ(with.app.status().tick, without.app.status().tick);
  with.send(Move{7000, 0});
  without.send(Move{7000, 0});
  with.tick(3000);
  without.tick(3000);
  EXPECT_EQ(with.app.last_plan(), without.app.last_plan());
  EXPECT_EQ(with.app.status().estimate, without.app.status().estimate);
  EXPECT_EQ(with.x_mm(), without.x_mm());
  std::printf("figure can_node_curve_clear_points_compared %d points (limit 49)\n", compared);
}

// Stop targets the nearest position the limit can hold, by the table's rests: a node with a 20 %
// limit and the bent table, its estimate beyond either edge (started there), comes to the table's
// rest of the duty just inside the limit, 3.6 mm or -4.8 mm (the table is not symmetric). The
// linear gain's edges (13.3 mm either way) would have kept the estimate as the target, a hold of
// 33 % or 42 % the limit refuses.
TEST(CanNodeCurve, StopTargetsTheTablesEdgeOfTheLimit) {
  const Curve table = make_curve(kBent).value();
  for (const std::int32_t start_nm : {6'000'000, -10'000'000}) {
    Rig r;
    TestApp app{r.bridge,
                r.dog,
                r.lock,
                r.model,
                AppConfig{Duty::from_centi_pct(2000), Ticks{4}, Ticks{0}, &table},
                State{start_nm, 0}};
    app.start();
    Rig::NodeT node{app, r.params, r.store};
    auto tick = [&](int n) { tick_without_plant(r, app, node, n); };
    tick(2);
    ASSERT_NEAR(app.status().estimate.nm(), start_nm, 1000);  // (decaying toward the rest of duty 0)
    const Duty inside = Duty::from_q16((start_nm > 0 ? 1 : -1) * (app.limit().q16() - 1));
    const std::int32_t edge = table.rest_nm(inside);
    ASSERT_FALSE(app.hold_duty(PositionNm{start_nm}).ok()) << "the start must lie beyond what 20 % holds";
    ASSERT_GT(std::abs(start_nm), std::abs(edge));
    node.receive(encode(kNode, Stop{}));
    tick(20'000);  // 2 s
    EXPECT_TRUE(r.take<Error>().empty());
    EXPECT_EQ(app.status().target.nm(), edge);
    EXPECT_TRUE(app.status().move_done);
    EXPECT_EQ(app.status().applied, inside);
    EXPECT_NEAR(app.status().estimate.nm(), edge, 200);
    std::printf("figure can_node_curve_stop_edge_from_%+.1fmm %.4f mm (limit %.4f)\n", start_nm * 1e-6,
                edge * 1e-6, edge * 1e-6);
  }
}

}  // namespace

namespace {

// ---- the robust profile (Move profile 5) and its planner hook ----

// The boards' node (the null planner): profile 5 is unsupported (detail 5), whatever the node is
// doing, and nothing moves.
TEST(CanNodeRobust, WithoutAPlannerTheRobustProfileIsUnsupported) {
  Rig r;
  r.tick(2);
  r.send(Move{5000, 5, 10, 0});
  r.tick(20);
  Error e = r.only_error();
  EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::move));
  EXPECT_EQ(e.reason, Reason::unsupported);
  EXPECT_EQ(e.detail, 5);
  r.send(Move{3000, 0});
  r.tick(3000);
  r.send(Move{5000, 5, 0, 0});
  r.tick(3000);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::unsupported);
  EXPECT_NEAR(r.x_mm(), 3.0, 0.002) << "the refused robust Move moved the coil";
  static_assert(std::is_empty_v<NullRobustPlanner>, "the null planner takes no room in the node");
}

// From the safe state at 0, then from the rest of a finished move: the node asks with the App's
// calibration, limit, rest and the target and set of the frame, and plays the answer as an
// uploaded profile (the heartbeat says moving, then idle and done; the Status names the target).
TEST(CanNodeRobust, TheAnswerIsPlayedFromRestLikeAnUploadedProfile) {
  RobustRig r;
  r.tick(2);
  r.send(Move{5000, 5, 10, 5});
  r.tick(3000);
  EXPECT_TRUE(r.take<Error>().empty());
  ASSERT_EQ(r.planner().asks.size(), 1u);
  const RobustAsk& a = r.planner().asks[0];
  EXPECT_EQ(a.model.omega_urad_s, 50'000'000u);
  EXPECT_EQ(a.model.zeta_ppm, 300'000u);
  EXPECT_EQ(a.model.gain_nm_per_duty, 66'666'667);
  EXPECT_EQ(a.model.tick_us, 100u);
  EXPECT_EQ(a.limit, r.app.limit());
  EXPECT_EQ(a.start.nm(), 0);
  EXPECT_EQ(a.target.nm(), 5'000'000);
  EXPECT_EQ(a.omega_pct, 10);
  EXPECT_EQ(a.zeta_pct, 5);
  const double first_error_um = std::fabs(r.x_mm() - 5.0) * 1e3;
  auto hb = r.take<Heartbeat>();
  ASSERT_FALSE(hb.empty());
  EXPECT_EQ(hb.back().state, NodeState::idle);
  EXPECT_TRUE(hb.back().move_done);
  // From the rest at 5 mm to -2 mm.
  r.send(Move{-2000, 5, 50, 50});
  r.tick(3000);
  EXPECT_TRUE(r.take<Error>().empty());
  ASSERT_EQ(r.planner().asks.size(), 2u);
  // (The rest of the first one's Q16 hold: within gain / 2^17 of its target.)
  EXPECT_NEAR(r.planner().asks[1].start.nm(), 5'000'000, 509);
  EXPECT_EQ(r.planner().asks[1].target.nm(), -2'000'000);
  const double second_error_um = std::fabs(r.x_mm() + 2.0) * 1e3;
  r.raw(frame_id(kNode, Cmd::status), {}, true);
  r.tick(1);
  const auto st = r.take<can::Status>();
  ASSERT_EQ(st.size(), 1u);
  EXPECT_EQ(st[0].target_um, -2000);
  EXPECT_NEAR(st[0].position_um, -2000, 2);
  std::printf("figure can_node_robust_end_error_from_safe %.2f um (limit 2)\n", first_error_um);
  std::printf("figure can_node_robust_end_error_from_hold %.2f um (limit 2)\n", second_error_um);
  EXPECT_LE(first_error_um, 2.0);
  EXPECT_LE(second_error_um, 2.0);
  EXPECT_EQ(r.app.status().plans, 2u);
}

// While the planner works (here 5000 polls, 0.5 s), the motor holds where it is, the heartbeat
// says idle with move_done 0 (the latest accepted move is not done) and the Status's target is
// the robust one; the answer then plays.
TEST(CanNodeRobust, WhileThePlanIsComputedTheNodeHoldsAndIsNotDone) {
  RobustRig r;
  r.send(Move{2000, 0});
  r.tick(3000);
  ASSERT_NEAR(r.x_mm(), 2.0, 0.002);
  r.take<Heartbeat>();
  r.planner().delay = 5000;
  r.send(Move{6000, 5, 20, 0});
  r.tick(1);
  r.raw(frame_id(kNode, Cmd::status), {}, true);
  r.raw(frame_id(kNode, Cmd::heartbeat), {}, true);
  r.tick(4900);
  int done_while_pending = 0, heartbeats = 0;
  for (const Heartbeat& hb : r.take<Heartbeat>()) {
    ++heartbeats;
    EXPECT_EQ(hb.state, NodeState::idle);
    if (hb.move_done) ++done_while_pending;
  }
  const auto st = r.take<can::Status>();
  ASSERT_EQ(st.size(), 1u);
  EXPECT_EQ(st[0].target_um, 6000);
  EXPECT_NEAR(st[0].position_um, 2000, 2);
  EXPECT_NEAR(r.x_mm(), 2.0, 0.002) << "the coil moved before the plan came";
  EXPECT_TRUE(r.node.robust_pending());
  r.tick(3000);
  EXPECT_FALSE(r.node.robust_pending());
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_NEAR(r.x_mm(), 6.0, 0.002);
  const auto hb = r.take<Heartbeat>();
  ASSERT_FALSE(hb.empty());
  EXPECT_TRUE(hb.back().move_done);
  std::printf("figure can_node_robust_done_heartbeats_while_planning %d frames (limit 0)\n",
              done_while_pending);
  EXPECT_GE(heartbeats, 4);
  EXPECT_EQ(done_while_pending, 0);
  EXPECT_GE(r.planner().collects, 5000);
}

// The uncertainty fields: above 50 % out_of_range naming the field (the codec: signal 2 or 3);
// not 0 with profiles 0..4 likewise (the node). The planner is never asked, nothing moves.
TEST(CanNodeRobust, UncertaintyOutsideItsRangeOrWithAnotherProfileIsOutOfRange) {
  RobustRig r;
  r.tick(2);
  struct Case {
    Move move;
    std::uint16_t detail;
  };
  const Case cases[] = {{{5000, 5, 51, 0}, 2}, {{5000, 5, 0, 51}, 3}, {{5000, 5, 255, 255}, 2},
                        {{5000, 0, 10, 0}, 2}, {{5000, 1, 0, 10}, 3}, {{5000, 4, 1, 1}, 2},
                        {{5000, 0, 0, 50}, 3}, {{5000, 5, 60, 10}, 2}};
  int refused = 0;
  for (const Case& c : cases) {
    r.send(c.move);
    r.tick(20);
    const Error e = r.only_error();
    EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::move));
    EXPECT_EQ(e.reason, Reason::out_of_range) << int{c.move.profile} << " " << int{c.move.robust_omega_pct};
    EXPECT_EQ(e.detail, c.detail) << int{c.move.profile} << " " << int{c.move.robust_omega_pct};
    if (e.reason == Reason::out_of_range && e.detail == c.detail) ++refused;
  }
  r.tick(2000);
  std::printf("figure can_node_robust_bad_uncertainty_refused %d frames (limit 8)\n", refused);
  EXPECT_EQ(refused, 8);
  EXPECT_TRUE(r.planner().asks.empty());
  EXPECT_EQ(r.x_mm(), 0.0);
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
}

// Not at rest (moving; a move handed to the App in the same poll): busy, detail 1. In the fault
// state: faulted. A target the limit cannot hold: not_holdable. The planner is never asked.
TEST(CanNodeRobust, NotAtRestIsBusyFaultedIsFaultedAndNothingIsAsked) {
  RobustRig r;
  r.send(Move{8000, 0});
  r.tick(40);  // under way
  r.send(Move{1000, 5, 10, 0});
  r.tick(1);
  Error e = r.only_error();
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyNotAtRest);
  r.tick(3000);
  ASSERT_NEAR(r.x_mm(), 8.0, 0.002) << "the busy robust Move changed the move under way";
  // A move and a robust Move in one poll: the robust one would plan from the rest the App's
  // status still shows.
  r.send(Move{4000, 0});
  r.send(Move{1000, 5, 10, 0});
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyNotAtRest);
  r.tick(3000);
  EXPECT_NEAR(r.x_mm(), 4.0, 0.002);
  r.send(Move{60'000, 5, 10, 0});
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::not_holdable);
  EXPECT_EQ(e.detail, 1);
  r.send(Estop{});
  r.tick(2);
  r.send(Move{1000, 5, 10, 0});
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::faulted);
  // Cleared, the bridge off, the coil still coasting back toward 0: not at rest.
  r.send(ClearFault{});
  r.tick(5);
  r.send(Move{1000, 5, 10, 0});
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyNotAtRest);
  std::printf("figure can_node_robust_asks_when_refused %zu asks (limit 0)\n", r.planner().asks.size());
  EXPECT_TRUE(r.planner().asks.empty());
  // Once it has come to rest at 0 (the estimate within 1 um), it is taken.
  r.tick(20'000);
  r.take<Error>();
  r.send(Move{1000, 5, 10, 0});
  r.tick(3000);
  EXPECT_TRUE(r.take<Error>().empty());
  ASSERT_EQ(r.planner().asks.size(), 1u);
  EXPECT_EQ(r.planner().asks[0].start.nm(), 0);
  EXPECT_NEAR(r.x_mm(), 1.0, 0.002);
}

// With a static curve (AppConfig::curve) the robust Move's hold check is the curve's, and the ask
// carries the curve for the host planner's request: here a table of 20 mm per full duty, where
// the model's gain (66.7) would hold 15 mm at 22.5 % (within the 60 % limit), the curve needs 75 %.
TEST(CanNodeRobust, WithACurveTheHoldCheckAndTheAskAreTheCurves) {
  const CurvePoint points[] = {{Duty::from_q16(-32'768), PositionNm{-10'000'000}},
                               {Duty::from_q16(32'768), PositionNm{10'000'000}}};
  const Curve curve = make_curve(points).value();
  const Model model = make_model(ModelSpec{50'000'000, 300'000, 66'666'667, 100}).value();
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, 65536};
  hal::SpinLock lock;
  Dog dog;
  TestApp app{bridge, dog, lock, model, AppConfig{Duty::from_centi_pct(6000), Ticks{4}, Ticks{0}, &curve}};
  app.start();
  Store store;
  Node<TestApp, Store, FakePlanner> node{app, params_for(kNode), store};
  node.robust_planner().answer_as = RobustState::refused;
  Port port;
  const auto errors = [&] {
    std::vector<Error> out;
    for (const CanFrame& f : port.sent)
      if (f.id == frame_id(kNode, Cmd::error)) out.push_back(decode<Error>(f).msg);
    port.sent.clear();
    return out;
  };
  const auto tick = [&](int n) {
    for (int i = 0; i < n; ++i) {
      app.on_tick();
      app.poll();
      node.poll(port);
      clock.advance();
    }
  };
  tick(2);
  errors();
  node.receive(encode(kNode, Move{15'000, 5, 10, 0}));
  tick(1);
  auto e = errors();
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(e[0].reason, Reason::not_holdable);
  EXPECT_TRUE(node.robust_planner().asks.empty());
  node.receive(encode(kNode, Move{5'000, 5, 10, 0}));
  tick(2);
  ASSERT_EQ(node.robust_planner().asks.size(), 1u);
  EXPECT_EQ(node.robust_planner().asks[0].curve, &curve);
  EXPECT_EQ(node.robust_planner().asks[0].target.nm(), 5'000'000);
  e = errors();
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(e[0].reason, Reason::infeasible);  // the fake planner's refusal
}

// The planner's refusal is the Error (its reason and detail), and nothing moves; a refusal for
// a solver failure likewise (plan_failed 256, the host planner's).
TEST(CanNodeRobust, APlannerRefusalIsTheErrorAndNothingMoves) {
  RobustRig r;
  r.tick(2);
  r.planner().answer_as = RobustState::refused;
  r.planner().delay = 30;
  r.send(Move{5000, 5, 50, 50});
  r.tick(100);
  Error e = r.only_error();
  EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::move));
  EXPECT_EQ(e.reason, Reason::infeasible);
  EXPECT_EQ(e.detail, 0);
  r.planner().reason = Reason::plan_failed;
  r.planner().detail = kRobustPlannerFailed;
  r.send(Move{5000, 5, 10, 0});
  r.tick(100);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::plan_failed);
  EXPECT_EQ(e.detail, 256);
  r.tick(2000);
  EXPECT_EQ(r.x_mm(), 0.0);
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
  EXPECT_EQ(r.app.status().plans, 0u);
}

// A command that moves (a Move, Stop, complete Stages, Estop, ClearFault) while the plan is
// computed replaces it: the planner is told (cancel), its answer never plays; a second robust
// Move replaces the first (the answer is the latest's).
TEST(CanNodeRobust, ALaterCommandReplacesAPlanStillBeingComputed) {
  RobustRig r;
  r.tick(2);
  r.planner().delay = 200;
  r.send(Move{5000, 5, 10, 0});
  r.tick(50);
  r.send(Move{1000, 0});
  r.tick(3000);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_EQ(r.planner().cancels, 1);
  EXPECT_NEAR(r.x_mm(), 1.0, 0.002) << "the replaced robust plan played";
  // Robust, then robust again: the second's target.
  r.send(Move{4000, 5, 10, 0});
  r.tick(50);
  r.send(Move{-3000, 5, 10, 0});
  r.tick(3500);
  EXPECT_TRUE(r.take<Error>().empty());
  ASSERT_EQ(r.planner().asks.size(), 3u);
  EXPECT_EQ(r.planner().asks[2].start.nm(), 1'000'000);
  EXPECT_NEAR(r.x_mm(), -3.0, 0.002);
  // Robust, then Stages, Stop, Estop: each one cancels it.
  r.send(Move{2000, 5, 10, 0});
  r.tick(20);
  r.send(Stages{0, 1, -750, 0});
  r.tick(10'000);  // (a single hold stage rings: 1 s to rest)
  EXPECT_EQ(r.planner().cancels, 2);
  EXPECT_NEAR(r.x_mm(), -kGain * 0.075 * 1e3, 0.002);
  r.send(Move{2000, 5, 10, 0});
  r.tick(20);
  r.send(Stop{});
  r.tick(3000);
  EXPECT_EQ(r.planner().cancels, 3);
  EXPECT_NEAR(r.x_mm(), -kGain * 0.075 * 1e3, 0.002);
  r.send(Move{2000, 5, 10, 0});
  r.tick(20);
  r.send(Estop{});
  r.tick(3000);
  EXPECT_EQ(r.planner().cancels, 4);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
  EXPECT_EQ(r.app.status().state, AppState::fault);
  std::printf("figure can_node_robust_cancels %d asks (limit 4)\n", r.planner().cancels);
}

}  // namespace

namespace {

// ---- the calibration recording: Calibrate, RecordRead, RecordInfo, RecordExcitation, RecordScale ----

using RecordRig = RigOf<NullRobustPlanner, 600>;

CanFrame remote_of(Cmd c) {
  CanFrame f;
  f.id = frame_id(kNode, c);
  f.remote = true;
  return f;
}
template <class T, class Rig>
T asked(Rig& r, Cmd c) {
  r.template take<T>();
  r.node.receive(remote_of(c));
  r.tick(1);
  const auto got = r.template take<T>();
  EXPECT_EQ(got.size(), 1u) << "no answer to a remote frame of command " << static_cast<int>(c);
  return got.empty() ? T{} : got.back();
}
// Samples [0, count) read back through RecordRead, `frames` frames a read.
std::vector<std::uint16_t> read_out(RecordRig& r, std::uint16_t count, std::uint8_t frames = 20) {
  std::vector<std::uint16_t> out(count, 0);
  std::vector<bool> have(count, false);
  for (std::uint32_t at = 0; at < count; at += 3u * frames) {
    r.send(RecordRead{static_cast<std::uint16_t>(at), frames});
    r.tick(frames / 8 + 2);
    for (const RecordData& d : r.take<RecordData>())
      for (std::size_t k = 0; k < 3; ++k)
        if (d.index + k < count) {
          out[d.index + k] = d.codes[k];
          have[d.index + k] = true;
        }
  }
  for (std::size_t k = 0; k < count; ++k) EXPECT_TRUE(have[k]) << "sample " << k << " never came";
  return out;
}
double q16_duty(std::int32_t centi) { return Duty::from_centi_pct(centi).q16() / 65536.0; }

// A board's node (the null recorder): every message of the recording is unsupported, detail 0,
// whatever its length (a board does not decode them); the node messages' data frames are
// unknown_command as Status's; nothing moves.
TEST(CanNodeRecording, WithoutARecorderTheRecordingIsUnsupported) {
  static_assert(std::is_empty_v<NullRecorder>, "the null recorder takes no room in the node");
  Rig r;
  r.tick(2);
  struct Case {
    CanFrame frame;
    Cmd command;
    Reason reason;
  };
  CanFrame short_calibrate = encode(kNode, Calibrate{3000, 100, 500});
  short_calibrate.len = 2;
  const Case cases[] = {{encode(kNode, Calibrate{3000, 100, 500}), Cmd::calibrate, Reason::unsupported},
                        {short_calibrate, Cmd::calibrate, Reason::unsupported},
                        {encode(kNode, RecordRead{0, 10}), Cmd::record_read, Reason::unsupported},
                        {remote_of(Cmd::record_info), Cmd::record_info, Reason::unsupported},
                        {remote_of(Cmd::record_excitation), Cmd::record_excitation, Reason::unsupported},
                        {remote_of(Cmd::record_scale), Cmd::record_scale, Reason::unsupported},
                        {encode(kNode, RecordInfo{}), Cmd::record_info, Reason::unknown_command},
                        {remote_of(Cmd::record_data), Cmd::record_data, Reason::unknown_command}};
  int unsupported = 0;
  for (const Case& c : cases) {
    r.port.sent.clear();
    r.node.receive(c.frame);
    r.tick(20);
    const Error e = r.only_error();
    EXPECT_EQ(e.command, static_cast<std::uint8_t>(c.command));
    EXPECT_EQ(e.reason, c.reason) << "command " << static_cast<int>(c.command);
    if (e.reason == Reason::unsupported) {
      EXPECT_EQ(e.detail, 0);
      ++unsupported;
    }
  }
  r.tick(2000);
  std::printf("figure can_node_recording_unsupported_on_a_board %d frames (limit 6)\n", unsupported);
  EXPECT_EQ(unsupported, 6);
  EXPECT_EQ(r.x_mm(), 0.0);
  EXPECT_EQ(r.bridge.applied_duty(), 0.0);
}

// The alignment, with a code source that returns the number of the tick reading it: sample k is
// read on the tick that applies the doublet's duty[k] (+D for T ticks, -D for T, then the held
// duty), one sample a tick, and the tick before sample 0 had the held duty. From the safe state
// (held 0, the bridge off before: enabled for the doublet and holding 0 after), then from the
// hold of a move.
TEST(CanNodeRecording, SampleKIsReadOnTheTickThatAppliesDutyK) {
  RecordRig r;
  r.tick(2);
  RecordInfo info = asked<RecordInfo>(r, Cmd::record_info);
  EXPECT_EQ(info.state, RecordState::none);
  EXPECT_EQ(info.capacity, 600);
  int misaligned = 0;
  struct Run {
    std::int16_t duty;
    std::uint16_t ticks, samples;
    double held;
  };
  const Run runs[] = {{3000, 40, 300, 0.0}, {-2500, 25, 200, 0.06}};
  for (const Run& run : runs) {
    if (run.held != 0.0) {
      r.send(Move{4000, 0});  // 4 mm: held by 6.00 %
      r.tick(3000);
    }
    r.send(Calibrate{run.duty, run.ticks, run.samples});
    r.tick(1);
    info = asked<RecordInfo>(r, Cmd::record_info);
    EXPECT_EQ(info.state, RecordState::armed);  // the doublet starts a lead later, as a move does
    EXPECT_EQ(info.samples, run.samples);
    r.tick(run.samples + 20);
    EXPECT_TRUE(r.take<Error>().empty());
    info = asked<RecordInfo>(r, Cmd::record_info);
    EXPECT_EQ(info.state, RecordState::done);
    EXPECT_EQ(info.count, run.samples);
    const RecordExcitation ex = asked<RecordExcitation>(r, Cmd::record_excitation);
    EXPECT_EQ(ex.duty_pct_x100, run.duty);
    EXPECT_EQ(ex.doublet_ticks, run.ticks);
    EXPECT_EQ(ex.held_pct_x100, static_cast<std::int16_t>(std::lround(run.held * 10'000)));
    EXPECT_EQ(ex.tick_us, 100);
    const std::vector<std::uint16_t> codes = read_out(r, run.samples);
    const double held = ex.held_pct_x100 == 0 ? 0.0 : q16_duty(ex.held_pct_x100);
    ASSERT_GT(codes[0], 0);
    EXPECT_NEAR(r.duty_of_tick[codes[0] - 1u], held, 1e-4) << "the tick before sample 0";
    for (std::size_t k = 0; k < codes.size(); ++k) {
      const double want = k < run.ticks        ? q16_duty(run.duty)
                          : k < 2u * run.ticks ? -q16_duty(run.duty)
                                               : held;
      const bool ok = codes[k] == codes[0] + k && std::fabs(r.duty_of_tick[codes[k]] - want) < 1e-4;
      if (!ok) ++misaligned;
      EXPECT_TRUE(ok) << "sample " << k << ": tick " << codes[k] << ", duty " << r.duty_of_tick[codes[k]]
                      << " (duty[k] " << want << ")";
      if (!ok) break;
    }
  }
  // After the doublet the held duty holds: the coil is back at its rest.
  r.tick(10'000);
  EXPECT_NEAR(r.x_mm(), 4.0, 0.01);
  const RecordScale scale = asked<RecordScale>(r, Cmd::record_scale);
  EXPECT_EQ(scale.adc_bits, 14);
  EXPECT_EQ(scale.zero_code, 8000);
  EXPECT_EQ(scale.span_ma, 20'000u);
  std::printf("figure can_node_recording_misaligned_samples %d samples (limit 0)\n", misaligned);
  EXPECT_EQ(misaligned, 0);
}

// Every refusal with its reason and detail, and nothing moves or records: the node's limit and
// capacity (out_of_range 0, 2), the codec's ranges, the length, the broadcast, a remote frame; not
// at rest (busy 1: moving, a Move in the same poll, coasting after a fault), faulted, a recording
// in progress (busy 2); a read before any sample (out_of_range 0).
TEST(CanNodeRecording, RefusalsSayWhyAndNothingMoves) {
  RecordRig r;
  r.tick(2);
  struct Case {
    CanFrame frame;
    Reason reason;
    std::uint16_t detail;
  };
  CanFrame short_calibrate = encode(kNode, Calibrate{3000, 10, 100});
  short_calibrate.len = 5;
  CanFrame remote_calibrate = encode(kNode, Calibrate{3000, 10, 100});
  remote_calibrate.remote = true;
  const Case cases[] = {{encode(kNode, Calibrate{6001, 10, 100}), Reason::out_of_range, 0},
                        {encode(kNode, Calibrate{-6001, 10, 100}), Reason::out_of_range, 0},
                        {encode(kNode, Calibrate{3000, 10, 601}), Reason::out_of_range, 2},
                        {encode(kNode, Calibrate{3000, 0, 100}), Reason::out_of_range, 1},
                        {encode(kNode, Calibrate{3000, 10, 0}), Reason::out_of_range, 2},
                        {encode(kNode, Calibrate{10'001, 10, 100}), Reason::out_of_range, 0},
                        {short_calibrate, Reason::wrong_length, 5},
                        {encode(kBroadcast, Calibrate{3000, 10, 100}), Reason::not_broadcast, 0},
                        {remote_calibrate, Reason::unsupported, 0},
                        {encode(kNode, RecordRead{0, 1}), Reason::out_of_range, 0},
                        {encode(kNode, RecordRead{0, 0}), Reason::out_of_range, 1}};
  for (const Case& c : cases) {
    r.port.sent.clear();
    r.node.receive(c.frame);
    r.tick(20);
    const Error e = r.only_error();
    EXPECT_EQ(e.reason, c.reason) << "frame " << c.frame.id << " len " << int{c.frame.len};
    EXPECT_EQ(e.detail, c.detail) << "frame " << c.frame.id;
  }
  EXPECT_EQ(asked<RecordInfo>(r, Cmd::record_info).state, RecordState::none);
  // Not at rest.
  r.send(Move{5000, 0});
  r.tick(40);
  r.send(Calibrate{3000, 10, 100});
  r.tick(1);
  Error e = r.only_error();
  EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::calibrate));
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyNotAtRest);
  r.tick(3000);
  r.send(Move{3000, 0});
  r.send(Calibrate{3000, 10, 100});  // in the same poll: the status still shows the rest before
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyNotAtRest);
  r.tick(3000);
  EXPECT_NEAR(r.x_mm(), 3.0, 0.002);
  // A recording in progress (the doublet over, the held duty holding, the recording going on).
  r.send(Calibrate{3000, 10, 500});
  r.tick(100);
  const RecordInfo info = asked<RecordInfo>(r, Cmd::record_info);
  EXPECT_EQ(info.state, RecordState::recording);
  r.send(Calibrate{3000, 10, 100});
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyRecording);
  r.send(RecordRead{600, 1});  // past the samples recorded so far
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.command, static_cast<std::uint8_t>(Cmd::record_read));
  EXPECT_EQ(e.reason, Reason::out_of_range);
  EXPECT_EQ(e.detail, 0);
  r.tick(500);
  EXPECT_EQ(asked<RecordInfo>(r, Cmd::record_info).state, RecordState::done);
  // Faulted; then cleared with the coil coasting (the bridge off): not at rest.
  r.send(Estop{});
  r.tick(2);
  r.send(Calibrate{3000, 10, 100});
  r.tick(1);
  EXPECT_EQ(r.only_error().reason, Reason::faulted);
  r.send(ClearFault{});
  r.tick(5);
  r.send(Calibrate{3000, 10, 100});
  r.tick(1);
  e = r.only_error();
  EXPECT_EQ(e.reason, Reason::busy);
  EXPECT_EQ(e.detail, kBusyNotAtRest);
  // At the reported limit (60.00 %): taken, once at rest at 0.
  r.tick(30'000);
  r.take<Error>();
  r.send(Calibrate{6000, 10, 100});
  r.tick(200);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_EQ(asked<RecordInfo>(r, Cmd::record_info).state, RecordState::done);
}

// Another profile starting (a Move), or a fault (an Estop), ends a recording early: stopped, and
// the samples so far stay readable (one a tick, the doublet's); a Move handed to the node before
// the doublet starts withdraws it: stopped with none, the Move plays.
TEST(CanNodeRecording, ARecordingEndsEarlyWhenAnotherProfileStartsOrAFaultComes) {
  RecordRig r;
  r.tick(2);
  r.send(Calibrate{3000, 20, 500});
  r.tick(100);
  r.send(Move{2000, 0});
  r.tick(50);
  RecordInfo info = asked<RecordInfo>(r, Cmd::record_info);
  EXPECT_EQ(info.state, RecordState::stopped);
  EXPECT_GE(info.count, 90);
  EXPECT_LE(info.count, 150);
  const std::uint16_t by_move = info.count;
  std::vector<std::uint16_t> codes = read_out(r, info.count);
  for (std::size_t k = 0; k < codes.size(); ++k) ASSERT_EQ(codes[k], codes[0] + k);
  // The first tick not recorded plays the move's first stage, no longer the held duty (0).
  EXPECT_EQ(r.duty_of_tick[codes.back()], 0.0);
  EXPECT_NE(r.duty_of_tick[codes.back() + 1u], 0.0);
  r.tick(3000);
  EXPECT_NEAR(r.x_mm(), 2.0, 0.002);
  // An Estop during the doublet.
  r.send(Calibrate{2000, 100, 500});
  r.tick(60);
  r.send(Estop{});
  r.tick(5);
  info = asked<RecordInfo>(r, Cmd::record_info);
  EXPECT_EQ(info.state, RecordState::stopped);
  EXPECT_GT(info.count, 40);
  EXPECT_LT(info.count, 70);
  const std::uint16_t by_estop = info.count;
  EXPECT_EQ(read_out(r, info.count).size(), info.count);
  // Withdrawn before its doublet started (the lead is 4 ticks).
  r.send(ClearFault{});
  r.tick(30'000);
  r.send(Calibrate{2000, 100, 500});
  r.tick(1);
  r.send(Move{1000, 0});
  r.tick(5);
  info = asked<RecordInfo>(r, Cmd::record_info);
  EXPECT_EQ(info.state, RecordState::stopped);
  EXPECT_EQ(info.count, 0);
  r.tick(3000);
  EXPECT_TRUE(r.take<Error>().empty());
  EXPECT_NEAR(r.x_mm(), 1.0, 0.002);
  std::printf("figure can_node_recording_samples_before_a_move %u samples (limit 90..150)\n", by_move);
  std::printf("figure can_node_recording_samples_before_an_estop %u samples (limit 40..70)\n", by_estop);
}

// A read-out while it records sends what has been recorded when the RecordRead came, at most 8
// frames a poll, after the heartbeat; a full port holds it back and loses nothing.
TEST(CanNodeRecording, ReadOutWhileRecordingAndAFullPortLosesNothing) {
  RecordRig r;
  r.tick(2);
  r.send(Calibrate{2000, 30, 600});
  r.tick(200);
  const RecordInfo info = asked<RecordInfo>(r, Cmd::record_info);
  ASSERT_EQ(info.state, RecordState::recording);
  // The RecordRead is taken on the next tick's poll, after that tick's sample.
  const std::uint16_t count = static_cast<std::uint16_t>(info.count + 1);
  r.send(RecordRead{0, 255});
  r.tick(1);
  const auto first = r.take<RecordData>();
  EXPECT_EQ(first.size(), kRecordFramesPerPoll);
  r.port.full = true;
  r.tick(100);
  r.port.full = false;
  r.tick(100);
  std::vector<RecordData> frames = first;
  for (const RecordData& d : r.take<RecordData>()) frames.push_back(d);
  const std::size_t expected = (count + 2u) / 3u;  // up to the count when the read came
  EXPECT_EQ(frames.size(), expected);
  std::uint16_t at = 0;
  for (const RecordData& d : frames) {
    EXPECT_EQ(d.index, at);
    for (std::size_t k = 0; k < 3; ++k) {
      if (at + k < count) {
        EXPECT_EQ(d.codes[k], frames[0].codes[0] + at + k);
      } else {
        EXPECT_EQ(d.codes[k], 0) << "a code past the count when the read came";
      }
    }
    at = static_cast<std::uint16_t>(at + 3);
  }
  EXPECT_FALSE(r.take<Heartbeat>().empty());
  EXPECT_EQ(r.node.counters().tx_dropped, 0u);
  std::printf("figure can_node_recording_frames_while_recording %zu frames (limit %zu)\n", frames.size(),
              expected);
}

}  // namespace
