// SLCAN, Lawicel's ASCII serial-line CAN protocol, for an 11-bit CAN 2.0 bus: the frame lines'
// encoder, an incremental parser fed one byte at a time, and the adapter side as a small state
// machine (what a board runs on a USART, and the host tests' fake adapter). Header-only,
// integer-only, no heap, no exceptions: the same code on the MCU and on the host.
//
// The subset (Lawicel CANUSB's commands, as Linux's slcan driver and slcand and CANable's slcan
// firmware use them). Every line ends with CR ('\r'); an LF right after a CR is ignored.
//   tIIIL[DD..][TTTT]  a data frame: 3 hex digits of id (<= 0x7FF), the length 0..8, 2 hex
//                      digits per byte, and with timestamps on, 4 hex digits of milliseconds
//                      (0..59999, wrapping). Hex is read in either case and written upper case.
//   rIIIL[TTTT]        a remote frame: the length is the one asked for, no data bytes.
//   O, C               open, close the channel
//   S0..S8             bit rate 10, 20, 50, 100, 125, 250, 500, 800, 1000 kbit/s (channel closed)
//   V, N               version (answer Vhhss), serial number (answer Nxxxx)
//   F                  status flags (answer Fxx, hex; channel open); reading clears them
//   Z0, Z1             timestamps off/on on the frames the adapter sends (channel closed)
// Answers (Lawicel): CR for OK, BEL ('\a') for an error, "z" CR after a transmitted frame
// (CANable's firmware answers a bare CR there; a host must take both). Not supported, parsed as
// errors: 29-bit frames (T, R; hal::CanFrame is 11-bit), sxxyy (bit timing registers), L
// (listen only), M/m (acceptance filters), the Linux driver's e/s error and state lines, and
// lower-case commands other than t, r, z.
//
// Errors. A malformed line (bad hex, a length digit over 8, an id over 0x7FF, a line shorter or
// longer than its length says, more than kMaxLine characters before the CR, an unknown command)
// is returned as Kind::invalid with its Error; the parser never keeps state past a CR or BEL, so
// the next line parses whatever came before.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "ldm/hal/can.hpp"

namespace ldm::slcan {

using hal::CanFrame;

inline constexpr char kCr = '\r';
inline constexpr char kBell = '\a';

// S0..S8 in kbit/s (Lawicel's table and Linux's; CANable's firmware plays S7 as 750 kbit/s).
inline constexpr std::array<std::uint16_t, 9> kBitratesKbit{10, 20, 50, 100, 125, 250, 500, 800, 1000};
// The code of a bit rate in kbit/s, or -1 when SLCAN has none for it.
constexpr int bitrate_code(unsigned kbit) {
  for (std::size_t i = 0; i < kBitratesKbit.size(); ++i)
    if (kBitratesKbit[i] == kbit) return static_cast<int>(i);
  return -1;
}

// The longest line the parser takes, without its CR: an extended data frame with a timestamp,
// "T1111222281122334455667788EA5F" (what Linux's driver allows for).
inline constexpr std::size_t kMaxLine = 30;
// Timestamps count milliseconds modulo this (Lawicel).
inline constexpr std::uint16_t kTimestampWrap = 60'000;

// A line to write: up to a data frame with 8 bytes, a timestamp and the CR (26 characters).
struct Text {
  static constexpr std::size_t kCapacity = 1 + 3 + 1 + 16 + 4 + 1;
  std::array<char, kCapacity> chars{};
  std::uint8_t size = 0;
  constexpr const char* data() const { return chars.data(); }
  constexpr void push(char c) {
    if (size < kCapacity) chars[size++] = c;
  }
};

namespace detail {
inline constexpr char kHexDigits[] = "0123456789ABCDEF";
constexpr int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}
// The value of n hex digits at s, or -1 when one is not a hex digit.
constexpr std::int32_t hex_field(const char* s, std::size_t n) {
  std::int32_t v = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const int d = hex_value(s[i]);
    if (d < 0) return -1;
    v = v << 4 | d;
  }
  return v;
}
constexpr void put_hex(Text& t, std::uint32_t v, unsigned digits) {
  for (unsigned i = digits; i-- > 0;) t.push(kHexDigits[(v >> (4 * i)) & 0xF]);
}
}  // namespace detail

// The line of a frame, CR included (with a timestamp when `timestamp`: `ms` modulo 60,000).
// Empty (size 0) when the frame is not a valid 11-bit frame (id over 0x7FF, length over 8).
constexpr Text encode(const CanFrame& f, bool timestamp = false, std::uint16_t ms = 0) {
  Text t;
  if (f.id > CanFrame::kMaxId || f.len > 8) return t;
  t.push(f.remote ? 'r' : 't');
  detail::put_hex(t, f.id, 3);
  t.push(static_cast<char>('0' + f.len));
  if (!f.remote)
    for (unsigned i = 0; i < f.len; ++i) detail::put_hex(t, f.data[i], 2);
  if (timestamp) detail::put_hex(t, ms % kTimestampWrap, 4);
  t.push(kCr);
  return t;
}

enum class Kind : std::uint8_t {
  frame,       // t, r: `frame`, and `timestamp_ms` when `has_timestamp`
  empty,       // a bare CR: an adapter's OK answer (from a host: an empty line)
  bell,        // BEL: an adapter's error answer
  sent,        // z, Z: an adapter's answer to a transmitted frame
  open,        // O
  close,       // C
  bitrate,     // S0..S8: `value` is the code
  version,     // V (a command), or Vhhss (an answer: `answer`, `text`)
  serial,      // N, or Nxxxx (an answer: `answer`, `text`)
  flags,       // F, or Fxx (an answer: `answer`, `value` the flags)
  timestamps,  // Z0, Z1: `value`
  invalid,     // malformed or not supported: `error` says why
};

enum class Error : std::uint8_t {
  none,
  bad_hex,          // not a hex digit where the id, the data or the timestamp has one
  bad_length,       // the length digit is not 0..8
  id_out_of_range,  // an 11-bit frame's id over 0x7FF
  wrong_size,       // more or fewer characters than the command (or the frame's length) has
  too_long,         // more than kMaxLine characters before the CR
  unknown_command,  // a first character this subset has no command for
  bad_argument,     // S9, Z2 and the like
  extended_frame,   // T, R: 29-bit identifiers are not supported
};

constexpr const char* to_string(Error e) {
  switch (e) {
    case Error::none: return "none";
    case Error::bad_hex: return "not a hex digit";
    case Error::bad_length: return "length digit not 0..8";
    case Error::id_out_of_range: return "identifier over 0x7FF";
    case Error::wrong_size: return "wrong number of characters for the command";
    case Error::too_long: return "line too long";
    case Error::unknown_command: return "unknown command";
    case Error::bad_argument: return "bad argument";
    case Error::extended_frame: return "29-bit frame (not supported)";
  }
  return "unknown";
}

struct Line {
  Kind kind = Kind::empty;
  Error error = Error::none;
  CanFrame frame{};
  bool has_timestamp = false;
  std::uint16_t timestamp_ms = 0;
  bool answer = false;         // V, N, F with their value: an adapter's answer, not a command
  std::uint8_t value = 0;      // S's code, Z's 0 or 1, F's flags
  std::array<char, 4> text{};  // Vhhss, Nxxxx: the four characters
  bool discarded = false;      // bell: the characters of an unfinished line before it were dropped
};

namespace detail {
constexpr Line invalid(Error e) {
  Line l;
  l.kind = Kind::invalid;
  l.error = e;
  return l;
}
constexpr Line frame_line(const char* s, std::size_t n) {
  if (n < 5) return invalid(Error::wrong_size);
  const std::int32_t id = hex_field(s + 1, 3);
  if (id < 0) return invalid(Error::bad_hex);
  if (id > CanFrame::kMaxId) return invalid(Error::id_out_of_range);
  if (s[4] < '0' || s[4] > '8') return invalid(Error::bad_length);
  Line l;
  l.kind = Kind::frame;
  l.frame.id = static_cast<std::uint16_t>(id);
  l.frame.remote = s[0] == 'r';
  l.frame.len = static_cast<std::uint8_t>(s[4] - '0');
  const std::size_t data_chars = l.frame.remote ? 0 : 2u * l.frame.len;
  if (n < 5 + data_chars) return invalid(Error::wrong_size);
  for (std::size_t i = 0; i < data_chars / 2; ++i) {
    const std::int32_t b = hex_field(s + 5 + 2 * i, 2);
    if (b < 0) return invalid(Error::bad_hex);
    l.frame.data[i] = static_cast<std::uint8_t>(b);
  }
  const std::size_t rest = n - 5 - data_chars;
  if (rest == 4) {
    const std::int32_t ms = hex_field(s + 5 + data_chars, 4);
    if (ms < 0) return invalid(Error::bad_hex);
    l.has_timestamp = true;
    l.timestamp_ms = static_cast<std::uint16_t>(ms);
  } else if (rest != 0) {
    return invalid(Error::wrong_size);
  }
  return l;
}
// A command of one letter, or of one letter and the four characters of its answer.
constexpr Line text_line(Kind k, const char* s, std::size_t n) {
  Line l;
  l.kind = k;
  if (n == 1) return l;
  if (n != 5) return invalid(Error::wrong_size);
  for (std::size_t i = 0; i < 4; ++i) {
    if (s[1 + i] < '!' || s[1 + i] > '~') return invalid(Error::bad_argument);
    l.text[i] = s[1 + i];
  }
  l.answer = true;
  return l;
}
constexpr Line bare(Kind k, std::size_t n) {
  if (n != 1) return invalid(Error::wrong_size);
  Line l;
  l.kind = k;
  return l;
}
}  // namespace detail

// One line, without its CR.
constexpr Line parse_line(const char* s, std::size_t n) {
  using detail::invalid;
  if (n == 0) return Line{};
  switch (s[0]) {
    case 't':
    case 'r': return detail::frame_line(s, n);
    case 'T':
    case 'R': return invalid(Error::extended_frame);
    case 'z': return detail::bare(Kind::sent, n);
    case 'O': return detail::bare(Kind::open, n);
    case 'C': return detail::bare(Kind::close, n);
    case 'Z': {
      if (n == 1) return detail::bare(Kind::sent, n);
      if (n != 2) return invalid(Error::wrong_size);
      if (s[1] != '0' && s[1] != '1') return invalid(Error::bad_argument);
      Line l;
      l.kind = Kind::timestamps;
      l.value = static_cast<std::uint8_t>(s[1] - '0');
      return l;
    }
    case 'S': {
      if (n != 2) return invalid(Error::wrong_size);
      if (s[1] < '0' || s[1] > '8') return invalid(Error::bad_argument);
      Line l;
      l.kind = Kind::bitrate;
      l.value = static_cast<std::uint8_t>(s[1] - '0');
      return l;
    }
    case 'V': return detail::text_line(Kind::version, s, n);
    case 'N': return detail::text_line(Kind::serial, s, n);
    case 'F': {
      Line l;
      l.kind = Kind::flags;
      if (n == 1) return l;
      if (n != 3) return invalid(Error::wrong_size);
      const std::int32_t v = detail::hex_field(s + 1, 2);
      if (v < 0) return invalid(Error::bad_hex);
      l.answer = true;
      l.value = static_cast<std::uint8_t>(v);
      return l;
    }
    default: return invalid(Error::unknown_command);
  }
}

// Fed one byte at a time (an interrupt's received byte, or a buffer's); a CR or a BEL ends a
// line. At most kMaxLine characters are kept: a longer line is reported as too_long at its CR.
class Parser {
 public:
  // True when `c` ended a line, which is then in `out`.
  constexpr bool feed(char c, Line& out) {
    if (c == kCr) {
      out = overflow_ ? detail::invalid(Error::too_long) : parse_line(buf_.data(), n_);
      reset();
      return true;
    }
    if (c == kBell) {
      out = Line{};
      out.kind = Kind::bell;
      out.discarded = n_ != 0 || overflow_;
      reset();
      return true;
    }
    if (c == '\n' && n_ == 0 && !overflow_) return false;  // the LF of a CR LF
    if (n_ < kMaxLine) {
      buf_[n_++] = c;
    } else {
      overflow_ = true;
    }
    return false;
  }
  // Every line in bytes[0..n), each handed to on_line(const Line&); returns how many.
  template <class F>
  constexpr std::size_t feed(const char* bytes, std::size_t n, F&& on_line) {
    std::size_t lines = 0;
    Line l;
    for (std::size_t i = 0; i < n; ++i) {
      if (feed(bytes[i], l)) {
        on_line(static_cast<const Line&>(l));
        ++lines;
      }
    }
    return lines;
  }
  // Characters of an unfinished line.
  constexpr std::size_t pending() const { return n_; }
  constexpr void reset() {
    n_ = 0;
    overflow_ = false;
  }

 private:
  std::array<char, kMaxLine> buf_{};
  std::uint8_t n_ = 0;
  bool overflow_ = false;
};

// Lawicel's status flags (the F answer).
inline constexpr std::uint8_t kFlagRxFull = 0x01;
inline constexpr std::uint8_t kFlagTxFull = 0x02;
inline constexpr std::uint8_t kFlagErrorWarning = 0x04;
inline constexpr std::uint8_t kFlagDataOverrun = 0x08;
inline constexpr std::uint8_t kFlagErrorPassive = 0x20;
inline constexpr std::uint8_t kFlagArbitrationLost = 0x40;
inline constexpr std::uint8_t kFlagBusError = 0x80;

// What the adapter says about itself.
struct DeviceInfo {
  std::array<char, 4> version{'1', '0', '1', '0'};  // V: hardware and software, two digits each
  std::array<char, 4> serial{'L', 'D', 'M', '0'};   // N
  std::uint8_t bitrate = 6;                         // the code before any S (500 kbit/s)
};

// The adapter's side (Lawicel's rules): a channel closed at start; S and Z only while it is
// closed, O only then, C, F and transmitting only while it is open; V and N always. Every
// command is answered (CR, BEL, z CR, or the V, N, F answer) except an empty line, which a host
// sends to end whatever was left in the adapter's buffer and which is ignored. Frames reach the
// bus only while the channel is open, and so do the bus's frames the host.
class Device {
 public:
  struct Reply {
    Text answer;           // to write back to the host (may be empty)
    bool deliver = false;  // a frame for the bus: `frame`
    CanFrame frame{};
  };

  constexpr explicit Device(const DeviceInfo& info = {}) : info_{info}, bitrate_{info.bitrate} {}

  // One line from the host. The caller puts `frame` on the bus when `deliver`; if it cannot (its
  // queue is full), it answers BEL instead of the z CR (refuse()).
  constexpr Reply on_line(const Line& line) {
    Reply r;
    switch (line.kind) {
      case Kind::empty: return r;
      case Kind::open:
        if (open_) return bell();
        open_ = true;
        return ok();
      case Kind::close:
        if (!open_) return bell();
        open_ = false;
        return ok();
      case Kind::bitrate:
        if (open_) return bell();
        bitrate_ = line.value;
        return ok();
      case Kind::timestamps:
        if (open_) return bell();
        timestamps_ = line.value != 0;
        return ok();
      case Kind::version: return line.answer ? bell() : text_answer('V', info_.version);
      case Kind::serial: return line.answer ? bell() : text_answer('N', info_.serial);
      case Kind::flags: {
        if (line.answer || !open_) return bell();
        r.answer.push('F');
        detail::put_hex(r.answer, flags_, 2);
        r.answer.push(kCr);
        flags_ = 0;
        return r;
      }
      case Kind::frame:
        if (!open_ || line.has_timestamp) return bell();  // a host's frame carries no timestamp
        r.answer.push('z');
        r.answer.push(kCr);
        r.deliver = true;
        r.frame = line.frame;
        ++delivered_;
        return r;
      case Kind::bell:
      case Kind::sent:
      case Kind::invalid: return bell();
    }
    return bell();
  }
  // The answer to a frame the caller could not put on the bus.
  static constexpr Reply refuse() { return bell(); }

  // The line of a frame from the bus for the host (stamped `now_ms` when timestamps are on);
  // empty while the channel is closed.
  constexpr Text to_host(const CanFrame& f, std::uint32_t now_ms = 0) const {
    if (!open_) return Text{};
    return encode(f, timestamps_, static_cast<std::uint16_t>(now_ms % kTimestampWrap));
  }

  // Conditions for the F answer (kFlag*), kept until it is read.
  constexpr void raise_flags(std::uint8_t f) { flags_ = static_cast<std::uint8_t>(flags_ | f); }

  constexpr bool is_open() const { return open_; }
  constexpr std::uint8_t bitrate() const { return bitrate_; }
  constexpr bool timestamps() const { return timestamps_; }
  constexpr std::uint32_t delivered() const { return delivered_; }

 private:
  static constexpr Reply ok() {
    Reply r;
    r.answer.push(kCr);
    return r;
  }
  static constexpr Reply bell() {
    Reply r;
    r.answer.push(kBell);
    return r;
  }
  static constexpr Reply text_answer(char c, const std::array<char, 4>& text) {
    Reply r;
    r.answer.push(c);
    for (char t : text) r.answer.push(t);
    r.answer.push(kCr);
    return r;
  }

  DeviceInfo info_;
  std::uint8_t bitrate_;
  std::uint8_t flags_ = 0;
  bool open_ = false;
  bool timestamps_ = false;
  std::uint32_t delivered_ = 0;
};

}  // namespace ldm::slcan
