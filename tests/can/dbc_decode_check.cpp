// Decodes a candump -L log with the DBC, as a third-party tool would: docs/can/ldm.dbc read by the
// independent reader (tests/common/dbc_reader.hpp, nothing of the firmware's codec), every frame of
// the log looked up by its identifier and decoded signal by signal.
//
// Usage: ldm-dbc-decode-check DBC LOG
//   DBC: docs/can/ldm.dbc (it describes node 1; node n's identifiers are node 1's + (n - 1) << 5,
//   the broadcast's (node 0) node 1's - 32, as docs/can/protocol.md says: id = node << 5 | command).
//   LOG: candump -L lines, "(SECONDS) IF ID#DATA" or "(SECONDS) IF ID#R".
//   Prints one line per frame: "decoded T_S IF node N MESSAGE sig=value ..." for a data frame,
//   "decoded T_S IF node N MESSAGE remote" for a remote frame (whose length the protocol does not
//   check), and "FAIL line L: ..." for a frame that breaks the DBC: an id that no message has (after
//   the node's adjustment), an extended or error frame, a length other than the message's, a signal
//   outside the DBC's [min|max]. Then a summary line "dbc_decode_check: F frames, M messages, E
//   failures" and, per message name, "count MESSAGE N".
//   Exit status 0 when every frame decoded, 1 on any failure (or an empty log), 2 on bad input.
#include <cstdint>
#include <cstdio>
#include <exception>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>

#include "dbc_reader.hpp"

namespace dbc = ldm::test::dbc;

namespace {

std::string read_all(const char* path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(std::string("cannot open ") + path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: ldm-dbc-decode-check DBC LOG\n";
    return 2;
  }
  dbc::Database db;
  std::string log_text;
  try {
    db = dbc::parse(read_all(argv[1]));
    log_text = read_all(argv[2]);
  } catch (const std::exception& e) {
    std::cerr << "dbc_decode_check: " << e.what() << "\n";
    return 2;
  }
  if (db.messages.empty()) {
    std::cerr << "dbc_decode_check: " << argv[1] << " has no messages\n";
    return 2;
  }

  std::istringstream lines(log_text);
  std::string line;
  int line_no = 0;
  long frames = 0, failures = 0;
  std::map<std::string, long> counts;
  auto fail = [&](const std::string& why) {
    ++failures;
    std::cout << "FAIL line " << line_no << ": " << why << ": " << line << "\n";
  };
  while (std::getline(lines, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    // "(1700000000.123456) vcan0 021#01000103"
    std::istringstream words(line);
    std::string stamp, interface, compact;
    if (!(words >> stamp >> interface >> compact) || stamp.size() < 3 || stamp.front() != '(' ||
        stamp.back() != ')') {
      fail("not a candump -L line");
      continue;
    }
    ++frames;
    const auto frame = dbc::parse_candump_line(compact);
    if (!frame) {
      fail("not a CAN frame");
      continue;
    }
    if (frame->extended) {
      // Error frames (CAN_ERR_FLAG, 0x20000000) and 29-bit frames: the protocol has neither.
      char text[64];
      std::snprintf(text, sizeof text, "extended or error frame 0x%08X: not in the protocol", frame->id);
      fail(text);
      continue;
    }
    const unsigned node = frame->id >> 5;
    // Node 1's identifier of the same command: id - (node - 1) << 5 (the broadcast: id + 32).
    const std::uint32_t node1_id = (frame->id & 0x1Fu) | 0x20u;
    const dbc::Message* m = db.by_id(node1_id);
    if (m == nullptr) {
      char text[96];
      std::snprintf(text, sizeof text, "id 0x%03X (node %u, command 0x%02X): no message in the DBC",
                    frame->id, node, frame->id & 0x1Fu);
      fail(text);
      continue;
    }
    std::string out = "decoded " + stamp.substr(1, stamp.size() - 2) + " " + interface + " node " +
                      std::to_string(node) + " " + m->name;
    if (frame->remote) {
      ++counts[m->name + "_remote"];
      std::cout << out << " remote\n";
      continue;
    }
    if (frame->len != m->len) {
      fail(m->name + " of length " + std::to_string(frame->len) + ", the DBC says " + std::to_string(m->len));
      continue;
    }
    const auto values = dbc::decode(db, dbc::Frame{node1_id, false, false, frame->len, frame->data});
    if (!values) {
      fail("does not decode");
      continue;
    }
    std::string bad;
    for (const dbc::Signal& s : m->signals) {
      const std::int64_t v = values->at(s.name);
      out += " " + s.name + "=" + std::to_string(v);
      const double phys = static_cast<double>(v) * s.factor + s.offset;
      if (phys < s.min || phys > s.max) bad += (bad.empty() ? "" : ", ") + s.name + "=" + std::to_string(v);
    }
    if (!bad.empty()) {
      fail(m->name + ": outside the DBC's range: " + bad);
      continue;
    }
    ++counts[m->name];
    std::cout << out << "\n";
  }
  std::cout << "dbc_decode_check: " << frames << " frames, " << db.messages.size() << " messages in the DBC, "
            << failures << " failures\n";
  for (const auto& [name, n] : counts) std::cout << "count " << name << " " << n << "\n";
  if (frames == 0) {
    std::cout << "dbc_decode_check: FAIL: the log has no frames\n";
    return 1;
  }
  return failures == 0 ? 0 : 1;
}
