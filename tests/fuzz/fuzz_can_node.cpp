// libFuzzer target: the CAN node (can_node.hpp) in front of the real application on the fake
// bridge, fed a sequence of frames built from the input and interleaved with ticks, main-loop
// passes and port events; and the codec's unpack/decode of the messages on every frame.
// scripts/fuzz.sh builds and runs it (clang, -fsanitize=fuzzer,address,undefined).
//
// Input: records, each starting with one byte `op`:
//   op & 3 == 0  a frame, received only            [id_lo] [hi] [data: min(len, 8) bytes]
//   op & 3 == 1  a frame, then one main-loop pass   (the same)
//                  id = id_lo | (hi & 7) << 8, remote = hi & 8, len = hi >> 4 (0..15: as a
//                  transport could hand it; bxCAN clamps 9..15 to 8, the node must not care)
//   op & 3 == 2  ticks: v = op >> 2, 1 + 4 * (v & 15) ticks, each the tick interrupt and the App's
//                  main loop, with the node's poll every 1 << (v >> 4) ticks (1, 2, 4 or 8: a
//                  main loop as fast as the tick, or slower) and after the last
//   op & 3 == 3  port: op >> 2 bit 0 the port full, bits 1..2 the bus state, bit 3 the store fails
// Ticks are capped per input (kMaxTicks) so one execution stays short.
//
// The node has a robust planner (Move profile 5) as ldm-node's, with the LP replaced by the
// firmware's own optimal move (FuzzPlanner: the answer after 0..3 polls, a refusal or a plan,
// chosen by the Move's uncertainty fields); the boards' null planner only answers unsupported.
//
// Invariants (__builtin_trap on violation):
//   - the bridge never drives beyond the duty limit, and is off in the fault state and right
//     after an Estop frame for this node or the broadcast is received;
//   - every frame the node sends is a node message (Heartbeat, Error, ParamValue, Status,
//     CurveInfo) with this node's id, a data frame of its exact length, that the node's own codec
//     decodes;
//   - while a robust Move is planned, no heartbeat composed then says move_done (one that waited
//     for a full port says what it said when it was due); the planner is only asked
//     what the node may ask (the App's calibration and limit, uncertainty within 0..50 %) and
//     collected from while an ask is pending;
//   - unpack of every message agrees with the table: wrong_length exactly when the length
//     differs, out_of_range naming the first signal outside its range, and a valid frame's
//     values packed again give back the frame's signal bits.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/can_protocol.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/fake_can.hpp"
#include "ldm/hal/lock.hpp"

namespace {

using namespace ldm;
using namespace ldm::can;

constexpr std::uint8_t kNode = 1;
// 1 ms ticks (the node's largest tick_us), so that a short input covers whole moves (tens of
// ms), the heartbeat (100 ms) and the watchdog (from 1 ms): at most 0.15 s per input.
constexpr int kMaxTicks = 150;

#define FUZZ_CHECK(cond)           \
  do {                             \
    if (!(cond)) __builtin_trap(); \
  } while (0)

using Dog = hal::FakeWatchdog;
using FuzzApp = App<hal::FakeBridge, Dog, hal::SpinLock>;

using Port = hal::FakeCanPort;

struct Store {
  std::uint16_t code = 0;
  std::uint16_t save(const NodeParams&) { return code; }
};

NodeParams params() {
  NodeParams p;
  p.omega_urad_s = 50'000'000;
  p.zeta_ppm = 300'000;
  p.gain_nm_per_duty = 66'666'667;
  p.duty_limit_pct_x100 = 6000;
  p.tick_us = 1000;
  p.node_id = kNode;
  return p;
}

const Model& model() {
  static const Model m = make_model(ModelSpec{50'000'000, 300'000, 66'666'667, 1000}).value();
  return m;
}

// The typed decode of the message of `cmd` agrees with unpack (`u`), and its message gives
// back the values.
template <class... T>
void check_typed(Cmd cmd, const CanFrame& f, const Unpacked& u) {
  (
      [&] {
        if (T::kCmd != cmd) return;
        const Decoded<T> d = decode<T>(f);
        FUZZ_CHECK(d.reason == u.reason && d.bad == u.bad);
        if (d.ok()) FUZZ_CHECK(d.msg.to_values() == u.values);
      }(),
      ...);
}

// The codec on one frame, read as one message of the table: the frame's own command's, or for a
// command number no message has, message (number - 1) mod 13 (so the fuzzer reaches every
// message through any id).
void check_unpack(const CanFrame& f) {
  const Message& m = kMessages[(command_of(f.id) + kMessages.size() - 1) % kMessages.size()];
  const Unpacked u = unpack(m, f);
  FUZZ_CHECK((u.reason == Reason::wrong_length) == (f.len != m.len));
  if (u.reason != Reason::wrong_length) {
    FUZZ_CHECK(u.reason == Reason::none || u.reason == Reason::out_of_range);
    std::uint64_t mask = 0;
    for (unsigned i = 0; i < m.signal_count; ++i) {
      const Signal& s = m.signals[i];
      const bool inside = u.values[i] >= s.min && u.values[i] <= s.max;
      if (u.reason == Reason::out_of_range && i == u.bad) {
        FUZZ_CHECK(!inside);
      } else if (u.reason == Reason::none || i < u.bad) {
        FUZZ_CHECK(inside);
      }
      mask |= ((std::uint64_t{1} << s.bits) - 1) << s.start;
    }
    if (u.reason == Reason::out_of_range) FUZZ_CHECK(u.bad < m.signal_count);
    if (u.reason == Reason::none) {
      const CanFrame again = pack(m, node_of(f.id), u.values);
      FUZZ_CHECK((payload_word(again) & mask) == (payload_word(f) & mask));
      FUZZ_CHECK((payload_word(again) & ~mask) == 0);
    }
  }
  check_typed<Heartbeat, Estop, Error, Move, PaperTimes, Stages, Stop, ClearFault, GetParam, SetParam,
              ParamValue, SaveParams, can::Status>(m.cmd, f, u);
}

// The answer after omega_pct % 4 polls (0: at once); zeta_pct odd: infeasible; omega_pct 50:
// unsupported (as the boards answer); else the optimal move from the ask's start to its target,
// or plan_failed (256) when the firmware's planner has none.
struct FuzzPlanner {
  static constexpr bool kSupported = true;
  RobustAsk asked{};
  int left = -1;  // polls before the answer; -1: nothing pending

  RobustState ask(const RobustAsk& a, RobustAnswer& out) {
    FUZZ_CHECK(a.model.omega_urad_s == model().spec().omega_urad_s &&
               a.model.gain_nm_per_duty == model().spec().gain_nm_per_duty &&
               a.model.tick_us == model().spec().tick_us);
    FUZZ_CHECK(a.omega_pct <= kMaxRobustPct && a.zeta_pct <= kMaxRobustPct);
    asked = a;
    left = a.omega_pct % 4;
    return collect(out);
  }
  RobustState collect(RobustAnswer& out) {
    FUZZ_CHECK(left >= 0);
    if (left > 0) {
      --left;
      return RobustState::pending;
    }
    left = -1;
    if (asked.zeta_pct % 2 == 1 || asked.omega_pct == kMaxRobustPct) {
      out.reason = asked.omega_pct == kMaxRobustPct ? Reason::unsupported : Reason::infeasible;
      out.detail = asked.omega_pct == kMaxRobustPct ? kRobustProfile : 0;
      return RobustState::refused;
    }
    const auto plan = plan_optimal(model(), State{asked.start.nm(), 0}, asked.target, asked.limit);
    if (!plan.ok()) {
      out.reason = Reason::plan_failed;
      out.detail = kRobustPlannerFailed;
      return RobustState::refused;
    }
    out.profile = plan.value().profile;
    return RobustState::planned;
  }
  void cancel() { left = -1; }
};

struct Rig {
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, 65536};
  hal::SpinLock lock;
  Dog dog;
  FuzzApp app{bridge, dog, lock, model(), AppConfig{Duty::from_centi_pct(6000), Ticks{4}, Ticks{0}}};
  Store store;
  NodeParams p = params();
  Node<FuzzApp, Store, FuzzPlanner> node{app, p, store};
  Port port;
  int ticks = 0;
  bool full_since_planning = false;

  Rig() { app.start(); }

  // The bridge's compare never above the limit's; off in the fault state.
  void check_bridge() const {
    const std::uint64_t limit_counts =
        (std::uint64_t{static_cast<std::uint32_t>(app.limit().q16())} * bridge.period_counts() +
         Duty::kOne / 2) >>
        16;
    if (bridge.enabled()) FUZZ_CHECK(bridge.compare() <= limit_counts);
    if (app.scheduler().state() == SchedulerState::fault) FUZZ_CHECK(!bridge.enabled());
  }
  // Every frame sent since the last check; `planning`: a robust Move was planned all the while.
  void check_sent(bool planning) {
    for (const CanFrame& f : port.sent) {
      FUZZ_CHECK(f.id <= CanFrame::kMaxId);
      FUZZ_CHECK(node_of(f.id) == kNode);
      FUZZ_CHECK(!f.remote);
      const Message* m = message_of(command_of(f.id));
      FUZZ_CHECK(m != nullptr && m->sender == Sender::node);
      FUZZ_CHECK(f.len == m->len);
      for (unsigned i = f.len; i < 8; ++i) FUZZ_CHECK(f.data[i] == 0);
      FUZZ_CHECK(unpack(*m, f).reason == Reason::none);
      if (m->cmd == Cmd::error) {
        const Decoded<Error> e = decode<Error>(f);
        FUZZ_CHECK(e.ok());
        FUZZ_CHECK(e.msg.reason != Reason::none);
        FUZZ_CHECK(e.msg.command <= 0x1F);
      }
      if (m->cmd == Cmd::heartbeat && planning) FUZZ_CHECK(!decode<Heartbeat>(f).msg.move_done);
    }
    port.sent.clear();
  }
  // Whether every frame the next node poll sends was composed while a robust Move was planned:
  // it was planned before the poll (and stays so, checked after), and the port has not been full
  // since the planning began (a heartbeat due earlier may wait for a full port, and leave later
  // with what it said then).
  bool planning_before_poll() {
    const bool planning = node.robust_pending();
    if (!planning) full_since_planning = false;
    full_since_planning = full_since_planning || port.full;
    return planning && !full_since_planning;
  }
  void poll() {
    const bool planning = planning_before_poll();
    node.poll(port);
    check_sent(planning && node.robust_pending());
    check_bridge();
  }
  void tick(bool poll_node = true) {
    app.on_tick();
    app.poll();
    const bool planning = poll_node && planning_before_poll();
    if (poll_node) node.poll(port);
    clock.advance();
    ++ticks;
    check_sent(planning && node.robust_pending());
    check_bridge();
  }
  void receive(const CanFrame& f) {
    node.receive(f);
    const std::uint8_t to = node_of(f.id);
    if (command_of(f.id) == static_cast<std::uint8_t>(Cmd::estop) && !f.remote && f.len == 0 &&
        (to == kNode || to == kBroadcast))
      FUZZ_CHECK(!bridge.enabled());
    check_bridge();
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Rig r;
  std::size_t at = 0;
  auto next = [&](std::uint8_t& b) {
    if (at >= size) return false;
    b = data[at++];
    return true;
  };
  std::uint8_t op = 0;
  while (next(op)) {
    switch (op & 3) {
      case 0:
      case 1: {
        std::uint8_t lo = 0, hi = 0;
        if (!next(lo) || !next(hi)) break;
        CanFrame f;
        f.id = static_cast<std::uint16_t>(lo | (hi & 7) << 8);
        f.remote = (hi & 8) != 0;
        f.len = static_cast<std::uint8_t>(hi >> 4);
        const unsigned bytes = f.len > 8 ? 8u : f.len;
        for (unsigned i = 0; i < bytes && !f.remote; ++i)
          if (!next(f.data[i])) break;
        check_unpack(f);
        r.receive(f);
        if ((op & 3) == 1) r.poll();
        break;
      }
      case 2: {
        const unsigned v = op >> 2;
        const int n = 1 + 4 * static_cast<int>(v & 15);
        const int every = 1 << (v >> 4);
        for (int i = 0; i < n && r.ticks < kMaxTicks; ++i) r.tick(i % every == every - 1 || i == n - 1);
        break;
      }
      case 3: {
        const unsigned v = op >> 2;
        r.port.full = (v & 1) != 0;
        r.port.state = static_cast<hal::CanBusState>((v >> 1) & 3);
        r.store.code = (v & 8) != 0 ? 7 : 0;
        r.poll();
        break;
      }
    }
  }
  // Let whatever was commanded play out a little, with the port free.
  r.port.full = false;
  for (int i = 0; i < 8 && r.ticks < kMaxTicks + 8; ++i) r.tick();
  return 0;
}
