// The Linux runtime of ldmd and ldm-node (host/runtime): the Unix frame socket's records and its
// server and client over a real socket, the latency histogram, the tick loop; and ldmd's
// configuration reader (host/ldmd/src/config.cpp) on the documented example and on bad files.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <span>
#include <sstream>
#include <string>
#include <thread>

#include "config.hpp"
#include "ldm/runtime/frame_socket.hpp"
#include "ldm/runtime/tick_loop.hpp"
#include "sim_cli.hpp"

namespace {

using ldm::hal::CanFrame;
using namespace ldm::runtime;
using ldm::sim::test::TempDir;

CanFrame frame(std::uint16_t id, std::initializer_list<std::uint8_t> bytes, bool remote = false) {
  CanFrame f;
  f.id = id;
  f.remote = remote;
  f.len = static_cast<std::uint8_t>(bytes.size());
  std::size_t i = 0;
  for (std::uint8_t b : bytes) f.data[i++] = b;
  if (remote) f.data = {};
  return f;
}

TEST(FrameRecord, LayoutIsSocketCansWithItsByteOrderFixed) {
  const FrameRecord r = encode_record(frame(0x123, {1, 2, 3}));
  const FrameRecord want{0x23, 0x01, 0, 0, 3, 0, 0, 0, 1, 2, 3, 0, 0, 0, 0, 0};
  EXPECT_EQ(r, want);
  CanFrame rtr = frame(0x7FF, {}, true);
  rtr.len = 8;
  const FrameRecord rr = encode_record(rtr);
  EXPECT_EQ(rr[3], 0x40);  // bit 30: remote
  EXPECT_EQ(rr[0], 0xFF);
  EXPECT_EQ(rr[1], 0x07);
  EXPECT_EQ(rr[4], 8);
}

TEST(FrameRecord, RandomFramesRoundTripAndCorruptRecordsAreRefused) {
  std::mt19937 rng(7);
  for (int n = 0; n < 20'000; ++n) {
    CanFrame f;
    f.id = static_cast<std::uint16_t>(rng() & 0x7FF);
    f.remote = (rng() & 7) == 0;
    f.len = static_cast<std::uint8_t>(rng() % 9);
    if (!f.remote)
      for (std::size_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(rng());
    const FrameRecord r = encode_record(f);
    CanFrame back;
    ASSERT_TRUE(decode_record(r.data(), r.size(), back));
    ASSERT_EQ(back, f);
    // One bit flipped anywhere outside the id's 11 bits, the RTR bit, the length's low bits and
    // used data: refused; the size wrong: refused.
    FrameRecord bad = r;
    const std::size_t byte = 5 + rng() % 3;  // the reserved bytes
    bad[byte] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
    CanFrame ignored;
    EXPECT_FALSE(decode_record(bad.data(), bad.size(), ignored));
    EXPECT_FALSE(decode_record(r.data(), r.size() - 1, ignored));
  }
  FrameRecord extended = encode_record(frame(1, {}));
  extended[3] = 0x80;  // SocketCAN's extended-frame flag: not in this protocol
  CanFrame ignored;
  EXPECT_FALSE(decode_record(extended.data(), extended.size(), ignored));
  FrameRecord long_len = encode_record(frame(1, {}));
  long_len[4] = 9;
  EXPECT_FALSE(decode_record(long_len.data(), long_len.size(), ignored));
  FrameRecord data_past_len = encode_record(frame(1, {5}));
  data_past_len[9] = 1;
  EXPECT_FALSE(decode_record(data_past_len.data(), data_past_len.size(), ignored));
}

bool receive_within(FrameServer& s, CanFrame& out, int ms = 2000) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (std::chrono::steady_clock::now() < end) {
    if (s.try_receive(out)) return true;
    std::vector<int> fds;
    s.append_fds(fds);
    wait_any_readable(fds, std::chrono::milliseconds(10));
  }
  return false;
}
bool receive_within(FrameClient& c, CanFrame& out, int ms = 2000) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (std::chrono::steady_clock::now() < end) {
    if (c.try_receive(out)) return true;
    c.wait_readable(10);
  }
  return false;
}

TEST(FrameSocket, FramesGoBothWaysAndTheNodesFramesReachEveryClient) {
  TempDir dir;
  const std::string path = (dir / "node.sock").string();
  FrameServer server{path};
  FrameClient a{path}, b{path};
  const CanFrame to_node = frame(0x021, {0x10, 0x20});
  ASSERT_TRUE(a.try_send(to_node));
  CanFrame got;
  ASSERT_TRUE(receive_within(server, got));
  EXPECT_EQ(got, to_node);
  EXPECT_EQ(server.clients(), 2u);
  const CanFrame from_node = frame(0x03F, {1, 2, 3, 4, 5, 6, 7, 8});
  ASSERT_TRUE(server.try_send(from_node));
  ASSERT_TRUE(receive_within(a, got));
  EXPECT_EQ(got, from_node);
  ASSERT_TRUE(receive_within(b, got));
  EXPECT_EQ(got, from_node);
  // a's frame was not echoed to b (a client sees the node's frames only).
  EXPECT_FALSE(b.try_receive(got));
}

TEST(FrameSocket, MalformedRecordsAreDroppedAndCounted) {
  TempDir dir;
  const std::string path = (dir / "node.sock").string();
  FrameServer server{path};
  FrameClient good{path};
  // A raw client that sends a 3-byte message, then a good record.
  const int fd = ::socket(AF_UNIX, SOCK_SEQPACKET, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
  ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  const char junk[3] = {1, 2, 3};
  ASSERT_EQ(::send(fd, junk, sizeof junk, 0), 3);
  const FrameRecord r = encode_record(frame(0x001, {9}));
  ASSERT_EQ(::send(fd, r.data(), r.size(), 0), static_cast<ssize_t>(r.size()));
  CanFrame got;
  ASSERT_TRUE(receive_within(server, got));
  EXPECT_EQ(got, frame(0x001, {9}));
  EXPECT_EQ(server.malformed(), 1u);
  ::close(fd);
}

TEST(FrameSocket, ClientSeesTheDaemonGoAndClearErrorsNameThePath) {
  TempDir dir;
  const std::string path = (dir / "node.sock").string();
  auto server = std::make_unique<FrameServer>(path);
  FrameClient c{path};
  CanFrame got;
  EXPECT_FALSE(c.try_receive(got));
  server.reset();  // the daemon stops: its socket file is removed
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(c.try_receive(got));
  EXPECT_EQ(c.bus_state(), ldm::hal::CanBusState::gone);
  try {
    FrameClient missing{path};
    FAIL() << "connected to nothing";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("is the daemon running"), std::string::npos) << e.what();
  }
}

TEST(FrameSocket, StaleSocketIsReplacedLiveOneAndOtherFilesAreNot) {
  TempDir dir;
  const std::string path = (dir / "node.sock").string();
  {
    // A stale socket file: bound, then its owner gone without removing it.
    const int fd = ::socket(AF_UNIX, SOCK_SEQPACKET, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    ::close(fd);
  }
  ASSERT_TRUE(std::filesystem::exists(path));
  FrameServer server{path};  // replaced
  FrameClient c{path};
  try {
    FrameServer second{path};
    FAIL() << "a second daemon took a live socket";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("another daemon"), std::string::npos) << e.what();
  }
  const std::string plain = (dir / "plain").string();
  ldm::sim::test::write_text(plain, "not a socket\n");
  try {
    FrameServer third{plain};
    FAIL() << "replaced a regular file";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("is not a socket"), std::string::npos) << e.what();
  }
  EXPECT_EQ(ldm::sim::test::read_text(plain), "not a socket\n");
}

TEST(LatencyHistogram, PercentilesAtTheirEdges) {
  LatencyHistogram h;
  EXPECT_EQ(h.percentile_us(0.99), 0u);
  for (int i = 0; i < 1000; ++i) h.record(i * 1000 + 500);  // 0.5 us .. 999.5 us: one per bin
  EXPECT_EQ(h.count(), 1000u);
  EXPECT_EQ(h.percentile_us(0.5), 499u);
  EXPECT_EQ(h.percentile_us(0.99), 989u);
  EXPECT_EQ(h.percentile_us(0.999), 998u);
  EXPECT_EQ(h.percentile_us(1.0), 999u);
  EXPECT_EQ(h.max_ns(), 999'500);
  h.record(-5);              // a wake before the deadline counts as 0
  h.record(60'000'000'000);  // a minute late: the last bin
  EXPECT_EQ(h.bin(0), 2u);
  EXPECT_EQ(h.bin(LatencyHistogram::kBins - 1), 1u);
  EXPECT_EQ(h.percentile_us(1.0), LatencyHistogram::kBins - 1);
}

TEST(TickLoop, RunsOnTheGridAndStopsAfterTheTickItIsIn) {
  std::atomic<int> calls{0};
  std::int64_t first = 0, last = 0;
  TickLoop loop{1000, [&](std::int64_t deadline) {
                  if (calls.load() == 0) first = deadline;
                  last = deadline;
                  calls.fetch_add(1);
                  return true;
                }};
  loop.go();
  while (calls.load() < 50) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  loop.stop();
  const int n = calls.load();
  // Deadlines are first + k ticks (dropped backlogs skip whole ticks, never a fraction).
  EXPECT_EQ((last - first) % 1'000'000, 0);
  EXPECT_GE(last - first, static_cast<std::int64_t>(n - 1) * 1'000'000);
  EXPECT_EQ(loop.counters().ticks.load(), static_cast<std::uint64_t>(n));
  EXPECT_EQ(loop.latency().count(), static_cast<std::uint64_t>(n));
  loop.stop();  // idempotent
  EXPECT_EQ(calls.load(), n);
}

TEST(TickLoop, AFailingTickEndsTheLoop) {
  std::atomic<int> calls{0};
  TickLoop loop{100, [&](std::int64_t) { return calls.fetch_add(1) < 4; }};
  loop.go();
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!loop.failed() && std::chrono::steady_clock::now() < end)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  EXPECT_TRUE(loop.failed());
  loop.stop();
  EXPECT_EQ(calls.load(), 5);
  EXPECT_EQ(loop.counters().ticks.load(), 4u);
}

// ---- ldmd's configuration ----

std::string example_path() { return std::string(LDM_SOURCE_DIR) + "/host/ldmd/ldmd.example.toml"; }

TEST(LdmdConfig, TheDocumentedExampleIsValid) {
  ldm::ldmd::DaemonConfig c;
  const auto bad = ldm::ldmd::read_config(example_path(), c);
  ASSERT_FALSE(bad) << *bad;
  EXPECT_EQ(c.bridge.style, ldm::ldmd::BridgeConfig::Style::pwm_dir);
  EXPECT_EQ(c.bridge.pwm.pwm_chip, "pwmchip0");
  EXPECT_EQ(c.bridge.pwm.period_ns, 50'000u);
  EXPECT_EQ(c.bridge.direction.line, "GPIO23");
  EXPECT_TRUE(c.bridge.enable.given());
  EXPECT_EQ(c.tick_us, 100u);
  EXPECT_EQ(c.can_interface, "can0");
  EXPECT_EQ(c.socket_path, "/run/ldmd/ldmd.sock");
  EXPECT_EQ(c.socket_mode, 0660u);
  EXPECT_DOUBLE_EQ(*c.model.omega_rad_s, 41.2658);
}

TEST(LdmdConfig, BoardConfigsAreValid) {
  int seen = 0;
  for (const auto& entry :
       std::filesystem::recursive_directory_iterator(std::string(LDM_SOURCE_DIR) + "/boards")) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() != ".toml" || name.rfind("ldmd", 0) != 0) continue;
    ldm::ldmd::DaemonConfig c;
    const auto bad = ldm::ldmd::read_config(entry.path().string(), c);
    EXPECT_FALSE(bad) << *bad;
    ++seen;
  }
  std::printf("figure ldmd_board_configs %d files (limit >= 1)\n", seen);
  EXPECT_GE(seen, 1);
}

struct BadCase {
  std::string text;
  const char* expect;  // in the message
};

// Each case's configuration is refused with one line containing its expected text.
void expect_one_line_errors(std::span<const BadCase> cases) {
  for (const BadCase& bc : cases) {
    ldm::ldmd::DaemonConfig out;
    const auto bad = ldm::ldmd::parse_config(bc.text, "t.toml", out);
    ASSERT_TRUE(bad) << bc.text;
    EXPECT_NE(bad->find(bc.expect), std::string::npos) << "got: " << *bad << "\nwanted: " << bc.expect;
    EXPECT_EQ(bad->find('\n'), std::string::npos) << *bad;
  }
}

// A minimal valid file (6 lines): a software PWM, a DIR line, a socket.
const std::string kOkBridge = R"([bridge]
style = "pwm_dir"
pwm = { kind = "software", chip = "gpiochip0", line = 3 }
direction = { chip = "gpiochip0", line = "dir" }
[socket]
path = "/tmp/x.sock"
)";

TEST(LdmdConfig, EveryBadFileIsOneMessageNamingTheLineAndKey) {
  const std::string& ok_bridge = kOkBridge;
  ldm::ldmd::DaemonConfig c;
  ASSERT_FALSE(ldm::ldmd::parse_config(ok_bridge, "t.toml", c));
  EXPECT_EQ(c.bridge.pwm.kind, ldm::ldmd::DutyOutputConfig::Kind::software);
  EXPECT_EQ(c.bridge.pwm.line.line, "3");
  const BadCase cases[] = {
      {"[bridge\n", "t.toml: line 1:"},
      {"consumer = \"x\"\n[socket]\npath = \"/tmp/s\"\n", "bridge: required"},
      {"[bridge]\nstyle = \"pwm\"\n", "line 2: bridge.style: 'pwm' is not one of pwm_dir, in1_in2"},
      {"[bridge]\nstyle = \"pwm_dir\"\ndirection = { chip = \"a\", line = 1 }\n", "bridge.pwm: required"},
      {"[bridge]\nstyle = \"pwm_dir\"\npwm = { kind = \"software\", chip = \"a\", line = 1 }\n",
       "bridge.direction: required"},
      {"[bridge]\nstyle = \"pwm_dir\"\npwm = { chip = \"pwmchip0\", period_ns = 5 }\ndirection = { chip = "
       "\"a\", "
       "line = 1 }\n",
       "line 3: bridge.pwm.period_ns: 5 is outside 1000..100000000 ns"},
      {"[bridge]\nstyle = \"pwm_dir\"\npwm = { chip = \"pwmchip0\" }\ndirection = { chip = \"a\", line = -1 "
       "}\n",
       "bridge.direction.line: an offset must be in 0..65535"},
      {"[bridge]\nstyle = \"pwm_dir\"\npwm = { chip = \"pwmchip0\" }\ndirection = { chip = \"a\", line = 1, "
       "pull = 1 "
       "}\n",
       "bridge.direction.pull: unknown key"},
      {ok_bridge + "[tick]\nus = 5\n", "line 8: tick.us: 5 is outside 20..1000 us"},
      {ok_bridge + "[tick]\nus = \"100\"\n", "tick.us: must be a whole number"},
      {ok_bridge + "[can]\nnode_id = 64\n", "can.node_id: 64 is outside 1..63"},
      {ok_bridge + "[socket2]\n", "socket2: unknown key"},
      {ok_bridge + "[model]\nomega_rad_s = 40\n", "give omega_rad_s, zeta and gain_mm_per_duty together"},
      {ok_bridge + "[params]\nwatchdog_ms = 70000\n", "params.watchdog_ms: 70000 is outside 0..60000 ms"},
      {"[bridge]\nstyle = \"pwm_dir\"\npwm = { chip = \"pwmchip0\" }\ndirection = { chip = \"a\", line = 1 "
       "}\n",
       "no way to command the driver"},
  };
  expect_one_line_errors(cases);
}

// [model] curve: the points in the firmware's units (duties rounded to Q16, rests to whole nm),
// TOML integers and floats alike; the documented example's (commented out) table is valid.
TEST(LdmdConfig, ACurveParsesToTheFirmwaresQ16AndNmPoints) {
  const std::string text =
      kOkBridge + "[model]\ncurve = [[-30, -18.5], [0, 0], [12.5, 7.25], [30.0, 18.500001]]\n";
  ldm::ldmd::DaemonConfig c;
  const auto bad = ldm::ldmd::parse_config(text, "t.toml", c);
  ASSERT_FALSE(bad) << *bad;
  ASSERT_TRUE(c.model.curve);
  const ldm::Curve& t = *c.model.curve;
  ASSERT_EQ(t.size(), 4u);
  // -30 % = -19660.8 -> -19661; 12.5 % = 8192 exactly; 18.500001 mm = 18500001 nm.
  const std::int32_t duty_q16[] = {-19'661, 0, 8'192, 19'661};
  const std::int32_t rest_nm[] = {-18'500'000, 0, 7'250'000, 18'500'001};
  int wrong = 0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    EXPECT_EQ(t.point(i).duty.q16(), duty_q16[i]) << "point " << i + 1;
    EXPECT_EQ(t.point(i).rest.nm(), rest_nm[i]) << "point " << i + 1;
    wrong += t.point(i).duty.q16() != duty_q16[i] || t.point(i).rest.nm() != rest_nm[i] ? 1 : 0;
  }
  std::printf("figure ldmd_config_curve_points_wrong %d points (limit 0)\n", wrong);
  // Without the key: none (the linear gain).
  ldm::ldmd::DaemonConfig none;
  ASSERT_FALSE(ldm::ldmd::parse_config(kOkBridge, "t.toml", none));
  EXPECT_FALSE(none.model.curve);

  // The example's commented-out table, uncommented.
  std::ifstream in(example_path());
  std::ostringstream os;
  os << in.rdbuf();
  std::string example = os.str();
  const std::size_t at = example.find("# curve = [[");
  ASSERT_NE(at, std::string::npos) << "ldmd.example.toml documents no curve";
  example.erase(at, 2);
  ldm::ldmd::DaemonConfig ex;
  const auto ex_bad = ldm::ldmd::parse_config(example, "ldmd.example.toml", ex);
  ASSERT_FALSE(ex_bad) << *ex_bad;
  ASSERT_TRUE(ex.model.curve);
  std::printf("figure ldmd_example_curve_points %zu points (limit 2..16)\n", ex.model.curve->size());
  EXPECT_GE(ex.model.curve->size(), 2u);
}

// Every bad table is one line naming the key (and the point, on its line) and the problem.
TEST(LdmdConfig, EveryBadCurveIsOneMessageNamingTheKeyAndTheProblem) {
  std::string seventeen = "[";
  for (int i = 0; i < 17; ++i)
    seventeen += (i ? ", [" : "[") + std::to_string(i) + ", " + std::to_string(i) + "]";
  seventeen += "]";
  const std::string m = kOkBridge + "[model]\n";  // [model] on line 7, the curve on line 8
  const BadCase cases[] = {
      {m + "curve = 5\n", "t.toml: line 8: model.curve: must be an array of [DUTY_PCT, MM] pairs"},
      {m + "curve = [[0, 0]]\n", "line 8: model.curve: 1 point: a curve needs at least 2 points"},
      {m + "curve = []\n", "model.curve: 0 points: a curve needs at least 2 points"},
      {m + "curve = " + seventeen + "\n", "model.curve: 17 points: a curve holds at most 16 points"},
      {m + "curve = [[0, 0], [10]]\n", "model.curve: point 2: must be an array of [DUTY_PCT, MM] pairs"},
      {m + "curve = [[0, 0], 10]\n", "model.curve: point 2: must be an array of [DUTY_PCT, MM] pairs"},
      {m + "curve = [[0, 0], [10, 5, 1]]\n",
       "model.curve: point 2: must be an array of [DUTY_PCT, MM] pairs"},
      {m + "curve = [[\"a\", 0], [10, 5]]\n", "model.curve: point 1: the duty is not a number (percent)"},
      {m + "curve = [[0, 0], [10, \"5\"]]\n", "model.curve: point 2: the rest is not a number (mm)"},
      {m + "curve = [[0, 0], [10, nan]]\n", "model.curve: point 2: the rest is not a finite number (mm)"},
      {m + "curve = [\n  [0, 0],\n  [10, 5],\n  [10, 6],\n]\n",
       "t.toml: line 11: model.curve: point 3 (10 %, 6 mm): duties must increase strictly"},
      {m + "curve = [[0, 0], [10, 5], [20, 4]]\n",
       "model.curve: point 3 (20 %, 4 mm): rest positions must increase strictly with duty"},
      {m + "curve = [[0, 0], [120, 5]]\n", "model.curve: point 2 (120 %, 5 mm): a duty is beyond +-100 %"},
      {m + "curve = [[0, 0], [10, 2000]]\n",
       "model.curve: point 2 (10 %, 2000 mm): a rest position is beyond"},
      {m + "curve = [[0, 0], [10, 0.00001]]\n",
       "model.curve: point 2 (10 %, 1e-05 mm): a segment's slope is outside"},
      {m + "curve = [[-10, 550], [10, 650]]\n",
       "line 8: model.curve: the end segments extended to +-100 % duty reach beyond"},
      {m + "kurve = [[0, 0], [10, 5]]\n",
       "model.kurve: unknown key (known here: plant, omega_rad_s, zeta, "
       "gain_mm_per_duty, duty_limit_pct, curve)"},
  };
  expect_one_line_errors(cases);
  std::printf("figure ldmd_config_bad_curves %zu files, one line each (limit >= 17)\n", std::size(cases));

  // `ldmd --check` (and a start) reports it as every other configuration error: one line, exit 2.
  TempDir dir;
  const std::string path = (dir / "bad-curve.toml").string();
  std::ofstream(path) << m + "curve = [[0, 0], [10, 5], [5, 6]]\n";
  const ldm::sim::test::CliResult r = ldm::sim::test::run_sim({"--config", path, "--check"});
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(r.err, "ldmd: " + path +
                       ": line 8: model.curve: point 3 (5 %, 6 mm): duties must increase strictly "
                       "(no duplicates)\n");
  EXPECT_EQ(r.out, "");
}

}  // namespace
