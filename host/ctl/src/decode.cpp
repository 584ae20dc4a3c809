// Frames through the protocol's table: names, signals, value names, reasons and their details.
#include "decode.hpp"

#include <cstdio>

#include "ldm/planner.hpp"

namespace ldm::ctl {
namespace {

std::string hex_bytes(const can::CanFrame& f, const char* separator) {
  std::string s;
  char b[4];
  for (unsigned i = 0; i < f.len && i < 8; ++i) {
    std::snprintf(b, sizeof b, "%02X", f.data[i]);
    if (i != 0) s += separator;
    s += b;
  }
  return s;
}

std::string who(std::uint8_t node) {
  return node == can::kBroadcast ? "broadcast" : "node " + std::to_string(node);
}

// The value of a signal as text: its name when the signal is enumerated and has one.
std::string value_text(const can::Signal& s, std::int64_t v) {
  if (!s.values.empty())
    if (const char* n = can::name_of(s.values, v)) return n;
  return std::to_string(v);
}

// What the node's own range checks (beyond the table's) mean, for an out_of_range detail.
const char* node_range_text(can::Cmd cmd, std::uint16_t detail) {
  if ((cmd == can::Cmd::stages && detail == 2) || (cmd == can::Cmd::calibrate && detail == 0))
    return ": beyond the node's duty limit";
  if (cmd == can::Cmd::stages && detail == 3) return ": under one tick";
  if (cmd == can::Cmd::calibrate && detail == 2) return ": beyond the node's recorder capacity";
  if (cmd == can::Cmd::record_read) return ": at or past the samples recorded";
  return "";
}

}  // namespace

std::string command_name(std::uint8_t cmd) {
  if (const can::Message* m = can::message_of(cmd)) return m->name;
  char text[24];
  std::snprintf(text, sizeof text, "command 0x%02X", cmd);
  return text;
}

std::string describe(const can::CanFrame& f) {
  const can::Message* m = can::message_of(can::command_of(f.id));
  if (m == nullptr) {
    // As candump prints it.
    char head[32];
    std::snprintf(head, sizeof head, "%03X   [%u]  ", f.id, f.len);
    return head + (f.remote ? std::string("remote request") : hex_bytes(f, " "));
  }
  std::string s = who(can::node_of(f.id)) + " " + m->name;
  if (f.remote) return s + " remote request";
  if (f.len != m->len) {
    s += " wrong length " + std::to_string(f.len) + " (" + std::to_string(m->len) + " expected)";
    if (f.len != 0) {
      s += ": ";
      s += hex_bytes(f, " ");
    }
    return s;
  }
  const std::uint64_t word = can::payload_word(f);
  std::string out_of_range;
  for (unsigned i = 0; i < m->signal_count; ++i) {
    const can::Signal& sig = m->signals[i];
    const std::int64_t v = can::get_signal(word, sig);
    s += ' ';
    s += sig.name;
    s += '=';
    s += value_text(sig, v);
    if (v < sig.min || v > sig.max)
      out_of_range += (out_of_range.empty() ? "" : ", ") + std::string(sig.name);
  }
  if (!out_of_range.empty()) s += " (out of range: " + out_of_range + ")";
  if (m->cmd == can::Cmd::error) {
    const auto d = can::decode<can::Error>(f);
    if (d.ok()) s += ": " + command_name(d.msg.command) + " " + reason_text(d.msg);
  }
  return s;
}

nlohmann::json describe_json(const can::CanFrame& f) {
  nlohmann::json j;
  j["id"] = f.id;
  j["remote"] = f.remote;
  const can::Message* m = can::message_of(can::command_of(f.id));
  if (m == nullptr) {
    j["len"] = f.len;
    j["data"] = f.remote ? std::string() : hex_bytes(f, "");
    return j;
  }
  j["node"] = can::node_of(f.id);
  j["message"] = m->name;
  if (f.remote) return j;
  if (f.len != m->len) {
    j["len"] = f.len;
    j["data"] = hex_bytes(f, "");
    j["wrong_length"] = true;
    return j;
  }
  const std::uint64_t word = can::payload_word(f);
  nlohmann::json signals = nlohmann::json::object();
  nlohmann::json bad = nlohmann::json::array();
  for (unsigned i = 0; i < m->signal_count; ++i) {
    const can::Signal& sig = m->signals[i];
    const std::int64_t v = can::get_signal(word, sig);
    const char* name = sig.values.empty() ? nullptr : can::name_of(sig.values, v);
    if (name != nullptr)
      signals[sig.name] = name;
    else
      signals[sig.name] = v;
    if (v < sig.min || v > sig.max) bad.push_back(sig.name);
  }
  j["signals"] = signals;
  if (!bad.empty()) j["out_of_range"] = bad;
  return j;
}

const char* reason_name(can::Reason r) {
  const char* n = can::name_of(can::kReasonNames, static_cast<std::int64_t>(r));
  return n != nullptr ? n : "unknown reason";
}
const char* state_name(can::NodeState s) {
  const char* n = can::name_of(can::kStateNames, static_cast<std::int64_t>(s));
  return n != nullptr ? n : "unknown state";
}
const char* fault_name(can::FaultCode f) {
  const char* n = can::name_of(can::kFaultNames, static_cast<std::int64_t>(f));
  return n != nullptr ? n : "unknown fault";
}

std::string reason_text(const can::Error& e) {
  using can::Reason;
  const std::string name = reason_name(e.reason);
  const std::string detail = std::to_string(e.detail);
  const can::Message* m = can::message_of(e.command);
  switch (e.reason) {
    case Reason::none: return name;
    case Reason::wrong_length:
      return name + " (the node received " + detail + " bytes" +
             (m != nullptr ? "; " + std::string(m->name) + " has " + std::to_string(m->len) : std::string()) +
             ")";
    case Reason::unknown_command: return name + " (command number " + detail + " is not one a host sends)";
    case Reason::out_of_range:
      if (m != nullptr && e.detail < m->signal_count)
        return name + " (" + m->name + "." + m->signals[e.detail].name + " is outside its range" +
               node_range_text(m->cmd, e.detail) + ")";
      if (m != nullptr && m->cmd == can::Cmd::curve && e.detail >= can::kCurveRuleDetail) {
        const unsigned rule = e.detail / can::kCurveRuleDetail - 1u;
        const unsigned point = e.detail % can::kCurveRuleDetail;
        const std::string broken = rule <= static_cast<unsigned>(CurveError::reach_out_of_range)
                                       ? std::string(to_string(static_cast<CurveError>(rule)))
                                       : "rule " + std::to_string(rule);
        return name + " (the table: " + broken + "; at point " + std::to_string(point + 1) + ")";
      }
      if (m != nullptr && m->cmd == can::Cmd::move && e.detail >= 256 && e.detail < 259)
        return name + " (t" + std::to_string(e.detail - 255) +
               " of the node's last PaperTimes is under one tick: give --t1-ms.. with the move)";
      return name + " (signal " + detail + " is outside its range)";
    case Reason::not_holdable:
      return name + " (the target needs a hold duty at or beyond the node's duty limit)";
    case Reason::busy:
      if (m != nullptr && m->cmd == can::Cmd::move && e.detail == can::kBusyNotAtRest)
        return name +
               " (the robust profile plans from rest: wait until the node's move is done, move --wait)";
      if (m != nullptr && m->cmd == can::Cmd::calibrate && e.detail == can::kBusyNotAtRest)
        return name + " (the calibration starts from rest: wait until the node's move is done, move --wait)";
      if (m != nullptr && m->cmd == can::Cmd::curve && e.detail == can::kBusyNotAtRest)
        return name + " (a curve is taken at rest only: wait until the node's move is done, move --wait)";
      if (m != nullptr && m->cmd == can::Cmd::curve)
        return name + " (the node is still taking the table before: try again)";
      if (m != nullptr && m->cmd == can::Cmd::calibrate && e.detail == can::kBusyRecording)
        return name + " (a recording is armed or in progress: wait until it is done)";
      return name + " (the node's command queue was full: try again)";
    case Reason::faulted:
      return name + " (the node is in its fault state: clear it first, ldmctl clear; its heartbeat says why)";
    case Reason::plan_failed:
      if (e.detail == can::kRobustPlannerFailed)
        return name + " (the robust planner failed: the node's log says why)";
      return name + " (the planner: " +
             (e.detail <= static_cast<std::uint16_t>(PlanError::no_trim_solution)
                  ? std::string(to_string(static_cast<PlanError>(e.detail)))
                  : "error " + detail) +
             ")";
    case Reason::profile_incomplete:
      if (m != nullptr && m->cmd == can::Cmd::curve)
        return name + " (a curve point out of sequence: the node expected point " + detail +
               "; nothing of the table is used)";
      return name +
             " (a stage out of sequence, or a new upload over an unfinished one: the node expected stage " +
             detail + "; nothing of it plays)";
    case Reason::unknown_param: return name + " (parameter number " + detail + " is not one the node has)";
    case Reason::save_failed:
      return name + " (the parameters could not be stored: the store's code " + detail + ")";
    case Reason::not_broadcast: return name + " (the node does not take this command from the broadcast id)";
    case Reason::unsupported: {
      if (m != nullptr && m->cmd == can::Cmd::move) {
        const char* p = can::name_of(can::kProfileNames, e.detail);
        return name + " (valid, but not on this node: profile " + (p != nullptr ? p : detail) + ")";
      }
      if (m != nullptr && m->cmd >= can::Cmd::calibrate && m->cmd <= can::Cmd::record_scale)
        return name + " (valid, but not on this node: it has no calibration recorder)";
      return name + " (valid, but not on this node)";
    }
    case Reason::infeasible:
      return name +
             " (no staged profile within the node's duty limit settles every plant of the uncertainty set: "
             "a narrower set, or a longer move, may)";
  }
  return name + " (detail " + detail + ")";
}

}  // namespace ldm::ctl
