// A small, independent reader of DBC files (Vector CANdb++ text format) for tests: the messages
// (BO_), their signals (SG_), value tables (VAL_), comments (CM_) and attribute values (BA_),
// and the bit extraction of a signal from a frame's data written from the format's definition,
// sharing nothing with the firmware's codec. Also reads candump / cansend frame text, so a test
// can decode a bus log with a DBC.
//
// Scope: Intel byte order (@1) signals only (value() throws for Motorola, @0); multiplexer
// indicators are read and kept, not interpreted. Everything else the format allows (BA_DEF_,
// VAL_TABLE_, SIG_VALTYPE_, ...) is skipped to its ';'. Errors throw dbc::ParseError with the line.
//
// Header-only, host C++20, the standard library alone.
#pragma once

#include <cctype>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace ldm::test::dbc {

struct ParseError : std::runtime_error {
  ParseError(int at, const std::string& what)
      : std::runtime_error("dbc line " + std::to_string(at) + ": " + what), line{at} {}
  int line;
};

struct Signal {
  std::string name;
  std::string multiplex;  // "", "M" or "m<n>" (kept, not interpreted)
  unsigned start = 0;     // Intel: the least significant bit's position (bit 0: byte 0's LSB)
  unsigned bits = 0;
  bool little_endian = true;  // @1; @0 is Motorola
  bool is_signed = false;     // '-'
  double factor = 1.0;
  double offset = 0.0;
  double min = 0.0;
  double max = 0.0;
  std::string unit;
  std::vector<std::string> receivers;
  std::map<std::int64_t, std::string> values;  // VAL_
  std::string comment;                         // CM_ SG_
};

struct Message {
  std::uint32_t raw_id = 0;  // as written: bit 31 set for an extended id
  std::string name;
  unsigned len = 0;
  std::string sender;
  std::vector<Signal> signals;
  std::string comment;                            // CM_ BO_
  std::map<std::string, std::string> attributes;  // BA_ "name" BO_ id value (value as written)
  std::uint32_t id() const { return raw_id & 0x1FFFFFFFu; }
  bool extended() const { return (raw_id & 0x80000000u) != 0; }
  const Signal* signal(std::string_view n) const {
    for (const Signal& s : signals)
      if (s.name == n) return &s;
    return nullptr;
  }
};

struct Database {
  std::string version;
  std::vector<std::string> nodes;
  std::vector<Message> messages;
  std::string comment;                            // CM_ "..." (the network's)
  std::map<std::string, std::string> attributes;  // BA_ "name" value (network; strings unquoted)

  const Message* by_id(std::uint32_t id, bool extended = false) const {
    for (const Message& m : messages)
      if (m.id() == id && m.extended() == extended) return &m;
    return nullptr;
  }
  const Message* by_name(std::string_view n) const {
    for (const Message& m : messages)
      if (m.name == n) return &m;
    return nullptr;
  }
};

namespace detail {

class Cursor {
 public:
  Cursor(std::string_view text, int line) : t_{text}, line_{line} {}

  int line() const { return line_; }
  bool at_end() {
    skip_space();
    return p_ >= t_.size();
  }
  [[noreturn]] void fail(const std::string& what) const { throw ParseError(line_, what); }

  void skip_space() {
    while (p_ < t_.size() && std::isspace(static_cast<unsigned char>(t_[p_]))) {
      if (t_[p_] == '\n') ++line_;
      ++p_;
    }
  }
  bool peek(char c) {
    skip_space();
    return p_ < t_.size() && t_[p_] == c;
  }
  bool accept(char c) {
    if (!peek(c)) return false;
    ++p_;
    return true;
  }
  void expect(char c) {
    if (!accept(c)) fail(std::string("expected '") + c + "'");
  }
  // An identifier: [A-Za-z_][A-Za-z0-9_]*.
  std::string word() {
    skip_space();
    const std::size_t b = p_;
    if (p_ < t_.size() && (std::isalpha(static_cast<unsigned char>(t_[p_])) || t_[p_] == '_')) {
      ++p_;
      while (p_ < t_.size() && (std::isalnum(static_cast<unsigned char>(t_[p_])) || t_[p_] == '_')) ++p_;
    }
    if (p_ == b) fail("expected a name");
    return std::string(t_.substr(b, p_ - b));
  }
  bool peek_word() {
    skip_space();
    return p_ < t_.size() && (std::isalpha(static_cast<unsigned char>(t_[p_])) || t_[p_] == '_');
  }
  bool peek_number() {
    skip_space();
    return p_ < t_.size() &&
           (std::isdigit(static_cast<unsigned char>(t_[p_])) || t_[p_] == '-' || t_[p_] == '+');
  }
  // A decimal integer, optionally signed.
  std::int64_t integer() {
    skip_space();
    const std::size_t b = p_;
    if (p_ < t_.size() && (t_[p_] == '-' || t_[p_] == '+')) ++p_;
    while (p_ < t_.size() && std::isdigit(static_cast<unsigned char>(t_[p_]))) ++p_;
    const std::string s(t_.substr(b, p_ - b));
    if (s.empty() || s == "-" || s == "+") fail("expected an integer");
    char* end = nullptr;
    const long long v = std::strtoll(s.c_str(), &end, 10);
    if (*end != '\0') fail("bad integer " + s);
    return v;
  }
  std::uint64_t unsigned_integer() {
    skip_space();
    const std::size_t b = p_;
    while (p_ < t_.size() && std::isdigit(static_cast<unsigned char>(t_[p_]))) ++p_;
    const std::string s(t_.substr(b, p_ - b));
    if (s.empty()) fail("expected an unsigned integer");
    return std::strtoull(s.c_str(), nullptr, 10);
  }
  // A real number: sign, digits, '.', exponent.
  double number() {
    skip_space();
    const std::size_t b = p_;
    while (p_ < t_.size() && (std::isdigit(static_cast<unsigned char>(t_[p_])) || t_[p_] == '-' ||
                              t_[p_] == '+' || t_[p_] == '.' || t_[p_] == 'e' || t_[p_] == 'E'))
      ++p_;
    const std::string s(t_.substr(b, p_ - b));
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || *end != '\0') fail("expected a number, found '" + s + "'");
    return v;
  }
  // A "quoted" string (\" and \\ escapes accepted); may span lines.
  std::string string() {
    skip_space();
    if (p_ >= t_.size() || t_[p_] != '"') fail("expected a quoted string");
    ++p_;
    std::string out;
    while (p_ < t_.size() && t_[p_] != '"') {
      if (t_[p_] == '\\' && p_ + 1 < t_.size()) ++p_;
      if (t_[p_] == '\n') ++line_;
      out.push_back(t_[p_++]);
    }
    if (p_ >= t_.size()) fail("unterminated string");
    ++p_;
    return out;
  }
  // Everything up to and including the next ';' outside a string.
  void skip_statement() {
    while (p_ < t_.size() && t_[p_] != ';') {
      if (t_[p_] == '"') {
        (void)string();
        continue;
      }
      if (t_[p_] == '\n') ++line_;
      ++p_;
    }
    if (p_ >= t_.size()) fail("missing ';'");
    ++p_;
  }
  // The rest of the current line (for the newline-terminated BO_ / SG_ / BU_ statements).
  Cursor line_rest() {
    std::size_t e = t_.find('\n', p_);
    if (e == std::string_view::npos) e = t_.size();
    Cursor c(t_.substr(p_, e - p_), line_);
    p_ = e;
    return c;
  }
  // A raw token up to white space or ';' (an attribute value).
  std::string token() {
    skip_space();
    if (peek('"')) return string();
    const std::size_t b = p_;
    while (p_ < t_.size() && !std::isspace(static_cast<unsigned char>(t_[p_])) && t_[p_] != ';') ++p_;
    if (p_ == b) fail("expected a value");
    return std::string(t_.substr(b, p_ - b));
  }

 private:
  std::string_view t_;
  std::size_t p_ = 0;
  int line_ = 1;
};

inline Signal parse_signal(Cursor& c) {
  Signal s;
  s.name = c.word();
  if (!c.peek(':')) s.multiplex = c.word();
  c.expect(':');
  s.start = static_cast<unsigned>(c.unsigned_integer());
  c.expect('|');
  s.bits = static_cast<unsigned>(c.unsigned_integer());
  c.expect('@');
  const std::uint64_t order = c.unsigned_integer();
  if (order > 1) c.fail("byte order must be 0 or 1");
  s.little_endian = order == 1;
  if (c.accept('-')) {
    s.is_signed = true;
  } else if (!c.accept('+')) {
    c.fail("expected '+' or '-' after the byte order");
  }
  c.expect('(');
  s.factor = c.number();
  c.expect(',');
  s.offset = c.number();
  c.expect(')');
  c.expect('[');
  s.min = c.number();
  c.expect('|');
  s.max = c.number();
  c.expect(']');
  s.unit = c.string();
  s.receivers.push_back(c.word());
  while (c.accept(',')) s.receivers.push_back(c.word());
  if (!c.at_end()) c.fail("unexpected text after the signal's receivers");
  if (s.bits == 0 || s.bits > 64) c.fail("signal size must be 1..64");
  return s;
}

}  // namespace detail

// Parses a DBC file's text.
inline Database parse(std::string_view text) {
  Database db;
  detail::Cursor c(text, 1);
  Message* current = nullptr;
  auto find_message = [&](std::uint32_t raw_id) -> Message* {
    for (Message& m : db.messages)
      if (m.raw_id == raw_id) return &m;
    c.fail("no message with id " + std::to_string(raw_id));
  };
  auto find_signal = [&](Message& m, const std::string& name) -> Signal* {
    for (Signal& s : m.signals)
      if (s.name == name) return &s;
    c.fail("message " + m.name + " has no signal " + name);
  };
  while (!c.at_end()) {
    const std::string kw = c.word();
    if (kw == "VERSION") {
      db.version = c.string();
    } else if (kw == "NS_") {
      c.expect(':');
      // The list of new symbols: names on their own lines, up to the next statement.
      while (true) {
        detail::Cursor probe = c;
        if (probe.at_end()) break;
        const std::string w = probe.word();
        if (w == "BS_" || w == "BU_" || w == "BO_") break;  // BS_ (mandatory) follows the list
        (void)c.word();
      }
    } else if (kw == "BS_") {
      c.expect(':');
      detail::Cursor rest = c.line_rest();  // [baudrate : BTR1 , BTR2] ; ignored
      (void)rest;
    } else if (kw == "BU_") {
      c.expect(':');
      detail::Cursor rest = c.line_rest();
      while (!rest.at_end()) db.nodes.push_back(rest.word());
    } else if (kw == "BO_") {
      detail::Cursor rest = c.line_rest();
      Message m;
      m.raw_id = static_cast<std::uint32_t>(rest.unsigned_integer());
      m.name = rest.word();
      rest.expect(':');
      m.len = static_cast<unsigned>(rest.unsigned_integer());
      m.sender = rest.word();
      if (!rest.at_end()) rest.fail("unexpected text after the message's sender");
      db.messages.push_back(std::move(m));
      current = &db.messages.back();
    } else if (kw == "SG_") {
      if (current == nullptr) c.fail("SG_ before any BO_");
      detail::Cursor rest = c.line_rest();
      current->signals.push_back(detail::parse_signal(rest));
    } else if (kw == "CM_") {
      current = nullptr;
      if (c.peek('"')) {
        db.comment = c.string();
      } else {
        const std::string what = c.word();
        // (Each token read into a local first: an assignment evaluates its right side first.)
        if (what == "BO_") {
          Message* m = find_message(static_cast<std::uint32_t>(c.unsigned_integer()));
          m->comment = c.string();
        } else if (what == "SG_") {
          Message* m = find_message(static_cast<std::uint32_t>(c.unsigned_integer()));
          Signal* s = find_signal(*m, c.word());
          s->comment = c.string();
        } else if (what == "BU_" || what == "EV_") {
          (void)c.word();
          (void)c.string();
        } else {
          c.fail("unknown comment object " + what);
        }
      }
      c.expect(';');
    } else if (kw == "BA_") {
      current = nullptr;
      const std::string name = c.string();
      if (c.peek_word()) {
        const std::string what = c.word();
        if (what == "BO_") {
          Message* m = find_message(static_cast<std::uint32_t>(c.unsigned_integer()));
          const std::string value = c.token();
          m->attributes[name] = value;
        } else {
          c.skip_statement();  // node, signal, environment variable attributes: not kept
          continue;
        }
      } else {
        const std::string value = c.token();
        db.attributes[name] = value;
      }
      c.expect(';');
    } else if (kw == "VAL_") {
      current = nullptr;
      if (!c.peek_number()) {  // an environment variable's table
        c.skip_statement();
        continue;
      }
      Message* m = find_message(static_cast<std::uint32_t>(c.unsigned_integer()));
      Signal* s = find_signal(*m, c.word());
      while (!c.peek(';')) {
        const std::int64_t v = c.integer();
        const std::string value_name = c.string();
        s->values[v] = value_name;
      }
      c.expect(';');
    } else if (kw == "BA_DEF_" || kw == "BA_DEF_DEF_" || kw == "VAL_TABLE_" || kw == "SIG_VALTYPE_" ||
               kw == "BO_TX_BU_" || kw == "SIG_GROUP_" || kw == "EV_" || kw == "BA_DEF_REL_" ||
               kw == "BA_REL_" || kw == "BA_DEF_DEF_REL_" || kw == "SG_MUL_VAL_" || kw == "SGTYPE_" ||
               kw == "CAT_DEF_" || kw == "CAT_" || kw == "FILTER" || kw == "ENVVAR_DATA_" ||
               kw == "SIGTYPE_VALTYPE_" || kw == "BA_DEF_SGTYPE_" || kw == "BA_SGTYPE_" ||
               kw == "SIG_TYPE_REF_") {
      current = nullptr;
      c.skip_statement();
    } else {
      c.fail("unknown keyword " + kw);
    }
  }
  return db;
}

// A signal's raw (integer) value in a frame's data, by the DBC's definition: for Intel byte
// order (@1) the signal's bit k is bit (start + k) of the data, bit i being bit i % 8 of byte
// i / 8; two's complement when signed ('-'). Bits past the data's length read as 0 (callers
// check the length first). Throws std::invalid_argument for Motorola signals or 64 unsigned bits.
inline std::int64_t raw_value(const Signal& s, std::span<const std::uint8_t> data) {
  if (!s.little_endian)
    throw std::invalid_argument("dbc: Motorola (@0) signals are not supported: " + s.name);
  if (s.bits >= 64 && !s.is_signed) throw std::invalid_argument("dbc: a 64-bit unsigned signal: " + s.name);
  std::uint64_t raw = 0;
  for (unsigned k = 0; k < s.bits; ++k) {
    const unsigned bit = s.start + k;
    const unsigned byte = bit / 8;
    const std::uint64_t b = byte < data.size() ? (data[byte] >> (bit % 8)) & 1u : 0u;
    raw |= b << k;
  }
  if (s.is_signed && s.bits < 64 && ((raw >> (s.bits - 1)) & 1u) != 0) raw |= ~std::uint64_t{0} << s.bits;
  return static_cast<std::int64_t>(raw);
}
// The physical value: raw * factor + offset.
inline double physical_value(const Signal& s, std::span<const std::uint8_t> data) {
  return static_cast<double>(raw_value(s, data)) * s.factor + s.offset;
}
// Puts a raw value into a frame's data (the inverse of raw_value; its low `bits` bits).
inline void put_raw_value(const Signal& s, std::int64_t value, std::span<std::uint8_t> data) {
  if (!s.little_endian)
    throw std::invalid_argument("dbc: Motorola (@0) signals are not supported: " + s.name);
  const auto raw = static_cast<std::uint64_t>(value);
  for (unsigned k = 0; k < s.bits; ++k) {
    const unsigned bit = s.start + k;
    if (bit / 8 >= data.size()) throw std::invalid_argument("dbc: signal " + s.name + " past the data");
    const auto mask = static_cast<std::uint8_t>(1u << (bit % 8));
    if (((raw >> k) & 1u) != 0) {
      data[bit / 8] = static_cast<std::uint8_t>(data[bit / 8] | mask);
    } else {
      data[bit / 8] = static_cast<std::uint8_t>(data[bit / 8] & ~mask);
    }
  }
}

// A frame as candump and cansend write it.
struct Frame {
  std::uint32_t id = 0;
  bool extended = false;
  bool remote = false;
  unsigned len = 0;
  std::vector<std::uint8_t> data;
};

namespace detail {
inline int hex_digit(char ch) {
  if (ch >= '0' && ch <= '9') return ch - '0';
  if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
  if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
  return -1;
}
inline std::optional<std::uint32_t> hex_number(std::string_view s) {
  if (s.empty() || s.size() > 8) return std::nullopt;
  std::uint32_t v = 0;
  for (char ch : s) {
    const int d = hex_digit(ch);
    if (d < 0) return std::nullopt;
    v = v << 4 | static_cast<std::uint32_t>(d);
  }
  return v;
}
inline std::vector<std::string_view> split_space(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    const std::size_t b = i;
    while (i < s.size() && !std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    if (i > b) out.push_back(s.substr(b, i - b));
  }
  return out;
}
// "<id>#<hex data>" or "<id>#R[len]": cansend's and candump -L's form (3 hex digits: standard id).
inline std::optional<Frame> compact_frame(std::string_view s) {
  const std::size_t hash = s.find('#');
  if (hash == std::string_view::npos) return std::nullopt;
  Frame f;
  const auto id = hex_number(s.substr(0, hash));
  if (!id) return std::nullopt;
  f.id = *id;
  f.extended = hash > 3;
  std::string_view rest = s.substr(hash + 1);
  if (!rest.empty() && (rest[0] == 'R' || rest[0] == 'r')) {
    f.remote = true;
    if (rest.size() > 1) {
      const int d = hex_digit(rest[1]);
      if (d < 0 || rest.size() > 2) return std::nullopt;
      f.len = static_cast<unsigned>(d);
    }
    return f;
  }
  std::string hex;
  for (char ch : rest)
    if (ch != '.') hex.push_back(ch);
  if (hex.size() % 2 != 0 || hex.size() > 16) return std::nullopt;
  for (std::size_t i = 0; i < hex.size(); i += 2) {
    const int hi = hex_digit(hex[i]), lo = hex_digit(hex[i + 1]);
    if (hi < 0 || lo < 0) return std::nullopt;
    f.data.push_back(static_cast<std::uint8_t>(hi << 4 | lo));
  }
  f.len = static_cast<unsigned>(f.data.size());
  return f;
}
}  // namespace detail

// One line of candump output: the default form ("  can0  024   [5]  88 13 00 00 00",
// "  can0  02D   [0]  remote request"), the log form ("(1700000000.000000) can0 024#8813000000")
// or a bare cansend frame ("024#8813000000", "02D#R"). Nothing for any other line.
inline std::optional<Frame> parse_candump_line(std::string_view line) {
  const auto words = detail::split_space(line);
  for (std::string_view w : words)
    if (w.find('#') != std::string_view::npos) return detail::compact_frame(w);
  // Default form: interface, id, [len], bytes or "remote request".
  for (std::size_t i = 0; i + 1 < words.size(); ++i) {
    const std::string_view l = words[i + 1];
    if (l.size() < 3 || l.front() != '[' || l.back() != ']') continue;
    const auto id = detail::hex_number(words[i]);
    if (!id) return std::nullopt;
    Frame f;
    f.id = *id;
    f.extended = words[i].size() > 3;
    const int len = detail::hex_digit(l[1]);
    if (len < 0 || l.size() != 3) return std::nullopt;
    f.len = static_cast<unsigned>(len);
    if (i + 2 < words.size() && words[i + 2] == "remote") {
      f.remote = true;
      return f;
    }
    for (std::size_t k = i + 2; k < words.size() && f.data.size() < f.len; ++k) {
      const auto b = detail::hex_number(words[k]);
      if (!b || words[k].size() != 2) return std::nullopt;
      f.data.push_back(static_cast<std::uint8_t>(*b));
    }
    if (f.data.size() != f.len) return std::nullopt;
    return f;
  }
  return std::nullopt;
}

// The raw values of a frame's signals by the database: nothing when no message has its id or
// the length differs from the message's.
inline std::optional<std::map<std::string, std::int64_t>> decode(const Database& db, const Frame& f) {
  const Message* m = db.by_id(f.id, f.extended);
  if (m == nullptr || f.remote || f.len != m->len || f.data.size() != f.len) return std::nullopt;
  std::map<std::string, std::int64_t> out;
  for (const Signal& s : m->signals) out[s.name] = raw_value(s, f.data);
  return out;
}

}  // namespace ldm::test::dbc
