// The serial line in front of the CAN node (boards/common/serial_node.hpp) on the host: a fake
// USART (bytes in, a bounded transmit ring out), the real SLCAN adapter, node and App on the fake
// bridge. Checks the adapter's answers, the node's frames as lines only while the channel is open,
// that a line is taken only when its answer fits (none is lost), the frames per pass, what the
// hooks see, and the F flags after lost bytes.
#include <gtest/gtest.h>

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/can_protocol.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/hal/slcan.hpp"
#include "node_params.hpp"
#include "serial_node.hpp"

namespace {

using namespace ldm;

using Dog = hal::FakeWatchdog;
using TestApp = App<hal::FakeBridge, Dog, hal::SpinLock>;
using TestNode = can::Node<TestApp, can::NoParamStore>;

// The main loop's side of a USART: received bytes waiting, a transmit ring of `capacity` that
// the test drains to the wire.
struct FakeLine {
  struct Counters {
    std::uint32_t overruns = 0, framing_errors = 0, noise_errors = 0, rx_dropped = 0;
  };
  std::deque<std::uint8_t> rx;
  std::string queued;  // in the transmit ring
  std::string wire;    // sent
  std::size_t capacity = 127;
  Counters lost;
  int reads = 0;

  bool read(std::uint8_t& b) {
    if (rx.empty()) return false;
    b = rx.front();
    rx.pop_front();
    ++reads;
    return true;
  }
  bool write(const std::uint8_t* p, std::size_t n) {
    if (n > tx_free()) return false;
    queued.append(reinterpret_cast<const char*>(p), n);
    return true;
  }
  std::size_t tx_free() const { return capacity - queued.size(); }
  Counters counters() const { return lost; }

  void host_sends(const std::string& s) {
    for (char c : s) rx.push_back(static_cast<std::uint8_t>(c));
  }
  // What went out since the last call (the ring drained to the wire first).
  std::string take() {
    wire += queued;
    queued.clear();
    std::string out = wire;
    wire.clear();
    return out;
  }
};
static_assert(board::SerialLine<FakeLine>);

struct Rig {
  Model model = make_model(board::default_model(100)).value();
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, 3000};
  hal::SpinLock lock;
  Dog dog;
  TestApp app{bridge, dog, lock, model, AppConfig{board::kDefaultLimit, Ticks{5}, Ticks{10}}};
  can::NoParamStore store;
  TestNode node{app, board::default_node_params(100), store};
  FakeLine line;
  board::SerialNode<TestApp, TestNode, FakeLine> serial{app, node, line};

  Rig() {
    app.start();
    tick(1);  // the first heartbeat, with the channel closed
  }
  void tick(int n = 1) {
    for (int i = 0; i < n; ++i) {
      app.on_tick();
      serial.poll();
      clock.advance();
    }
  }
  static std::string frame_line(const hal::CanFrame& f) {
    const slcan::Text t = slcan::encode(f);
    return std::string(t.data(), t.size);
  }
};

// The lines of `s` that are frames with command `cmd`.
std::vector<std::string> lines_of(const std::string& s, can::Cmd cmd) {
  std::vector<std::string> out;
  char prefix[8];
  std::snprintf(prefix, sizeof prefix, "t%03X", static_cast<unsigned>(can::frame_id(1, cmd)));
  std::size_t from = 0;
  while (from < s.size()) {
    const std::size_t end = s.find_first_of("\r\a", from);
    if (end == std::string::npos) break;
    const std::string l = s.substr(from, end - from);
    if (l.rfind(prefix, 0) == 0) out.push_back(l);
    from = end + 1;
  }
  return out;
}

TEST(SerialNode, TheBoardsNodeParametersLieInTheirRanges) {
  for (const std::uint32_t tick_us : {20u, 100u, 1000u}) {
    const can::NodeParams p = board::default_node_params(tick_us);
    EXPECT_TRUE(p.valid()) << tick_us;
    EXPECT_EQ(p.node_id, 1);
    EXPECT_EQ(p.duty_limit_pct_x100, 5797);  // 57.97 %
    EXPECT_EQ(p.tick_us, static_cast<std::int32_t>(tick_us));
  }
}

TEST(SerialNode, ClosedNothingGoesOutOpenTheHeartbeatsDo) {
  Rig r;
  r.tick(1500);  // 0.15 s: a second heartbeat while closed (100 ms)
  EXPECT_EQ(r.line.take(), "");
  EXPECT_EQ(r.serial.port().dropped_closed(), 2u);
  r.line.host_sends("S6\rO\r");
  r.tick(1);
  EXPECT_EQ(r.line.take(), "\r\r");
  r.tick(1000);
  const auto hb = lines_of(r.line.take(), can::Cmd::heartbeat);
  EXPECT_EQ(hb.size(), 1u);  // 100 ms
  r.line.host_sends("C\r");
  r.tick(2000);
  EXPECT_EQ(r.line.take(), "\r");
}

TEST(SerialNode, AFrameIsAnsweredZAndReachesTheApp) {
  Rig r;
  r.line.host_sends("O\r" + Rig::frame_line(can::encode(1, can::Move{5000, 0})));
  r.tick(1);
  EXPECT_EQ(r.line.take(), "\rz\r");
  r.tick(1);
  EXPECT_EQ(r.app.status().target.nm(), 5'000'000);
  EXPECT_EQ(r.serial.frames_in(), 1u);
  r.line.host_sends(Rig::frame_line(can::encode(1, can::GetParam{9})));
  r.tick(1);
  const std::string out = r.line.take();
  EXPECT_EQ(out.substr(0, 2), "z\r");
  EXPECT_EQ(lines_of(out, can::Cmd::param_value).size(), 1u);
}

TEST(SerialNode, BadLinesAreAnsweredBell) {
  Rig r;
  r.line.host_sends("O\rt12\rX\rT0000000210\r");
  r.tick(1);
  EXPECT_EQ(r.line.take(), "\r\a\a\a");
  EXPECT_EQ(r.serial.lines_refused(), 3u);
  EXPECT_EQ(r.serial.frames_in(), 0u);
}

TEST(SerialNode, ALineIsTakenOnlyWhenItsAnswerFits) {
  Rig r;
  r.line.host_sends("O\r");
  r.tick(1);
  r.line.take();
  r.line.capacity = 30;
  r.line.queued = std::string(10, 'x');  // 20 free: less than the longest answer (26)
  r.line.host_sends("V\rN\r");
  const int reads = r.line.reads;
  r.tick(1);
  EXPECT_EQ(r.line.reads, reads) << "no byte taken while an answer might not fit";
  std::string out = r.line.take();
  for (int i = 0; i < 3; ++i) {
    r.tick(1);
    out += r.line.take();
  }
  EXPECT_NE(out.find("V1010\r"), std::string::npos);
  EXPECT_NE(out.find("NLDM0\r"), std::string::npos);
}

struct CountingHooks {
  struct Guard {
    Guard() { ++held; }
    ~Guard() { --held; }
    Guard(const Guard&) = delete;
    Guard& operator=(const Guard&) = delete;
  };
  static inline int held = 0;
  std::vector<std::uint32_t> ticks;
  std::vector<hal::CanFrame> frames;
  void on_frame(std::uint32_t tick, const hal::CanFrame& f) {
    EXPECT_EQ(held, 1) << "frames are seen with the guard held";
    ticks.push_back(tick);
    frames.push_back(f);
  }
};

TEST(SerialNode, AtMostEightFramesAPassEachSeenWithItsTick) {
  Rig r;
  r.tick(6);
  std::string lines = "O\r";
  for (int i = 0; i < 10; ++i) lines += Rig::frame_line(can::encode(1, can::GetParam{9}));
  r.line.host_sends(lines);
  CountingHooks hooks;
  r.serial.poll(hooks);
  EXPECT_EQ(hooks.frames.size(), 8u);
  EXPECT_EQ(CountingHooks::held, 0);
  for (std::uint32_t t : hooks.ticks) EXPECT_EQ(t, 7u);
  r.line.take();
  r.serial.poll(hooks);
  EXPECT_EQ(hooks.frames.size(), 10u);
  EXPECT_EQ(hooks.frames.back(), can::encode(1, can::GetParam{9}));
  EXPECT_EQ(r.node.counters().rx_overruns, 0u);
}

TEST(SerialNode, LostBytesRaiseTheDataOverrunFlag) {
  Rig r;
  r.line.host_sends("O\rF\r");
  r.tick(1);
  EXPECT_EQ(r.line.take(), "\rF00\r");
  r.line.lost.overruns = 1;
  r.line.host_sends("F\rF\r");
  r.tick(1);
  EXPECT_EQ(r.line.take(), "F08\rF00\r");  // read once, then cleared
}

}  // namespace
