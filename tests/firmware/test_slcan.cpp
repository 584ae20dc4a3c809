// SLCAN (slcan.hpp): frames through the encoder and the byte-at-a-time parser and back, the same
// lines whichever way the bytes are fed, every kind of malformed line refused with the parser in
// step again at the next line, and the adapter's answers to a host's commands.
//
// Built a second time with LDM_SLCAN_FREESTANDING_CHECK (tests/firmware/CMakeLists.txt) as an
// object with -ffreestanding -fno-exceptions -fno-rtti -mgeneral-regs-only: then only the block
// below is compiled, which proves the header needs no floating point, exceptions or heap.
#include "ldm/hal/slcan.hpp"

#ifdef LDM_SLCAN_FREESTANDING_CHECK

namespace {
ldm::slcan::Parser parser;
ldm::slcan::Device device;
}  // namespace

extern "C" unsigned ldm_check_slcan_byte(char c, char* out) {
  ldm::slcan::Line line;
  if (!parser.feed(c, line)) return 0;
  const ldm::slcan::Device::Reply r = device.on_line(line);
  for (unsigned i = 0; i < r.answer.size; ++i) out[i] = r.answer.chars[i];
  return r.answer.size;
}
extern "C" unsigned ldm_check_slcan_encode(unsigned id, unsigned len, char* out) {
  ldm::hal::CanFrame f;
  f.id = static_cast<std::uint16_t>(id);
  f.len = static_cast<std::uint8_t>(len);
  const ldm::slcan::Text t = device.to_host(f, 1234);
  for (unsigned i = 0; i < t.size; ++i) out[i] = t.chars[i];
  return t.size;
}

#else

#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <string>
#include <vector>

namespace {

using namespace ldm::slcan;
using ldm::hal::CanFrame;

std::string text_of(const Text& t) { return std::string(t.data(), t.size); }

// Every line in `bytes`, fed one byte at a time.
std::vector<Line> parse_bytes(Parser& p, const std::string& bytes) {
  std::vector<Line> lines;
  Line l;
  for (char c : bytes)
    if (p.feed(c, l)) lines.push_back(l);
  return lines;
}
std::vector<Line> parse_bytes(const std::string& bytes) {
  Parser p;
  return parse_bytes(p, bytes);
}

bool same(const Line& a, const Line& b) {
  return a.kind == b.kind && a.error == b.error && a.frame == b.frame && a.has_timestamp == b.has_timestamp &&
         a.timestamp_ms == b.timestamp_ms && a.answer == b.answer && a.value == b.value && a.text == b.text &&
         a.discarded == b.discarded;
}

CanFrame random_frame(std::mt19937& rng, std::uint16_t id, std::uint8_t len, bool remote) {
  CanFrame f;
  f.id = id;
  f.len = len;
  f.remote = remote;
  if (!remote)
    for (unsigned i = 0; i < len; ++i) f.data[i] = static_cast<std::uint8_t>(rng() & 0xFF);
  return f;
}

TEST(Slcan, EncodesUpperCaseLinesAsLawicelWritesThem) {
  CanFrame f;
  f.id = 0x12A;
  f.len = 3;
  f.data = {0x11, 0xab, 0x0f};
  EXPECT_EQ(text_of(encode(f)), "t12A311AB0F\r");
  EXPECT_EQ(text_of(encode(f, true, 0xEA5F)), "t12A311AB0FEA5F\r");
  EXPECT_EQ(text_of(encode(f, true, 60'001)), "t12A311AB0F0001\r");  // wraps at 60,000 ms
  CanFrame r;
  r.id = 0x7FF;
  r.len = 8;
  r.remote = true;
  EXPECT_EQ(text_of(encode(r)), "r7FF8\r");
  CanFrame empty;
  EXPECT_EQ(text_of(encode(empty)), "t0000\r");
  CanFrame bad = f;
  bad.id = 0x800;
  EXPECT_EQ(encode(bad).size, 0);
  bad = f;
  bad.len = 9;
  EXPECT_EQ(encode(bad).size, 0);
  CanFrame full;
  full.id = 0x7FF;
  full.len = 8;
  full.data = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF};
  EXPECT_EQ(encode(full, true, 59'999).size, Text::kCapacity);
}

TEST(Slcan, EveryIdLengthAndKindRoundTrips) {
  std::mt19937 rng(20240611);
  Parser p;
  long frames = 0, mismatches = 0;
  for (unsigned len = 0; len <= 8; ++len) {
    for (int remote = 0; remote < 2; ++remote) {
      for (unsigned id = 0; id <= CanFrame::kMaxId; ++id) {
        const CanFrame f =
            random_frame(rng, static_cast<std::uint16_t>(id), static_cast<std::uint8_t>(len), remote != 0);
        const bool stamped = (id % 3) == 0;
        const auto ms = static_cast<std::uint16_t>(rng() % kTimestampWrap);
        const Text t = encode(f, stamped, ms);
        ASSERT_GT(t.size, 0);
        for (unsigned i = 0; i + 1 < t.size; ++i) {
          const char c = t.chars[i];
          ASSERT_FALSE(c >= 'a' && c <= 'f' && i > 0) << "lower-case hex in " << text_of(t);
        }
        const auto lines = parse_bytes(p, text_of(t));
        ++frames;
        if (lines.size() != 1 || lines[0].kind != Kind::frame || !(lines[0].frame == f) ||
            lines[0].has_timestamp != stamped || (stamped && lines[0].timestamp_ms != ms)) {
          ++mismatches;
          ADD_FAILURE() << "round trip of " << text_of(t);
        }
      }
    }
  }
  std::printf("figure slcan_round_trip_frames %ld frames (limit >= %d)\n", frames, 2 * 9 * 2048);
  std::printf("figure slcan_round_trip_mismatches %ld frames (limit 0)\n", mismatches);
  EXPECT_EQ(frames, 2 * 9 * 2048);
  EXPECT_EQ(mismatches, 0);
}

TEST(Slcan, ReadsHexInEitherCase) {
  const auto lines = parse_bytes("t12a2abCd\rr7fF0\r");
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0].frame.id, 0x12A);
  EXPECT_EQ(lines[0].frame.data[0], 0xAB);
  EXPECT_EQ(lines[0].frame.data[1], 0xCD);
  EXPECT_EQ(lines[1].frame.id, 0x7FF);
  EXPECT_TRUE(lines[1].frame.remote);
}

// A stream of frames, commands, answers and malformed lines.
std::string mixed_stream(std::mt19937& rng, int lines) {
  const char* const others[] = {
      "O",           "C",     "S6",  "S9",        "V",       "V1013",
      "N",           "NA1B2", "F",   "F2A",       "Z1",      "Z0",
      "Z",           "z",     "",    "t12G0",     "t1239",   "t8000",
      "T1234567800", "X",     "t12", "r1230FFFF", "t1230\n", "0123456789012345678901234567890123456789"};
  std::string s;
  for (int i = 0; i < lines; ++i) {
    if (rng() % 3 == 0) {
      s += others[rng() % (sizeof others / sizeof others[0])];
      s += rng() % 7 == 0 ? kBell : kCr;
      if (rng() % 5 == 0) s += '\n';
    } else {
      const auto len = static_cast<std::uint8_t>(rng() % 9);
      s += text_of(encode(random_frame(rng, static_cast<std::uint16_t>(rng() % 0x800), len, rng() % 4 == 0),
                          rng() % 2 == 0, static_cast<std::uint16_t>(rng() % kTimestampWrap)));
    }
  }
  return s;
}

TEST(Slcan, ByteAtATimeAndWholeBuffersGiveTheSameLines) {
  std::mt19937 rng(7);
  const std::string stream = mixed_stream(rng, 5000);
  Parser one;
  const auto by_byte = parse_bytes(one, stream);
  Parser whole;
  std::vector<Line> by_buffer;
  const std::size_t n =
      whole.feed(stream.data(), stream.size(), [&](const Line& l) { by_buffer.push_back(l); });
  EXPECT_EQ(n, by_buffer.size());
  // In random pieces, as a UART's DMA or a read() would hand them over.
  Parser pieces;
  std::vector<Line> by_piece;
  for (std::size_t at = 0; at < stream.size();) {
    const std::size_t len = std::min<std::size_t>(1 + rng() % 40, stream.size() - at);
    pieces.feed(stream.data() + at, len, [&](const Line& l) { by_piece.push_back(l); });
    at += len;
  }
  ASSERT_EQ(by_byte.size(), by_buffer.size());
  ASSERT_EQ(by_byte.size(), by_piece.size());
  std::size_t frames = 0, invalid = 0;
  for (std::size_t i = 0; i < by_byte.size(); ++i) {
    EXPECT_TRUE(same(by_byte[i], by_buffer[i])) << "line " << i;
    EXPECT_TRUE(same(by_byte[i], by_piece[i])) << "line " << i;
    frames += by_byte[i].kind == Kind::frame ? 1 : 0;
    invalid += by_byte[i].kind == Kind::invalid ? 1 : 0;
  }
  EXPECT_GT(frames, 2500u);
  EXPECT_GT(invalid, 100u);
}

TEST(Slcan, EveryMalformedLineIsRefusedAndTheNextGoodLineStillParses) {
  struct Case {
    std::string line;
    Error error;
  };
  const std::vector<Case> cases{
      {"t12G0", Error::bad_hex},
      {"t1232GG11", Error::bad_hex},
      {"t1230ZZZZ", Error::bad_hex},  // the timestamp
      {"t1239", Error::bad_length},
      {"t123A00112233445566778899", Error::bad_length},
      {"t123-", Error::bad_length},
      {"t8000", Error::id_out_of_range},
      {"rFFF0", Error::id_out_of_range},
      {"t123211", Error::wrong_size},    // two bytes announced, one given
      {"t12311122", Error::wrong_size},  // one byte announced, two given
      {"t1230123", Error::wrong_size},   // three characters after the data: not a timestamp
      {"r12301", Error::wrong_size},     // a remote frame has no data
      {"t12", Error::wrong_size},
      {"O1", Error::wrong_size},
      {"S", Error::wrong_size},
      {"S10", Error::wrong_size},
      {"S9", Error::bad_argument},
      {"Z2", Error::bad_argument},
      {"V12 4", Error::bad_argument},
      {"F1G", Error::bad_hex},
      {"X", Error::unknown_command},
      {"s0014", Error::unknown_command},  // bit timing registers: not supported
      {"\x01", Error::unknown_command},
      {"T123456780", Error::extended_frame},
      {"R123456780", Error::extended_frame},
      {std::string(kMaxLine + 1, '1'), Error::too_long},
      {"t7FF8" + std::string(200, 'A'), Error::too_long},
  };
  const std::string good = "t7FF2BEEF\r";
  for (const Case& c : cases) {
    Parser p;
    const auto lines = parse_bytes(p, c.line + "\r" + good);
    ASSERT_EQ(lines.size(), 2u) << c.line;
    EXPECT_EQ(lines[0].kind, Kind::invalid) << c.line;
    EXPECT_EQ(lines[0].error, c.error) << c.line << ": " << to_string(lines[0].error);
    EXPECT_EQ(lines[1].kind, Kind::frame) << "after " << c.line;
    EXPECT_EQ(lines[1].frame.id, 0x7FF) << "after " << c.line;
    EXPECT_EQ(lines[1].frame.data[1], 0xEF) << "after " << c.line;
    EXPECT_EQ(p.pending(), 0u);
  }
  // A line cut short by a BEL: dropped and said so; the next line parses.
  const auto cut = parse_bytes("t12\a" + good);
  ASSERT_EQ(cut.size(), 2u);
  EXPECT_EQ(cut[0].kind, Kind::bell);
  EXPECT_TRUE(cut[0].discarded);
  EXPECT_EQ(cut[1].kind, Kind::frame);
  // Exactly kMaxLine characters is not too long.
  const auto longest = parse_bytes("T1111222281122334455667788EA5F\r");
  ASSERT_EQ(longest.size(), 1u);
  EXPECT_EQ(longest[0].error, Error::extended_frame);
}

TEST(Slcan, AnswersAHostReadsAreParsedAsAnswers) {
  const auto lines = parse_bytes("\r\az\rZ\rV1013\rNA1B2\rF20\r\r\n\r");
  ASSERT_EQ(lines.size(), 9u);
  EXPECT_EQ(lines[0].kind, Kind::empty);
  EXPECT_EQ(lines[1].kind, Kind::bell);
  EXPECT_FALSE(lines[1].discarded);
  EXPECT_EQ(lines[2].kind, Kind::sent);
  EXPECT_EQ(lines[3].kind, Kind::sent);
  EXPECT_EQ(lines[4].kind, Kind::version);
  EXPECT_TRUE(lines[4].answer);
  EXPECT_EQ(std::string(lines[4].text.data(), 4), "1013");
  EXPECT_EQ(lines[5].kind, Kind::serial);
  EXPECT_EQ(std::string(lines[5].text.data(), 4), "A1B2");
  EXPECT_EQ(lines[6].kind, Kind::flags);
  EXPECT_TRUE(lines[6].answer);
  EXPECT_EQ(lines[6].value, 0x20);
  EXPECT_EQ(lines[7].kind, Kind::empty);  // CR LF: the LF is dropped
  EXPECT_EQ(lines[8].kind, Kind::empty);
}

// The adapter: one host line in, its answer (as a string) and the frame it puts on the bus.
struct Adapter {
  Device device;
  Parser parser;
  std::vector<CanFrame> bus;
  std::string send(const std::string& bytes) {
    std::string answers;
    for (const Line& l : parse_bytes(parser, bytes)) {
      const Device::Reply r = device.on_line(l);
      answers += text_of(r.answer);
      if (r.deliver) bus.push_back(r.frame);
    }
    return answers;
  }
};

TEST(Slcan, TheAdapterAnswersAsLawicelSays) {
  Adapter a;
  EXPECT_FALSE(a.device.is_open());
  EXPECT_EQ(a.device.bitrate(), 6);
  EXPECT_EQ(a.send("V\r"), "V1010\r");
  EXPECT_EQ(a.send("N\r"), "NLDM0\r");
  EXPECT_EQ(a.send("\r"), "");         // an empty line clears, unanswered
  EXPECT_EQ(a.send("C\r"), "\a");      // not open
  EXPECT_EQ(a.send("F\r"), "\a");      // only while open
  EXPECT_EQ(a.send("t1230\r"), "\a");  // closed: nothing reaches the bus
  EXPECT_TRUE(a.bus.empty());
  EXPECT_EQ(a.device.to_host(CanFrame{}).size, 0) << "a closed channel sends the host nothing";
  EXPECT_EQ(a.send("S4\r"), "\r");
  EXPECT_EQ(a.device.bitrate(), 4);
  EXPECT_EQ(a.send("Z1\r"), "\r");
  EXPECT_EQ(a.send("O\r"), "\r");
  EXPECT_TRUE(a.device.is_open());
  EXPECT_EQ(a.send("O\r"), "\a");  // already open
  EXPECT_EQ(a.send("S6\r"), "\a");
  EXPECT_EQ(a.device.bitrate(), 4);
  EXPECT_EQ(a.send("Z0\r"), "\a");
  EXPECT_EQ(a.send("t12321122\rr7FF8\r"), "z\rz\r");
  ASSERT_EQ(a.bus.size(), 2u);
  EXPECT_EQ(a.bus[0].id, 0x123);
  EXPECT_EQ(a.bus[0].len, 2);
  EXPECT_EQ(a.bus[0].data[1], 0x22);
  EXPECT_TRUE(a.bus[1].remote);
  EXPECT_EQ(a.bus[1].len, 8);
  EXPECT_EQ(a.device.delivered(), 2u);
  EXPECT_EQ(a.send("t1230FFFF\r"), "\a") << "a host's frame carries no timestamp";
  EXPECT_EQ(a.send("t12G0\rT1234567800\rq\r"), "\a\a\a");
  EXPECT_EQ(a.send("V1010\rz\r"), "\a\a") << "answers are no commands";
  EXPECT_EQ(a.bus.size(), 2u);
  CanFrame hb;
  hb.id = 0x021;
  hb.len = 1;
  hb.data[0] = 2;
  EXPECT_EQ(text_of(a.device.to_host(hb, 61'000)),
            "t021102"
            "03E8\r");  // timestamps on: 1000 ms
  EXPECT_EQ(a.send("F\r"), "F00\r");
  a.device.raise_flags(kFlagErrorPassive);
  a.device.raise_flags(kFlagDataOverrun);
  EXPECT_EQ(a.send("F\r"), "F28\r");
  EXPECT_EQ(a.send("F\r"), "F00\r") << "reading the flags clears them";
  EXPECT_EQ(a.send("C\r"), "\r");
  EXPECT_FALSE(a.device.is_open());
  EXPECT_EQ(a.send("t1230\r"), "\a");
  EXPECT_EQ(a.bus.size(), 2u);
  EXPECT_EQ(a.send("Z0\rO\r"), "\r\r");
  EXPECT_EQ(text_of(a.device.to_host(hb, 61'000)), "t021102\r");
  EXPECT_EQ(Device::refuse().answer.size, 1);
  EXPECT_EQ(Device::refuse().answer.chars[0], kBell);
}

TEST(Slcan, TheHostsOpeningSequenceAsLinuxSendsIt) {
  // slcand and the kernel's driver: "C\rS6\r" then "O\r", whatever state the adapter was in.
  Adapter a;
  EXPECT_EQ(a.send("C\rS6\rO\r"), "\a\r\r");
  EXPECT_EQ(a.send("C\rS6\rO\r"), "\r\r\r");
  EXPECT_TRUE(a.device.is_open());
  // The answers as a host parses them.
  const auto answers = parse_bytes("\a\r\rz\r");
  ASSERT_EQ(answers.size(), 4u);
  EXPECT_EQ(answers[0].kind, Kind::bell);
  EXPECT_EQ(answers[1].kind, Kind::empty);
  EXPECT_EQ(answers[3].kind, Kind::sent);
}

TEST(Slcan, BitrateCodes) {
  EXPECT_EQ(bitrate_code(500), 6);
  EXPECT_EQ(bitrate_code(10), 0);
  EXPECT_EQ(bitrate_code(1000), 8);
  EXPECT_EQ(bitrate_code(800), 7);
  EXPECT_EQ(bitrate_code(750), -1);
  EXPECT_EQ(bitrate_code(0), -1);
}

// Constant evaluation: the header is usable in constexpr (no hidden runtime state).
constexpr bool parses_at_compile_time() {
  Parser p;
  Line l;
  const char text[] = "t1232ABCD\r";
  bool done = false;
  for (char c : text)
    if (c != '\0') done = p.feed(c, l);
  return done && l.kind == Kind::frame && l.frame.id == 0x123 && l.frame.data[1] == 0xCD;
}
static_assert(parses_at_compile_time());

}  // namespace

#endif
