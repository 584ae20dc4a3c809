// make_dbc(): the DBC text of kMessages, in the section order of Vector's DBC file format
// (VERSION, NS_, BS_, BU_, BO_/SG_, CM_, BA_DEF_, BA_DEF_DEF_, BA_, VAL_).
#include "ldm/host/dbc.hpp"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <span>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "ldm/can_protocol.hpp"
#include "ldm/planner.hpp"

namespace ldm::host {

namespace {

using can::kMessages;
using can::Message;
using can::Sender;
using can::Signal;

constexpr std::uint8_t kDbcNode = 1;
constexpr const char* kHostName = "Host";
constexpr const char* kNodeName = "Node1";

// The planner's PlanError numbers, as the Error's detail of plan_failed carries them.
static_assert(static_cast<int>(PlanError::duty_limit_invalid) == 0);
static_assert(static_cast<int>(PlanError::target_not_holdable) == 1);
static_assert(static_cast<int>(PlanError::state_out_of_range) == 2);
static_assert(static_cast<int>(PlanError::move_too_long) == 3);
static_assert(static_cast<int>(PlanError::no_trim_solution) == 4);

// Comments on single signals, where the name and range do not say enough. Each must name a
// signal of the table (make_dbc throws otherwise, so a renamed signal cannot lose its comment
// silently).
struct SignalComment {
  const char* message;
  const char* signal;
  const char* text;
};
constexpr SignalComment kSignalComments[] = {
    {"Heartbeat", "move_done", "1: the latest accepted move plays its hold stage (it has arrived)"},
    {"Heartbeat", "seq", "Counts up by one per heartbeat (and per remote-frame answer), wrapping at 255"},
    {"Error", "command", "The command number of the refused frame (its id & 0x1F)"},
    {"Error", "detail",
     "wrong_length: the length received; unknown_command: the command number; out_of_range: the index "
     "of the first signal out of its range, or 256 + i when PaperTimes t(i+1), needed by the move's "
     "profile, rounds to 0 ticks; not_holdable and plan_failed: the PlanError (0 duty_limit_invalid, "
     "1 target_not_holdable, 2 state_out_of_range, 3 move_too_long, 4 no_trim_solution); "
     "profile_incomplete: the stage index expected; unknown_param: the parameter number; save_failed: "
     "the store's code; unsupported: the profile for a Move, else 0; busy: 1 for a robust Move or a "
     "Calibrate while the node is not at rest, 2 for a Calibrate while a recording is armed or in "
     "progress, else 0; plan_failed for a robust Move: 256, its planner failed; otherwise 0"},
    {"Move", "target_um",
     "Rest position; its hold duty must be below the duty limit (else not_holdable). |target| < 2^30 nm"},
    {"Move", "profile",
     "0 optimal (computed), 1 single, 2 dual, 3 triple, 4 quadruple (2..4 use the last PaperTimes), 5 "
     "robust, from rest (planned on the host by ldm-node and ldmd; the boards answer Error unsupported)"},
    {"Move", "robust_omega_pct",
     "The robust profile's set: omega within +-this % of the calibration's; 0 for profiles 0..4 (else "
     "out_of_range)"},
    {"Move", "robust_zeta_pct",
     "The robust profile's set: zeta within +-this % of the calibration's; 0 for profiles 0..4 (else "
     "out_of_range)"},
    {"PaperTimes", "t1_us", "First stage of dual, triple and quadruple (rounded to whole ticks)"},
    {"PaperTimes", "t2_us", "Second stage of triple and quadruple (rounded to whole ticks)"},
    {"PaperTimes", "t3_us", "Third stage of quadruple (rounded to whole ticks)"},
    {"Stages", "index", "0 starts an upload; then 1, 2, ... in order, each with the same count"},
    {"Stages", "count", "Number of stages of the profile; the profile plays when stage count-1 arrives"},
    {"Stages", "duty_pct_x100", "Signed duty; |duty| above the node's duty limit refuses the upload"},
    {"Stages", "duration_us",
     "Rounded to whole ticks, at least one (else out_of_range); ignored for the last stage, which holds"},
    {"SetParam", "value", "Must lie within the parameter's range (else out_of_range, detail 1)"},
    {"Status", "position_um", "The estimated position, rounded to um"},
    {"Status", "target_um", "The target of the latest accepted move"},
    {"Status", "duty_pct_x100", "The duty applied on the last tick"},
    {"Calibrate", "duty_pct_x100",
     "The doublet's duty D: +D, then -D; |D| above the node's duty limit is out_of_range (detail 0)"},
    {"Calibrate", "doublet_ticks", "Each half of the doublet, in the node's ticks"},
    {"Calibrate", "samples",
     "Ticks recorded from the doublet's first (sample k: the current at the start of the tick that "
     "applies duty[k]); beyond the node's capacity is out_of_range (detail 2)"},
    {"RecordRead", "index", "The first sample; at or past the samples recorded is out_of_range (detail 0)"},
    {"RecordRead", "frames", "RecordData frames asked for (3 samples each)"},
    {"RecordData", "index", "The sample of code0 (code1, code2: the next two)"},
    {"RecordInfo", "count", "Samples recorded so far: 0..count-1 can be read"},
    {"RecordInfo", "samples", "What the latest Calibrate asked for (0 before the first)"},
    {"RecordExcitation", "held_pct_x100",
     "The duty that held the coil before the doublet and holds it after (0 from the safe state)"},
    {"RecordExcitation", "tick_us", "The tick the node runs (a sample per tick)"},
    {"RecordScale", "span_ma", "The current the 2^adc_bits codes span (mA)"},
};

void check_text(std::string_view what, std::string_view text) {
  if (text.find('"') != std::string_view::npos || text.find('\\') != std::string_view::npos)
    throw std::logic_error("dbc: a quote or backslash in " + std::string(what) + ": " + std::string(text));
}

std::string quoted(std::string_view what, std::string_view text) {
  check_text(what, text);
  std::string q;
  q.reserve(text.size() + 2);
  q.push_back('"');
  q.append(text);
  q.push_back('"');
  return q;
}

std::uint32_t id_of(const Message& m) { return can::frame_id(kDbcNode, m.cmd); }

// The parameters' numbers and names, for the comment of the param signals.
std::string param_list() {
  std::ostringstream s;
  for (std::size_t i = 0; i < can::kParams.size(); ++i) {
    const can::ParamInfo& p = can::kParams[i];
    s << (i == 0 ? "" : ", ") << static_cast<unsigned>(p.id) << " " << p.name;
  }
  return s.str();
}

const Signal* find_signal(const Message& m, std::string_view name) {
  for (unsigned i = 0; i < m.signal_count; ++i)
    if (name == m.signals[i].name) return &m.signals[i];
  return nullptr;
}

std::string message_comment(const Message& m) {
  std::string c = m.comment;
  if (m.broadcast)
    c += ". Also taken from the broadcast id " + std::to_string(can::frame_id(can::kBroadcast, m.cmd)) +
         " (node 0), by every node";
  if (m.remote) c += ". A remote frame with this id (of any length) asks the node for one at once";
  return c;
}

}  // namespace

std::string make_dbc() {
  std::ostringstream o;
  o << "VERSION \"" << static_cast<unsigned>(can::kProtocolVersion) << "\"\n\n\n";
  o << "NS_ :\n";
  for (const char* ns : {"NS_DESC_",     "CM_",
                         "BA_DEF_",      "BA_",
                         "VAL_",         "CAT_DEF_",
                         "CAT_",         "FILTER",
                         "BA_DEF_DEF_",  "EV_DATA_",
                         "ENVVAR_DATA_", "SGTYPE_",
                         "SGTYPE_VAL_",  "BA_DEF_SGTYPE_",
                         "BA_SGTYPE_",   "SIG_TYPE_REF_",
                         "VAL_TABLE_",   "SIG_GROUP_",
                         "SIG_VALTYPE_", "SIGTYPE_VALTYPE_",
                         "BO_TX_BU_",    "BA_DEF_REL_",
                         "BA_REL_",      "BA_DEF_DEF_REL_",
                         "BU_SG_REL_",   "BU_EV_REL_",
                         "BU_BO_REL_",   "SG_MUL_VAL_"})
    o << "\t" << ns << "\n";
  o << "\nBS_:\n\n";
  o << "BU_: " << kHostName << " " << kNodeName << "\n\n";

  // Messages and their signals (integer units: factor 1, offset 0; Intel byte order, @1).
  for (const Message& m : kMessages) {
    check_text("a message name", m.name);
    const bool from_host = m.sender == Sender::host;
    o << "\nBO_ " << id_of(m) << " " << m.name << ": " << static_cast<unsigned>(m.len) << " "
      << (from_host ? kHostName : kNodeName) << "\n";
    for (unsigned i = 0; i < m.signal_count; ++i) {
      const Signal& s = m.signals[i];
      check_text("a signal name", s.name);
      o << " SG_ " << s.name << " : " << static_cast<unsigned>(s.start) << "|"
        << static_cast<unsigned>(s.bits) << "@1" << (s.is_signed ? "-" : "+") << " (1,0) [" << s.min << "|"
        << s.max << "] " << quoted("a unit", s.unit) << " " << (from_host ? kNodeName : kHostName) << "\n";
    }
  }
  o << "\n\n\n";

  // Comments: the network's, each message's, then the signals'.
  o << "CM_ "
    << quoted("the network comment",
              "ldm linear DC motor driver, CAN protocol version " + std::to_string(can::kProtocolVersion) +
                  " (docs/can/protocol.md). Generated by ldm-can-dbc from the protocol table "
                  "(firmware/include/ldm/can_protocol.hpp): do not edit. Classic CAN, 11-bit ids "
                  "node << 5 | command: the ids here are node 1's, node n adds (n - 1) << 5 to each id; node "
                  "0 is the broadcast. Little-endian integer signals. Heartbeat, Status, RecordInfo, "
                  "RecordExcitation, RecordScale and CurveInfo also answer a remote frame with their id.")
    << ";\n";
  for (const Message& m : kMessages)
    o << "CM_ BO_ " << id_of(m) << " " << quoted("a message comment", message_comment(m)) << ";\n";
  for (const SignalComment& c : kSignalComments) {
    const auto it = std::find_if(kMessages.begin(), kMessages.end(),
                                 [&](const Message& m) { return std::strcmp(m.name, c.message) == 0; });
    if (it == kMessages.end() || find_signal(*it, c.signal) == nullptr)
      throw std::logic_error(std::string("dbc: a signal comment names ") + c.message + "." + c.signal +
                             ", which the table does not have");
    o << "CM_ SG_ " << id_of(*it) << " " << c.signal << " " << quoted("a signal comment", c.text) << ";\n";
  }
  const std::string params = param_list();
  for (const Message& m : kMessages) {
    if (find_signal(m, "param") == nullptr) continue;
    const char* what = m.cmd == can::Cmd::param_value
                           ? "The parameter (0: the answer to SaveParams, value 0): "
                           : "The parameter: ";
    o << "CM_ SG_ " << id_of(m) << " param " << quoted("a signal comment", what + params) << ";\n";
  }

  // Attributes: the bus type, the protocol version, the heartbeat's default period.
  o << "BA_DEF_  \"BusType\" STRING ;\n";
  o << "BA_DEF_  \"ProtocolVersion\" INT 0 255;\n";
  o << "BA_DEF_ BO_  \"GenMsgCycleTime\" INT 0 65535;\n";
  o << "BA_DEF_DEF_  \"BusType\" \"CAN\";\n";
  o << "BA_DEF_DEF_  \"ProtocolVersion\" 0;\n";
  o << "BA_DEF_DEF_  \"GenMsgCycleTime\" 0;\n";
  o << "BA_ \"BusType\" \"CAN\";\n";
  o << "BA_ \"ProtocolVersion\" " << static_cast<unsigned>(can::kProtocolVersion) << ";\n";
  o << "BA_ \"GenMsgCycleTime\" BO_ " << id_of(can::message_of(can::Cmd::heartbeat)) << " "
    << can::kDefaultHeartbeatMs << ";\n";

  // Value tables of the enumerated signals.
  for (const Message& m : kMessages) {
    for (unsigned i = 0; i < m.signal_count; ++i) {
      const Signal& s = m.signals[i];
      if (s.values.empty()) continue;
      o << "VAL_ " << id_of(m) << " " << s.name;
      for (const can::ValueName& v : s.values) o << " " << v.value << " " << quoted("a value name", v.name);
      o << " ;\n";
    }
  }
  return o.str();
}

std::string describe_difference(std::string_view expected, std::string_view actual) {
  if (expected == actual) return {};
  auto lines = [](std::string_view text) {
    std::vector<std::string_view> out;
    std::size_t at = 0;
    while (at < text.size()) {
      const std::size_t end = text.find('\n', at);
      if (end == std::string_view::npos) {
        out.push_back(text.substr(at));
        break;
      }
      out.push_back(text.substr(at, end - at));
      at = end + 1;
    }
    return out;
  };
  const auto want = lines(expected);
  const auto have = lines(actual);
  std::size_t n = 0;
  while (n < want.size() && n < have.size() && want[n] == have[n]) ++n;
  std::ostringstream o;
  o << "line " << n + 1 << ":\n";
  if (n < want.size()) o << "- " << want[n] << "\n";
  if (n < have.size()) o << "+ " << have[n] << "\n";
  if (n >= want.size() && n >= have.size()) o << "(the same lines; the ends of the texts differ)\n";
  o << "(" << want.size() << " lines expected, " << have.size() << " found)\n";
  return o.str();
}

}  // namespace ldm::host
