// The CAN protocol's table, codec and DBC (can_protocol.hpp, host/can/dbc.cpp): (a) the table is
// consistent with itself; (b) every typed message round-trips through the codec, values just
// outside a range are refused with the signal's index, and a few frames are bit-exact against
// bytes worked out by hand; (c) the committed docs/can/ldm.dbc is what ldm-can-dbc writes now;
// (d) an independent DBC reader (tests/common/dbc_reader.hpp) reads the committed file back,
// finds every message and signal of the table in it, and decodes random frames as the codec
// does; (e) docs/can/protocol.md's layout and parameter tables say what the table says, every
// example frame in it is valid (or refused with the reason it says), and its examples played as
// one session to a node on the real application get exactly the answers it shows.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <random>
#include <set>
#include <span>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "dbc_reader.hpp"
#include "default_calibration.hpp"
#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/can_protocol.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/host/dbc.hpp"

namespace {

using namespace ldm::can;
namespace dbc = ldm::test::dbc;

const std::string kSourceDir = LDM_SOURCE_DIR;
const std::string kDbcPath = kSourceDir + "/docs/can/ldm.dbc";
const std::string kDocPath = kSourceDir + "/docs/can/protocol.md";

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The typed messages, in the table's order.
using AllTypes = std::tuple<Heartbeat, Estop, Error, Move, PaperTimes, Stages, Stop, ClearFault, GetParam,
                            SetParam, ParamValue, SaveParams, Status, Calibrate, RecordRead, RecordData,
                            RecordInfo, RecordExcitation, RecordScale, CurveEntry, CurveInfo>;
// The table's size, and its signals and the values just outside their ranges, counted by hand.
constexpr std::size_t kMessageCount = 21;
constexpr int kSignalCount = 53;
template <class F>
void for_each_type(F&& f) {
  std::apply([&](auto... t) { (f(t), ...); }, AllTypes{});
}

std::int64_t representable_min(const Signal& s) {
  return s.is_signed ? -(std::int64_t{1} << (s.bits - 1)) : 0;
}
std::int64_t representable_max(const Signal& s) {
  return s.is_signed ? (std::int64_t{1} << (s.bits - 1)) - 1 : (std::int64_t{1} << s.bits) - 1;
}

// A value within the signal's range; one in four at an end of it.
std::int64_t random_in_range(std::mt19937_64& rng, const Signal& s) {
  switch (rng() % 8) {
    case 0: return s.min;
    case 1: return s.max;
    default: return std::uniform_int_distribution<std::int64_t>(s.min, s.max)(rng);
  }
}
Values random_values(std::mt19937_64& rng, const Message& m) {
  Values v{};
  for (unsigned i = 0; i < m.signal_count; ++i) v[i] = random_in_range(rng, m.signals[i]);
  return v;
}

std::string hex(const CanFrame& f) {
  char buf[64];
  int n = std::snprintf(buf, sizeof buf, "%03X#", f.id);
  for (unsigned i = 0; i < f.len && i < 8; ++i)
    n += std::snprintf(buf + n, sizeof buf - static_cast<std::size_t>(n), "%02X", f.data[i]);
  return buf;
}

// ---- (a) the table ----

TEST(CanTable, CommandsAreUniqueAndInTheirPlace) {
  std::set<std::string> names;
  for (std::size_t i = 0; i < kMessages.size(); ++i) {
    const Message& m = kMessages[i];
    EXPECT_EQ(static_cast<unsigned>(m.cmd), i + 1) << m.name << ": the table is ordered by command number";
    EXPECT_EQ(message_of(m.cmd).name, m.name);
    EXPECT_EQ(message_of(static_cast<std::uint8_t>(m.cmd)), &m);
    EXPECT_TRUE(names.insert(m.name).second) << "two messages named " << m.name;
    EXPECT_LE(static_cast<unsigned>(m.cmd), 0x1Fu) << "a command is 5 bits";
    EXPECT_LE(m.len, 8u) << m.name;
    EXPECT_LE(m.signal_count, kMaxSignals) << m.name;
    EXPECT_NE(m.comment, nullptr);
    if (m.broadcast) {
      EXPECT_EQ(m.sender, Sender::host) << m.name << ": only host commands go to the broadcast";
    }
    if (m.remote) {
      EXPECT_EQ(m.sender, Sender::node) << m.name << ": a remote frame asks a node for its message";
    }
  }
  EXPECT_EQ(message_of(std::uint8_t{0}), nullptr);
  EXPECT_EQ(message_of(std::uint8_t{0x1F}), nullptr);
  // The typed messages are the table's, one each, in its order.
  std::size_t i = 0;
  for_each_type([&](auto t) {
    using T = decltype(t);
    ASSERT_LT(i, kMessages.size());
    EXPECT_EQ(T::kCmd, kMessages[i].cmd) << kMessages[i].name;
    ++i;
  });
  EXPECT_EQ(i, kMessages.size());
  // Ids: node << 5 | command, and back.
  for (unsigned node = 0; node <= kMaxNode; ++node)
    for (const Message& m : kMessages) {
      const std::uint16_t id = frame_id(static_cast<std::uint8_t>(node), m.cmd);
      EXPECT_LE(id, CanFrame::kMaxId);
      EXPECT_EQ(node_of(id), node);
      EXPECT_EQ(command_of(id), static_cast<std::uint8_t>(m.cmd));
    }
  std::printf("figure can_table_messages_checked %zu messages (limit %zu)\n", kMessages.size(),
              kMessageCount);
  EXPECT_EQ(kMessages.size(), kMessageCount);
}

TEST(CanTable, SignalsFitTheirMessageAndDoNotOverlap) {
  int signals = 0;
  for (const Message& m : kMessages) {
    std::uint64_t used = 0;
    std::set<std::string> names;
    for (unsigned i = 0; i < kMaxSignals; ++i) {
      const Signal& s = m.signals[i];
      if (i >= m.signal_count) {
        EXPECT_EQ(s.name, nullptr) << m.name << ": a signal past signal_count";
        continue;
      }
      ++signals;
      ASSERT_NE(s.name, nullptr) << m.name << " signal " << i;
      EXPECT_TRUE(names.insert(s.name).second) << m.name << ": two signals named " << s.name;
      ASSERT_GE(s.bits, 1u) << m.name << "." << s.name;
      ASSERT_LE(s.bits, 32u) << m.name << "." << s.name;
      EXPECT_LE(s.start + s.bits, 8u * m.len) << m.name << "." << s.name << " runs past the message's length";
      const std::uint64_t mask = ((std::uint64_t{1} << s.bits) - 1) << s.start;
      EXPECT_EQ(used & mask, 0u) << m.name << "." << s.name << " overlaps another signal";
      used |= mask;
      EXPECT_LE(s.min, s.max) << m.name << "." << s.name;
      EXPECT_GE(s.min, representable_min(s))
          << m.name << "." << s.name << ": min not representable in its bits";
      EXPECT_LE(s.max, representable_max(s))
          << m.name << "." << s.name << ": max not representable in its bits";
      EXPECT_NE(s.unit, nullptr);
      // An enumerated signal names every value of its range, each once, and nothing else.
      if (!s.values.empty()) {
        std::set<std::int64_t> seen;
        std::set<std::string> seen_names;
        for (const ValueName& v : s.values) {
          EXPECT_TRUE(v.value >= s.min && v.value <= s.max)
              << m.name << "." << s.name << " names " << v.value;
          EXPECT_TRUE(seen.insert(v.value).second)
              << m.name << "." << s.name << " names " << v.value << " twice";
          EXPECT_TRUE(seen_names.insert(v.name).second)
              << m.name << "." << s.name << ": " << v.name << " twice";
        }
        EXPECT_EQ(static_cast<std::int64_t>(seen.size()), s.max - s.min + 1) << m.name << "." << s.name;
      }
    }
  }
  std::printf("figure can_table_signals_checked %d signals (limit %d)\n", signals, kSignalCount);
  EXPECT_EQ(signals, kSignalCount);
}

TEST(CanTable, NamesAndParametersMatchTheirEnums) {
  ASSERT_EQ(kReasonNames.size(), kReasonCount);
  for (std::size_t i = 0; i < kReasonNames.size(); ++i) EXPECT_EQ(kReasonNames[i].value, static_cast<int>(i));
  EXPECT_STREQ(name_of(kReasonNames, static_cast<int>(Reason::unsupported)), "unsupported");
  EXPECT_STREQ(name_of(kReasonNames, static_cast<int>(Reason::wrong_length)), "wrong_length");
  ASSERT_EQ(kFaultNames.size(), kFaultCodeCount);
  for (std::size_t i = 0; i < kFaultNames.size(); ++i) EXPECT_EQ(kFaultNames[i].value, static_cast<int>(i));
  EXPECT_STREQ(name_of(kFaultNames, static_cast<int>(FaultCode::bus_off)), "bus_off");
  EXPECT_STREQ(name_of(kStateNames, static_cast<int>(NodeState::fault)), "fault");
  EXPECT_STREQ(name_of(kRecordStateNames, static_cast<int>(RecordState::stopped)), "stopped");
  EXPECT_STREQ(name_of(kRecordStateNames, static_cast<int>(RecordState::armed)), "armed");
  EXPECT_EQ(name_of(kProfileNames, 6), nullptr);
  // Parameters: numbers unique (0 is the save acknowledgement), ranges that SetParam can carry.
  const Signal& value = message_of(Cmd::set_param).signals[1];
  std::set<std::uint16_t> ids;
  for (const ParamInfo& p : kParams) {
    const auto id = static_cast<std::uint16_t>(p.id);
    EXPECT_NE(id, 0u);
    EXPECT_TRUE(ids.insert(id).second) << p.name;
    EXPECT_EQ(find_param(id), &p);
    EXPECT_LE(p.min, p.max) << p.name;
    EXPECT_GE(p.min, value.min) << p.name;
    EXPECT_LE(p.max, value.max) << p.name;
  }
  EXPECT_EQ(find_param(0), nullptr);
  EXPECT_EQ(find_param(static_cast<std::uint16_t>(kParams.size() + 1)), nullptr);
}

// Every message, host's and node's, takes exactly its length: any other is wrong_length.
TEST(CanTable, EveryOtherLengthIsWrongLength) {
  int refused = 0;
  for_each_type([&](auto t) {
    using T = decltype(t);
    const Message& m = message_of(T::kCmd);
    Values lowest{};
    for (unsigned i = 0; i < m.signal_count; ++i) lowest[i] = m.signals[i].min;
    for (std::uint8_t len = 0; len <= 15; ++len) {
      CanFrame f = encode(1, T::from_values(lowest));
      f.len = len;
      const Decoded<T> d = decode<T>(f);
      const Unpacked u = unpack(m, f);
      if (len == m.len) {
        EXPECT_TRUE(d.ok()) << m.name;
        EXPECT_EQ(u.reason, Reason::none) << m.name;
      } else {
        EXPECT_EQ(d.reason, Reason::wrong_length) << m.name << " len " << int{len};
        EXPECT_EQ(u.reason, Reason::wrong_length) << m.name << " len " << int{len};
        ++refused;
      }
    }
  });
  std::printf("figure can_codec_wrong_lengths_refused %d frames (limit %zu)\n", refused, kMessageCount * 15);
  EXPECT_EQ(refused, static_cast<int>(kMessageCount) * 15);
}

// ---- (b) the codec ----

TEST(CanCodec, EveryTypedMessageRoundTrips) {
  std::mt19937_64 rng(20240601);
  int frames = 0;
  for_each_type([&](auto t) {
    using T = decltype(t);
    const Message& m = message_of(T::kCmd);
    for (int k = 0; k < 2000; ++k) {
      const auto node = static_cast<std::uint8_t>(1 + rng() % kMaxNode);
      const Values v = random_values(rng, m);
      const T msg = T::from_values(v);
      ASSERT_EQ(msg.to_values(), v) << m.name << ": from_values/to_values lose a value";
      const CanFrame f = encode(node, msg);
      ASSERT_EQ(f, pack(m, node, v)) << m.name;
      EXPECT_EQ(f.id, frame_id(node, T::kCmd));
      EXPECT_EQ(f.len, m.len);
      EXPECT_FALSE(f.remote);
      for (unsigned i = m.len; i < 8; ++i) ASSERT_EQ(f.data[i], 0) << m.name << ": a byte past the length";
      const Decoded<T> d = decode<T>(f);
      ASSERT_TRUE(d.ok()) << m.name << " " << hex(f);
      ASSERT_EQ(d.msg.to_values(), v) << m.name << " " << hex(f);
      ++frames;
    }
  });
  std::printf("figure can_codec_round_trips %d frames (limit %zu)\n", frames, kMessageCount * 2000);
  EXPECT_EQ(frames, static_cast<int>(kMessageCount) * 2000);
}

TEST(CanCodec, ValuesJustOutsideTheirRangeAreRefusedWithTheSignalsIndex) {
  std::mt19937_64 rng(7);
  int refused = 0;
  for (const Message& m : kMessages) {
    for (unsigned i = 0; i < m.signal_count; ++i) {
      const Signal& s = m.signals[i];
      std::vector<std::int64_t> outside;
      if (s.min > representable_min(s)) outside.push_back(s.min - 1);
      if (s.max < representable_max(s)) outside.push_back(s.max + 1);
      for (std::int64_t bad : outside) {
        for (int k = 0; k < 20; ++k) {
          Values v = random_values(rng, m);
          v[i] = bad;
          const CanFrame f = pack(m, 1, v);
          const Unpacked u = unpack(m, f);
          EXPECT_EQ(u.reason, Reason::out_of_range) << m.name << "." << s.name << " = " << bad;
          EXPECT_EQ(u.bad, i) << m.name << "." << s.name;
          EXPECT_EQ(u.values[i], bad) << m.name << "." << s.name << ": the value read back";
          // A later signal out of range too: the first is the one reported.
          for (unsigned j = i + 1; j < m.signal_count; ++j) {
            const Signal& sj = m.signals[j];
            if (sj.max < representable_max(sj)) {
              Values w = v;
              w[j] = sj.max + 1;
              EXPECT_EQ(unpack(m, pack(m, 1, w)).bad, i) << m.name;
            }
          }
        }
        ++refused;
      }
    }
  }
  // Through the typed decode as well (host and node messages alike).
  CanFrame f = pack(message_of(Cmd::stages), 1, {8, 1, 0, 0});
  EXPECT_EQ(decode<Stages>(f).reason, Reason::out_of_range);
  EXPECT_EQ(decode<Stages>(f).bad, 0);
  f = pack(message_of(Cmd::stages), 1, {0, 0, 0, 0});
  EXPECT_EQ(decode<Stages>(f).bad, 1);
  f = pack(message_of(Cmd::status), 1, {0, 0, -10'001});
  EXPECT_EQ(decode<Status>(f).reason, Reason::out_of_range);
  EXPECT_EQ(decode<Status>(f).bad, 2);
  f = pack(message_of(Cmd::heartbeat), 1, {4, 0, 0, 0});
  EXPECT_EQ(decode<Heartbeat>(f).bad, 0);
  f = pack(message_of(Cmd::move), 1, {kMaxTargetUm + 1, 0});
  EXPECT_FALSE(decode<Move>(f).ok());
  EXPECT_EQ(decode<Move>(f).bad, 0);
  f = pack(message_of(Cmd::calibrate), 1, {0, 0, 10});
  EXPECT_EQ(decode<Calibrate>(f).reason, Reason::out_of_range);
  EXPECT_EQ(decode<Calibrate>(f).bad, 1);
  f = pack(message_of(Cmd::record_read), 1, {0, 0});
  EXPECT_EQ(decode<RecordRead>(f).bad, 1);
  f = pack(message_of(Cmd::curve), 1, {0, 17, 0, 0});
  EXPECT_EQ(decode<CurveEntry>(f).reason, Reason::out_of_range);
  EXPECT_EQ(decode<CurveEntry>(f).bad, 1);
  f = pack(message_of(Cmd::curve), 1, {0, 2, 65'537, 0});
  EXPECT_EQ(decode<CurveEntry>(f).bad, 2);
  f = pack(message_of(Cmd::curve), 1, {0, 2, -65'537, 0});
  EXPECT_EQ(decode<CurveEntry>(f).bad, 2);
  f = pack(message_of(Cmd::curve), 1, {0, 2, 0, -(std::int64_t{1} << 30)});
  EXPECT_EQ(decode<CurveEntry>(f).bad, 3);
  f = pack(message_of(Cmd::curve_info), 1, {17, 0, 0});
  EXPECT_EQ(decode<CurveInfo>(f).bad, 0);
  // 18 in the first thirteen messages, 17 in the calibration recording's six, 5 in the curve's
  // two (Curve's count, duty_q16 both sides, rest_nm below; CurveInfo's count).
  std::printf("figure can_codec_out_of_range_values %d values (limit 40)\n", refused);
  EXPECT_EQ(refused, 40);
}

void expect_frame(const CanFrame& f, std::uint16_t id, std::vector<std::uint8_t> bytes) {
  EXPECT_EQ(f.id, id);
  ASSERT_EQ(f.len, bytes.size()) << hex(f);
  for (std::size_t i = 0; i < bytes.size(); ++i) EXPECT_EQ(f.data[i], bytes[i]) << hex(f) << " byte " << i;
}

TEST(CanCodec, KnownFramesAreBitExact) {
  // Move{5000 um, optimal} to node 1: id 1 << 5 | 4 = 0x024; 5000 = 0x00001388 little-endian,
  // then the profile byte and the two uncertainty bytes (0).
  expect_frame(encode(1, Move{5000, 0}), 0x024, {0x88, 0x13, 0x00, 0x00, 0x00, 0x00, 0x00});
  // Move{-3000, single} to node 2: id 0x044; -3000 = 0xFFFFF448.
  expect_frame(encode(2, Move{-3000, 1}), 0x044, {0x48, 0xF4, 0xFF, 0xFF, 0x01, 0x00, 0x00});
  // Move{-2500 um, robust, omega +-10 %, zeta +-50 %}: -2500 = 0xFFFFF63C, 5, 10 = 0x0A, 50 = 0x32.
  expect_frame(encode(1, Move{-2500, 5, 10, 50}), 0x024, {0x3C, 0xF6, 0xFF, 0xFF, 0x05, 0x0A, 0x32});
  // Stages{index 1, count 3, -60.00 %, 1000 us}: byte 0 = 1 | 3 << 4 = 0x31; -6000 = 0xE890;
  // 1000 = 0x000003E8.
  expect_frame(encode(1, Stages{1, 3, -6000, 1000}), 0x026, {0x31, 0x90, 0xE8, 0xE8, 0x03, 0x00, 0x00});
  // PaperTimes{2000, 1000, 3000} us: 21 bits each from bits 0, 21, 42:
  // 0x7D0 | 0x3E8 << 21 | 0xBB8 << 42 = 0x7D0 | 0x7D000000 | 0x2EE00000000000 = 0x002EE0007D0007D0.
  expect_frame(encode(1, PaperTimes{2000, 1000, 3000}), 0x025,
               {0xD0, 0x07, 0x00, 0x7D, 0x00, 0xE0, 0x2E, 0x00});
  // SetParam{watchdog_ms = 6, 500}: 0x0006, then 500 = 0x000001F4.
  expect_frame(encode(1, SetParam{6, 500}), 0x02A, {0x06, 0x00, 0xF4, 0x01, 0x00, 0x00});
  // Heartbeat{moving, no fault, move_done, seq 7} from node 1: bit 16 is byte 2's bit 0.
  expect_frame(encode(1, Heartbeat{NodeState::moving, FaultCode::none, true, 7}), 0x021,
               {0x02, 0x00, 0x01, 0x07});
  // Error{Move, out_of_range, detail 256}: 256 = 0x0100.
  expect_frame(encode(1, Error{4, Reason::out_of_range, 256}), 0x023, {0x04, 0x03, 0x00, 0x01});
  // Status{-1 um, 5000 um, -4.50 %} from node 1: -1 in 24 bits = FF FF FF; 5000 = 0x001388;
  // -450 = 0xFE3E.
  expect_frame(encode(1, Status{-1, 5000, -450}), 0x02D, {0xFF, 0xFF, 0xFF, 0x88, 0x13, 0x00, 0x3E, 0xFE});
  // Broadcast e-stop: id 0 << 5 | 2, no data.
  expect_frame(encode(kBroadcast, Estop{}), 0x002, {});
  // Node 63's ParamValue: id 63 << 5 | 0x0B = 0x7EB.
  expect_frame(encode(63, ParamValue{9, 63}), 0x7EB, {0x09, 0x00, 0x3F, 0x00, 0x00, 0x00});
  // Calibrate{-40.00 %, 200 ticks, 4000 samples} to node 1: id 0x02E; -4000 = 0xF060, 200 = 0x00C8,
  // 4000 = 0x0FA0.
  expect_frame(encode(1, Calibrate{-4000, 200, 4000}), 0x02E, {0x60, 0xF0, 0xC8, 0x00, 0xA0, 0x0F});
  // RecordRead{from 765, 255 frames}: 765 = 0x02FD.
  expect_frame(encode(1, RecordRead{765, 255}), 0x02F, {0xFD, 0x02, 0xFF});
  // RecordData{3, 2048, 4095, 0}: id 0x030.
  expect_frame(encode(1, RecordData{3, {2048, 4095, 0}}), 0x030,
               {0x03, 0x00, 0x00, 0x08, 0xFF, 0x0F, 0x00, 0x00});
  // RecordInfo{recording, 1200 of 4000, capacity 16384}: 1200 = 0x04B0, 16384 = 0x4000.
  expect_frame(encode(1, RecordInfo{RecordState::recording, 1200, 4000, 16384}), 0x031,
               {0x02, 0xB0, 0x04, 0xA0, 0x0F, 0x00, 0x40});
  // RecordExcitation{40.00 %, 200 ticks, held -7.50 %, 100 us}: -750 = 0xFD12.
  expect_frame(encode(1, RecordExcitation{4000, 200, -750, 100}), 0x032,
               {0xA0, 0x0F, 0xC8, 0x00, 0x12, 0xFD, 0x64, 0x00});
  // RecordScale{12 bits, zero 2048, 8192 mA}.
  expect_frame(encode(1, RecordScale{12, 2048, 8192}), 0x033, {0x0C, 0x00, 0x08, 0x00, 0x20, 0x00, 0x00});
  // Curve{point 0 of 3: -50 % holds -12 mm}: id 0x034; index | count << 4 = 0x30, -32768 in 18 bits
  // from bit 9, -12,000,000 in 31 bits from bit 27.
  expect_frame(encode(1, CurveEntry{0, 3, -32'768, -12'000'000}), 0x034,
               {0x30, 0x00, 0x00, 0x07, 0x28, 0x47, 0xFA, 0x03});
  expect_frame(encode(1, CurveEntry{2, 3, 32'768, 9'000'000}), 0x034,
               {0x32, 0x00, 0x00, 0x01, 0xA2, 0x4A, 0x04, 0x00});
  expect_frame(encode(1, CurveEntry{0, 0, 0, 0}), 0x034, {0, 0, 0, 0, 0, 0, 0, 0});  // clear
  // CurveInfo{3 points, their checksum 0xF582, not pending}: id 0x035.
  expect_frame(encode(1, CurveInfo{3, 0xF582, false}), 0x035, {0x03, 0x82, 0xF5, 0x00});
}

// The checksum is CRC-16/CCITT-FALSE: its check value over "123456789" is 0x29B1, no points give
// 0xFFFF, and the 3 points of the example above 0xF582 (a Curve built from them alike).
TEST(CanCodec, CurveChecksumIsCrc16CcittFalse) {
  std::uint16_t crc = 0xFFFF;
  for (const char c : std::string("123456789")) crc = crc16_ccitt(crc, static_cast<std::uint8_t>(c));
  EXPECT_EQ(crc, 0x29B1);
  EXPECT_EQ(curve_checksum(std::span<const ldm::CurvePoint>{}), 0xFFFF);
  EXPECT_EQ(curve_checksum(static_cast<const ldm::Curve*>(nullptr)), 0xFFFF);
  const ldm::CurvePoint points[] = {{ldm::Duty::from_q16(-32'768), ldm::PositionNm{-12'000'000}},
                                    {ldm::Duty::from_q16(0), ldm::PositionNm{0}},
                                    {ldm::Duty::from_q16(32'768), ldm::PositionNm{9'000'000}}};
  EXPECT_EQ(curve_checksum(points), 0xF582);
  const ldm::Curve c = ldm::make_curve(points).value();
  EXPECT_EQ(curve_checksum(&c), 0xF582);
  static_assert(curve_checksum(std::span<const ldm::CurvePoint>{}) == 0xFFFF);
}

// Move's robust fields (protocol version 2): every value 0..50 of each round-trips with the other
// at its ends, 51..255 is refused naming the field (signal 2 or 3), and version 1's 5-byte Move is
// wrong_length.
TEST(CanCodec, MoveRobustFieldsRoundTripAndAreChecked) {
  int round_trips = 0, refused = 0;
  for (int profile = 0; profile <= 5; ++profile) {
    for (int pct = 0; pct <= 255; ++pct) {
      for (int other : {0, 50}) {
        for (int field = 0; field < 2; ++field) {
          Move m{-1'073'741 + pct * 4001, static_cast<std::uint8_t>(profile), 0, 0};
          (field == 0 ? m.robust_omega_pct : m.robust_zeta_pct) = static_cast<std::uint8_t>(pct);
          (field == 0 ? m.robust_zeta_pct : m.robust_omega_pct) = static_cast<std::uint8_t>(other);
          const CanFrame f = encode(3, m);
          ASSERT_EQ(f.len, 7);
          EXPECT_EQ(f.data[5], m.robust_omega_pct);
          EXPECT_EQ(f.data[6], m.robust_zeta_pct);
          const Decoded<Move> d = decode<Move>(f);
          if (pct <= kMaxRobustPct) {
            ASSERT_TRUE(d.ok()) << hex(f);
            EXPECT_EQ(d.msg.target_um, m.target_um);
            EXPECT_EQ(d.msg.profile, m.profile);
            EXPECT_EQ(d.msg.robust_omega_pct, m.robust_omega_pct) << hex(f);
            EXPECT_EQ(d.msg.robust_zeta_pct, m.robust_zeta_pct) << hex(f);
            ++round_trips;
          } else {
            EXPECT_EQ(d.reason, Reason::out_of_range) << hex(f);
            EXPECT_EQ(d.bad, 2 + field) << hex(f) << ": the field's index";
            EXPECT_EQ(unpack(message_of(Cmd::move), f).bad, 2 + field);
            ++refused;
          }
        }
      }
    }
  }
  // Protocol version 1's Move (5 bytes): refused for its length, whatever it says.
  CanFrame v1 = encode(1, Move{5000, 0});
  v1.len = 5;
  EXPECT_EQ(decode<Move>(v1).reason, Reason::wrong_length);
  std::printf("figure can_codec_move_robust_round_trips %d frames (limit 1224)\n", round_trips);
  std::printf("figure can_codec_move_robust_refusals %d frames (limit 4920)\n", refused);
  EXPECT_EQ(round_trips, 6 * 51 * 2 * 2);
  EXPECT_EQ(refused, 6 * 205 * 2 * 2);
}

// ---- (c) the committed DBC ----

TEST(CanDbc, CommittedFileIsWhatTheGeneratorWrites) {
  const std::string committed = read_text(kDbcPath);
  ASSERT_FALSE(committed.empty()) << "cannot read " << kDbcPath;
  const std::string diff = ldm::host::describe_difference(ldm::host::make_dbc(), committed);
  EXPECT_TRUE(diff.empty())
      << "docs/can/ldm.dbc differs from the protocol table's DBC (- generated, + committed):\n"
      << diff << "run: build/bin/ldm-can-dbc --out docs/can/ldm.dbc";
  std::printf("figure can_dbc_committed_differences %d files (limit 0)\n", diff.empty() ? 0 : 1);
}

TEST(CanDbc, DescribeDifferenceNamesTheFirstDifferentLine) {
  EXPECT_EQ(ldm::host::describe_difference("a\nb\n", "a\nb\n"), "");
  const std::string d = ldm::host::describe_difference("a\nb\nc\n", "a\nB\nc\n");
  EXPECT_NE(d.find("line 2"), std::string::npos) << d;
  EXPECT_NE(d.find("- b"), std::string::npos) << d;
  EXPECT_NE(d.find("+ B"), std::string::npos) << d;
  EXPECT_NE(ldm::host::describe_difference("a\n", "a\nb\n").find("+ b"), std::string::npos);
  EXPECT_FALSE(ldm::host::describe_difference("a\n", "a").empty());
}

// The program: --check passes on the committed file and fails, saying where, on a changed one;
// --out writes the generator's text.
TEST(CanDbc, ProgramWritesAndChecks) {
  const std::string exe = LDM_CAN_DBC_EXE;
  const std::string dir = testing::TempDir() + "ldm_test_can_dbc_" + std::to_string(getpid());
  ASSERT_EQ(mkdir(dir.c_str(), 0700), 0) << dir;
  EXPECT_EQ(std::system((exe + " --check " + kDbcPath + " > /dev/null").c_str()), 0);
  const std::string out = dir + "/out.dbc";
  ASSERT_EQ(std::system((exe + " --out " + out).c_str()), 0);
  EXPECT_EQ(read_text(out), ldm::host::make_dbc());
  std::string changed = ldm::host::make_dbc();
  const std::size_t at = changed.find("[0|3]");
  ASSERT_NE(at, std::string::npos);
  changed.replace(at, 5, "[0|4]");
  {
    std::ofstream f(out, std::ios::binary | std::ios::trunc);
    f << changed;
  }
  const std::string err = dir + "/err.txt";
  const int rc = std::system((exe + " --check " + out + " 2> " + err).c_str());
  ASSERT_TRUE(WIFEXITED(rc));
  EXPECT_EQ(WEXITSTATUS(rc), 1);
  const std::string msg = read_text(err);
  EXPECT_NE(msg.find("[0|4]"), std::string::npos) << msg;
  EXPECT_NE(msg.find("--out"), std::string::npos) << msg;
  EXPECT_NE(std::system((exe + " --check " + dir + "/no_such_file.dbc 2> /dev/null").c_str()), 0);
  EXPECT_EQ(std::system((exe + " --help > /dev/null").c_str()), 0);
  std::remove(out.c_str());
  std::remove(err.c_str());
  rmdir(dir.c_str());
}

// ---- (d) the DBC read back by an independent reader ----

const dbc::Database& committed_database() {
  static const dbc::Database db = dbc::parse(read_text(kDbcPath));
  return db;
}

TEST(CanDbc, ReaderFindsEveryMessageAndSignalOfTheTable) {
  const dbc::Database& db = committed_database();
  EXPECT_EQ(db.version, std::to_string(kProtocolVersion));
  EXPECT_EQ(db.nodes, (std::vector<std::string>{"Host", "Node1"}));
  EXPECT_EQ(db.attributes.at("ProtocolVersion"), std::to_string(kProtocolVersion));
  EXPECT_EQ(db.attributes.at("BusType"), "CAN");
  EXPECT_NE(db.comment.find("(n - 1) << 5"), std::string::npos) << db.comment;
  EXPECT_NE(db.comment.find("remote frame"), std::string::npos) << db.comment;
  ASSERT_EQ(db.messages.size(), kMessages.size());
  int signals = 0;
  for (const Message& m : kMessages) {
    const dbc::Message* d = db.by_id(frame_id(1, m.cmd));
    ASSERT_NE(d, nullptr) << m.name;
    EXPECT_FALSE(d->extended());
    EXPECT_EQ(d->name, m.name);
    EXPECT_EQ(d->len, m.len) << m.name;
    const std::string sender = m.sender == Sender::host ? "Host" : "Node1";
    const std::string receiver = m.sender == Sender::host ? "Node1" : "Host";
    EXPECT_EQ(d->sender, sender) << m.name;
    EXPECT_EQ(d->comment.rfind(m.comment, 0), 0u) << m.name << ": " << d->comment;
    if (m.remote) {
      EXPECT_NE(d->comment.find("remote frame"), std::string::npos) << m.name;
    }
    if (m.broadcast) {
      EXPECT_NE(d->comment.find("broadcast"), std::string::npos) << m.name;
    }
    ASSERT_EQ(d->signals.size(), m.signal_count) << m.name;
    for (unsigned i = 0; i < m.signal_count; ++i) {
      const Signal& s = m.signals[i];
      const dbc::Signal& ds = d->signals[i];
      const std::string where = std::string(m.name) + "." + s.name;
      EXPECT_EQ(ds.name, s.name) << where;
      EXPECT_EQ(ds.multiplex, "") << where;
      EXPECT_EQ(ds.start, s.start) << where;
      EXPECT_EQ(ds.bits, s.bits) << where;
      EXPECT_TRUE(ds.little_endian) << where;
      EXPECT_EQ(ds.is_signed, s.is_signed) << where;
      EXPECT_EQ(ds.factor, 1.0) << where;
      EXPECT_EQ(ds.offset, 0.0) << where;
      EXPECT_EQ(ds.min, static_cast<double>(s.min)) << where;
      EXPECT_EQ(ds.max, static_cast<double>(s.max)) << where;
      EXPECT_EQ(ds.unit, s.unit) << where;
      EXPECT_EQ(ds.receivers, std::vector<std::string>{receiver}) << where;
      std::map<std::int64_t, std::string> values;
      for (const ValueName& v : s.values) values[v.value] = v.name;
      EXPECT_EQ(ds.values, values) << where;
      ++signals;
    }
  }
  const dbc::Message* hb = db.by_name("Heartbeat");
  ASSERT_NE(hb, nullptr);
  EXPECT_EQ(hb->attributes.at("GenMsgCycleTime"), std::to_string(kDefaultHeartbeatMs));
  std::printf("figure can_dbc_messages_checked %zu messages (limit %zu)\n", db.messages.size(),
              kMessageCount);
  std::printf("figure can_dbc_signals_checked %d signals (limit %d)\n", signals, kSignalCount);
  EXPECT_EQ(signals, kSignalCount);
}

// Random valid frames of every message, built bit by bit from the DBC's definition of its
// signals (with random bits where no signal is), decode through the codec to the same values,
// and the codec's own frame of those values is the same bytes (those bits 0).
TEST(CanDbc, RandomFramesDecodeAsTheCodecDecodes) {
  const dbc::Database& db = committed_database();
  std::mt19937_64 rng(99);
  constexpr int kFramesPerMessage = 10'000;
  long compared = 0;
  for (const Message& m : kMessages) {
    const dbc::Message* d = db.by_id(frame_id(1, m.cmd));
    ASSERT_NE(d, nullptr) << m.name;
    ASSERT_EQ(d->signals.size(), m.signal_count);
    for (int k = 0; k < kFramesPerMessage; ++k) {
      Values v{};
      std::vector<std::uint8_t> data(d->len, 0);
      const bool junk = k % 2 == 1;
      if (junk)
        for (auto& b : data) b = static_cast<std::uint8_t>(rng());
      for (unsigned i = 0; i < m.signal_count; ++i) {
        const dbc::Signal& s = d->signals[i];
        v[i] = std::uniform_int_distribution<std::int64_t>(static_cast<std::int64_t>(s.min),
                                                           static_cast<std::int64_t>(s.max))(rng);
        dbc::put_raw_value(s, v[i], data);
      }
      CanFrame f;
      f.id = static_cast<std::uint16_t>(d->id());
      f.len = static_cast<std::uint8_t>(data.size());
      std::copy(data.begin(), data.end(), f.data.begin());
      const Unpacked u = unpack(m, f);
      ASSERT_EQ(u.reason, Reason::none) << m.name << " " << hex(f);
      for (unsigned i = 0; i < m.signal_count; ++i) {
        ASSERT_EQ(u.values[i], v[i]) << m.name << "." << m.signals[i].name << " " << hex(f);
        ASSERT_EQ(dbc::raw_value(d->signals[i], data), v[i]) << m.name << "." << m.signals[i].name;
      }
      if (!junk) {
        ASSERT_EQ(pack(m, 1, v), f) << m.name << " " << hex(f);
      }
      const dbc::Frame df{f.id, false, false, f.len, data};
      const auto by_dbc = dbc::decode(db, df);
      ASSERT_TRUE(by_dbc.has_value());
      for (unsigned i = 0; i < m.signal_count; ++i) ASSERT_EQ(by_dbc->at(m.signals[i].name), u.values[i]);
      ++compared;
    }
  }
  std::printf("figure can_dbc_frames_compared %ld frames (limit %ld)\n", compared,
              static_cast<long>(kMessageCount) * kFramesPerMessage);
  EXPECT_EQ(compared, static_cast<long>(kMessageCount) * kFramesPerMessage);
}

TEST(CanDbc, ReaderReadsCandumpLines) {
  auto f = dbc::parse_candump_line("  can0  024   [5]  88 13 00 00 00");
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->id, 0x024u);
  EXPECT_EQ(f->len, 5u);
  EXPECT_EQ(f->data, (std::vector<std::uint8_t>{0x88, 0x13, 0, 0, 0}));
  f = dbc::parse_candump_line("(1700000000.000100) vcan0 02D#R");
  ASSERT_TRUE(f.has_value());
  EXPECT_TRUE(f->remote);
  EXPECT_EQ(f->id, 0x02Du);
  f = dbc::parse_candump_line("  can0  02D   [0]  remote request");
  ASSERT_TRUE(f.has_value());
  EXPECT_TRUE(f->remote);
  f = dbc::parse_candump_line("cansend can0 022#");
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->len, 0u);
  EXPECT_FALSE(dbc::parse_candump_line("no frame here").has_value());
  EXPECT_FALSE(dbc::parse_candump_line("can0 024#881").has_value());
  const auto values = dbc::decode(committed_database(), *dbc::parse_candump_line("can0 024#88130000050A00"));
  ASSERT_TRUE(values.has_value());
  EXPECT_EQ(values->at("target_um"), 5000);
  EXPECT_EQ(values->at("profile"), 5);
  EXPECT_EQ(values->at("robust_omega_pct"), 10);
  EXPECT_EQ(values->at("robust_zeta_pct"), 0);
  // Protocol version 1's 5-byte Move is not a Move of this one.
  EXPECT_FALSE(
      dbc::decode(committed_database(), *dbc::parse_candump_line("can0 024#8813000000")).has_value());
  EXPECT_THROW(dbc::parse("BO_ 1 M: 8 X\n SG_ s : 0|8@1* (1,0) [0|1] \"\" Y\n"), dbc::ParseError);
}

// ---- (e) docs/can/protocol.md against the table ----

std::vector<std::string> doc_lines() {
  std::istringstream in(read_text(kDocPath));
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

// The cells of a markdown table row, trimmed ("| a | b |" -> {"a", "b"}).
std::vector<std::string> cells(const std::string& row) {
  std::vector<std::string> out;
  std::size_t at = row.find('|');
  while (at != std::string::npos) {
    const std::size_t next = row.find('|', at + 1);
    if (next == std::string::npos) break;
    std::string c = row.substr(at + 1, next - at - 1);
    c.erase(0, c.find_first_not_of(' '));
    c.erase(c.find_last_not_of(' ') + 1);
    out.push_back(c);
    at = next;
  }
  return out;
}

std::string range_text(std::int64_t lo, std::int64_t hi) {
  return std::to_string(lo) + ".." + std::to_string(hi);
}

// Every message has its section ("### 0xNN Name: ..., N bytes"), every signal its row there:
// bits, type, unit and range as the table has them.
TEST(CanDoc, LayoutTablesMatchTheTable) {
  const auto lines = doc_lines();
  ASSERT_FALSE(lines.empty()) << "cannot read " << kDocPath;
  std::set<std::string> rows_seen;
  std::set<std::string> sections_seen;
  const Message* current = nullptr;
  for (const std::string& line : lines) {
    if (line.rfind("### ", 0) == 0) {
      current = nullptr;
      for (const Message& m : kMessages) {
        char head[64];
        std::snprintf(head, sizeof head, "### 0x%02X %s: ", static_cast<unsigned>(m.cmd), m.name);
        if (line.rfind(head, 0) != 0) continue;
        current = &m;
        sections_seen.insert(m.name);
        const std::string size = m.len == 0 ? "no data" : std::to_string(m.len) + " bytes";
        EXPECT_NE(line.find(size), std::string::npos) << line;
        EXPECT_NE(line.find(m.sender == Sender::host ? "host → node" : "node → host"), std::string::npos)
            << line;
      }
      continue;
    }
    if (current == nullptr || line.rfind("| ", 0) != 0) continue;
    const auto c = cells(line);
    if (c.size() != 7 || c[2].size() < 3 || c[2].front() != '`') continue;
    const std::string name = c[2].substr(1, c[2].size() - 2);
    const Signal* s = nullptr;
    for (unsigned i = 0; i < current->signal_count; ++i)
      if (name == current->signals[i].name) s = &current->signals[i];
    ASSERT_NE(s, nullptr) << current->name << " has no signal " << name << ": " << line;
    const std::string where = std::string(current->name) + "." + name;
    EXPECT_TRUE(rows_seen.insert(where).second) << where << " twice";
    const std::string bits = s->bits == 1
                                 ? std::to_string(s->start)
                                 : std::to_string(s->start) + ".." + std::to_string(s->start + s->bits - 1);
    EXPECT_EQ(c[0], bits) << where;
    EXPECT_EQ(c[3], (s->is_signed ? "int" : "uint") + std::to_string(s->bits)) << where;
    EXPECT_EQ(c[4], s->unit) << where;
    EXPECT_EQ(c[5], range_text(s->min, s->max)) << where;
  }
  int signals = 0;
  for (const Message& m : kMessages) {
    EXPECT_TRUE(sections_seen.count(m.name)) << "no section for " << m.name;
    for (unsigned i = 0; i < m.signal_count; ++i, ++signals)
      EXPECT_TRUE(rows_seen.count(std::string(m.name) + "." + m.signals[i].name))
          << "no row for " << m.name << "." << m.signals[i].name;
  }
  std::printf("figure can_doc_layout_rows_checked %zu signals (limit %d)\n", rows_seen.size(), signals);
  EXPECT_EQ(rows_seen.size(), static_cast<std::size_t>(signals));
}

// The parameter table, and the tables of reasons, node states, fault codes: number and name as
// the code has them.
TEST(CanDoc, ParameterAndValueTablesMatchTheTable) {
  const auto lines = doc_lines();
  ASSERT_FALSE(lines.empty());
  std::vector<std::vector<std::string>> rows;
  for (const std::string& line : lines)
    if (line.rfind("| ", 0) == 0) rows.push_back(cells(line));
  auto find_row = [&](const std::string& first,
                      const std::string& second) -> const std::vector<std::string>* {
    for (const auto& r : rows)
      if (r.size() >= 2 && r[0] == first && r[1] == second) return &r;
    return nullptr;
  };
  for (const ParamInfo& p : kParams) {
    const auto* r = find_row(std::to_string(static_cast<unsigned>(p.id)), std::string("`") + p.name + "`");
    ASSERT_NE(r, nullptr) << "no parameter row for " << p.name;
    ASSERT_EQ(r->size(), 5u) << p.name;
    EXPECT_EQ((*r)[2], p.unit) << p.name;
    EXPECT_EQ((*r)[3], range_text(p.min, p.max)) << p.name;
    EXPECT_EQ((*r)[4].rfind(p.applies_now ? "at once" : "next start", 0), 0u) << p.name << ": " << (*r)[4];
  }
  int named = 0;
  for (std::span<const ValueName> names :
       {std::span<const ValueName>(kReasonNames), std::span<const ValueName>(kStateNames),
        std::span<const ValueName>(kFaultNames)}) {
    for (const ValueName& v : names) {
      EXPECT_NE(find_row(std::to_string(v.value), std::string("`") + v.name + "`"), nullptr)
          << "no row " << v.value << " `" << v.name << "`";
      ++named;
    }
  }
  std::printf("figure can_doc_parameters_checked %zu parameters (limit 9)\n", kParams.size());
  std::printf("figure can_doc_value_names_checked %d names (limit 26)\n", named);
  EXPECT_EQ(named, 26);
}

// Every `cansend can0 ID#DATA` line is a frame of a host command, a valid one unless it says
// "# refused: REASON", and then the next candump line is the node's Error for it with that
// reason (and, where the codec itself refuses, the codec's reason and detail); every candump
// answer line is a valid frame of a node message. The DBC decodes each valid frame alike.
TEST(CanDoc, EveryExampleFrameIsValidOrRefusedAsItSays) {
  const auto lines = doc_lines();
  ASSERT_FALSE(lines.empty()) << "cannot read " << kDocPath;
  const dbc::Database& db = committed_database();
  int sent = 0, answers = 0, remote = 0, refused = 0;
  struct Pending {
    CanFrame frame;
    std::string reason;
  };
  std::optional<Pending> pending;
  for (const std::string& line : lines) {
    const bool is_send = line.find("cansend can0 ") != std::string::npos;
    const bool is_dump = line.rfind("  can0  ", 0) == 0;
    if (!is_send && !is_dump) continue;
    const auto f = dbc::parse_candump_line(line.substr(line.find("can0")));
    ASSERT_TRUE(f.has_value()) << "not a frame: " << line;
    ASSERT_FALSE(f->extended) << line;
    ASSERT_LE(f->id, CanFrame::kMaxId) << line;
    CanFrame cf;
    cf.id = static_cast<std::uint16_t>(f->id);
    cf.len = static_cast<std::uint8_t>(f->len);
    cf.remote = f->remote;
    std::copy(f->data.begin(), f->data.end(), cf.data.begin());
    const std::uint8_t node = node_of(cf.id);
    const std::uint8_t command = command_of(cf.id);
    const Message* m = message_of(command);
    if (is_dump) {
      ASSERT_NE(m, nullptr) << line;
      EXPECT_EQ(m->sender, Sender::node) << line;
      EXPECT_NE(node, kBroadcast) << line;
      EXPECT_EQ(unpack(*m, cf).reason, Reason::none) << "the codec refuses an answer: " << line;
      if (pending) {
        const Decoded<Error> e = decode<Error>(cf);
        ASSERT_TRUE(e.ok()) << "the answer to a refused command is not an Error: " << line;
        const std::uint8_t to = node_of(pending->frame.id);
        EXPECT_EQ(node, to == kBroadcast ? 1 : to) << line;
        EXPECT_EQ(e.msg.command, command_of(pending->frame.id)) << line;
        const char* name = name_of(kReasonNames, static_cast<int>(e.msg.reason));
        EXPECT_EQ(std::string(name ? name : "?"), pending->reason) << line;
        const Message* pm = message_of(command_of(pending->frame.id));
        if (pm != nullptr && !pending->frame.remote && pm->sender == Sender::host) {
          const Unpacked u = unpack(*pm, pending->frame);
          if (u.reason == Reason::wrong_length) {
            EXPECT_EQ(e.msg.reason, Reason::wrong_length) << line;
            EXPECT_EQ(e.msg.detail, pending->frame.len) << line;
          } else if (u.reason == Reason::out_of_range) {
            EXPECT_EQ(e.msg.reason, Reason::out_of_range) << line;
            EXPECT_EQ(e.msg.detail, u.bad) << line;
          }
        }
        pending.reset();
        ++refused;
      }
      ++answers;
    } else {
      ASSERT_FALSE(pending.has_value()) << "a refused example without its Error: " << line;
      const std::size_t r = line.find("# refused: ");
      if (r != std::string::npos) {
        pending = Pending{cf, line.substr(r + 11, line.find_first_of(" \t", r + 11) - (r + 11))};
        ++sent;
        continue;
      }
      ASSERT_NE(m, nullptr) << "no such command: " << line;
      if (cf.remote) {
        EXPECT_TRUE(m->remote) << "a remote frame for a message no node answers: " << line;
        EXPECT_NE(node, kBroadcast) << line;
        ++remote;
        continue;
      }
      EXPECT_EQ(m->sender, Sender::host) << line;
      if (node == kBroadcast) {
        EXPECT_TRUE(m->broadcast) << "a broadcast nodes do not take: " << line;
      }
      EXPECT_EQ(unpack(*m, cf).reason, Reason::none) << "the codec refuses: " << line;
      ++sent;
    }
    if (!cf.remote && m != nullptr && cf.len == m->len) {
      // The DBC describes node 1: move the id there.
      dbc::Frame at_node1 = *f;
      at_node1.id = frame_id(1, m->cmd);
      const auto by_dbc = dbc::decode(db, at_node1);
      ASSERT_TRUE(by_dbc.has_value()) << line;
      const Unpacked u = unpack(*m, cf);
      for (unsigned i = 0; i < m->signal_count; ++i)
        EXPECT_EQ(by_dbc->at(m->signals[i].name), u.values[i]) << line;
    }
  }
  EXPECT_FALSE(pending.has_value()) << "the last refused example has no Error";
  std::printf("figure can_doc_example_commands %d frames (limit >= 30)\n", sent);
  std::printf("figure can_doc_example_refusals %d frames (limit >= 16)\n", refused);
  std::printf("figure can_doc_example_answers %d frames (limit >= 25)\n", answers);
  std::printf("figure can_doc_example_remote_frames %d frames (limit >= 4)\n", remote);
  EXPECT_GE(sent, 30);
  EXPECT_GE(refused, 16);
  EXPECT_GE(answers, 25);
  EXPECT_GE(remote, 4);
}

// The examples played, in the document's order, to node 1 on the real application with the
// boards' calibration (100 us ticks, the 57.97 % limit, no parameter storage): after each
// `cansend` frame the node runs 0.3 s, and its Error, ParamValue and (asked for) Status frames
// must be exactly the doc's answer lines, in order; a heartbeat line must have the state, fault
// and move_done of the node's (the remote frame's answer, else its last periodic one).
struct DocNode {
  using Dog = ldm::hal::FakeWatchdog;
  using DocApp = ldm::App<ldm::hal::FakeBridge, Dog, ldm::hal::SpinLock>;
  struct Port {
    std::vector<CanFrame> sent;
    bool try_send(const CanFrame& f) {
      sent.push_back(f);
      return true;
    }
    bool try_receive(CanFrame&) { return false; }
    ldm::hal::CanBusState bus_state() const { return ldm::hal::CanBusState::active; }
  };
  static NodeParams params() {
    NodeParams p;
    p.omega_urad_s = static_cast<std::int32_t>(ldm::board::kDefaultOmegaUradS);
    p.zeta_ppm = static_cast<std::int32_t>(ldm::board::kDefaultZetaPpm);
    p.gain_nm_per_duty = ldm::board::kDefaultGainNmPerDuty;
    p.duty_limit_pct_x100 = 5797;
    p.tick_us = 100;
    p.node_id = 1;
    return p;
  }
  ldm::Model model = ldm::make_model(ldm::board::default_model(100)).value();
  ldm::hal::FakeClock clock;
  ldm::hal::FakeBridge bridge{clock, 65535};
  ldm::hal::SpinLock lock;
  Dog dog;
  DocApp app{bridge, dog, lock, model,
             ldm::AppConfig{ldm::board::kDefaultLimit, ldm::ticks_covering(ldm::kPlanDeadlineUs, 100),
                            ldm::ticks_covering(1000, 100)}};
  NoParamStore store;
  NodeParams p = params();
  Node<DocApp, NoParamStore> node{app, p, store};
  Port port;
  DocNode() { app.start(); }
  void tick(int n) {
    for (int i = 0; i < n; ++i) {
      app.on_tick();
      app.poll();
      node.poll(port);
      clock.advance();
    }
  }
};

std::string candump_text(const CanFrame& f) {
  char buf[80];
  int n = std::snprintf(buf, sizeof buf, "  can0  %03X   [%u] ", f.id, f.len);
  for (unsigned i = 0; i < f.len; ++i)
    n += std::snprintf(buf + n, sizeof buf - static_cast<std::size_t>(n), " %02X", f.data[i]);
  return buf;
}

TEST(CanDoc, ExamplesAreWhatANodeAnswers) {
  const auto lines = doc_lines();
  ASSERT_FALSE(lines.empty());
  // The session: each cansend frame with the answer lines that follow it.
  struct Step {
    std::string line;
    CanFrame frame;
    std::vector<CanFrame> answers;
  };
  std::vector<Step> steps;
  auto frame_of = [](const std::string& line) {
    const auto f = dbc::parse_candump_line(line.substr(line.find("can0")));
    CanFrame cf;
    if (!f) return cf;
    cf.id = static_cast<std::uint16_t>(f->id);
    cf.len = static_cast<std::uint8_t>(f->len);
    cf.remote = f->remote;
    std::copy(f->data.begin(), f->data.end(), cf.data.begin());
    return cf;
  };
  for (const std::string& line : lines) {
    if (line.find("cansend can0 ") != std::string::npos) {
      steps.push_back({line, frame_of(line), {}});
    } else if (line.rfind("  can0  ", 0) == 0) {
      ASSERT_FALSE(steps.empty()) << line;
      steps.back().answers.push_back(frame_of(line));
    }
  }
  ASSERT_GE(steps.size(), 30u);
  DocNode n;
  n.tick(1);
  int compared = 0;
  for (const Step& s : steps) {
    n.port.sent.clear();
    n.node.receive(s.frame);
    n.tick(1);
    const std::vector<CanFrame> first = n.port.sent;
    n.tick(3000);
    const std::uint8_t asked = s.frame.remote ? command_of(s.frame.id) : 0;
    // The answers the doc must list: every Error and ParamValue, and the Status asked for; the
    // heartbeat to compare: the remote frame's answer, else the last periodic one.
    std::vector<CanFrame> got;
    const CanFrame* heartbeat = nullptr;
    bool status_taken = false;
    for (const CanFrame& f : n.port.sent) {
      const std::uint8_t c = command_of(f.id);
      if (c == static_cast<std::uint8_t>(Cmd::heartbeat)) {
        heartbeat = &f;
      } else if (c != static_cast<std::uint8_t>(Cmd::status)) {
        got.push_back(f);
      } else if (asked == c && !status_taken) {
        got.push_back(f);
        status_taken = true;
      }
    }
    if (asked == static_cast<std::uint8_t>(Cmd::heartbeat)) {
      heartbeat = nullptr;
      for (const CanFrame& f : first)
        if (command_of(f.id) == asked && heartbeat == nullptr) heartbeat = &f;
    }
    std::string node_said;
    for (const CanFrame& f : got) node_said += candump_text(f) + "\n";
    if (heartbeat != nullptr) node_said += candump_text(*heartbeat) + " (heartbeat)\n";
    std::vector<CanFrame> want;
    for (const CanFrame& a : s.answers) {
      if (command_of(a.id) == static_cast<std::uint8_t>(Cmd::heartbeat)) {
        ASSERT_NE(heartbeat, nullptr) << s.line << ": no heartbeat; the node said:\n" << node_said;
        for (int i = 0; i < 3; ++i)
          EXPECT_EQ(a.data[i], heartbeat->data[i])
              << s.line << ": heartbeat byte " << i << "; the node said:\n"
              << node_said;
        ++compared;
      } else {
        want.push_back(a);
      }
    }
    ASSERT_EQ(want.size(), got.size()) << s.line << ": the node said:\n" << node_said;
    for (std::size_t i = 0; i < want.size(); ++i) {
      EXPECT_EQ(want[i], got[i]) << s.line << ": the doc says\n"
                                 << candump_text(want[i]) << "\nthe node said:\n"
                                 << node_said;
      ++compared;
    }
  }
  std::printf("figure can_doc_session_steps %zu frames (limit >= 30)\n", steps.size());
  std::printf("figure can_doc_session_answers_compared %d frames (limit >= 25)\n", compared);
  EXPECT_GE(compared, 25);
}

}  // namespace
