// The subcommands: frames out, the node's answers, heartbeats and Error frames in, one line (or
// one JSON object) per answer on stdout, one line per failure on stderr.
#include "commands.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <optional>
#include <vector>

#include "decode.hpp"

namespace ldm::ctl {

using nlohmann::json;
using std::chrono::milliseconds;

// ---- shared with the other subcommands (commands.hpp) ----

std::string fixed(double v, int decimals) {
  char text[48];
  std::snprintf(text, sizeof text, "%.*f", decimals, v);
  return text;
}
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
Clock::time_point after(double seconds) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}
std::string seconds_text(double s) { return fixed(s, s < 10 ? 2 : 1) + " s"; }

std::string node_text(std::uint8_t node) {
  return node == can::kBroadcast ? "broadcast" : "node " + std::to_string(node);
}

void print(const Request& rq, const std::string& text, const json& j) {
  if (rq.json)
    std::cout << j.dump() << "\n";
  else
    std::cout << text << "\n";
  std::cout.flush();
}

// A failure: one line on stderr; with --json also an object on stdout, so a script reading the
// answers sees it.
int failure(const Request& rq, const std::string& message, json j) {
  std::cerr << "ldmctl: " << message << "\n";
  if (rq.json) {
    j["ok"] = false;
    j["error"] = message;
    std::cout << j.dump() << "\n";
    std::cout.flush();
  }
  return 1;
}

std::string heartbeat_text(const can::Heartbeat& hb) {
  return std::string("state=") + state_name(hb.state) + " fault=" + fault_name(hb.fault) +
         " move_done=" + (hb.move_done ? "1" : "0");
}
json heartbeat_json(const can::Heartbeat& hb) {
  return {{"state", state_name(hb.state)},
          {"fault", fault_name(hb.fault)},
          {"move_done", hb.move_done},
          {"seq", hb.seq}};
}

bool is(const hal::CanFrame& f, std::uint8_t node, can::Cmd cmd) {
  return !f.remote && f.id == can::frame_id(node, cmd);
}

// A refusal of one of `commands` from the node (any node for the broadcast).
std::optional<can::Error> refusal(const hal::CanFrame& f, std::uint8_t node,
                                  const std::vector<std::uint8_t>& commands) {
  if (f.remote || can::command_of(f.id) != static_cast<std::uint8_t>(can::Cmd::error)) return std::nullopt;
  if (node != can::kBroadcast && can::node_of(f.id) != node) return std::nullopt;
  const auto d = can::decode<can::Error>(f);
  if (!d.ok()) return std::nullopt;
  if (std::find(commands.begin(), commands.end(), d.msg.command) == commands.end()) return std::nullopt;
  return d.msg;
}

int refused(const Request& rq, const hal::CanFrame& f, const can::Error& e) {
  json j = {{"node", can::node_of(f.id)},
            {"command", command_name(e.command)},
            {"reason", reason_name(e.reason)},
            {"detail", e.detail}};
  return failure(
      rq, node_text(can::node_of(f.id)) + " refused " + command_name(e.command) + ": " + reason_text(e), j);
}

namespace {

std::string mm_of(std::int64_t um) { return fixed(static_cast<double>(um) / 1000.0, 3) + " mm"; }

// move, stages, stop, estop, clear: the frames, then the watch for an Error about them and, with
// --wait, for the heartbeat that says it is done.
int act(const Request& rq, Link& link) {
  std::vector<hal::CanFrame> frames;
  std::vector<std::uint8_t> commands;
  std::string what;
  json j = {{"node", rq.node}, {"command", op_name(rq.op)}};
  const std::uint8_t n = rq.node;
  switch (rq.op) {
    case Op::move: {
      if (rq.send_times) {
        frames.push_back(can::encode(n, rq.times));
        commands.push_back(static_cast<std::uint8_t>(can::Cmd::paper_times));
      }
      frames.push_back(can::encode(n, rq.move));
      commands.push_back(static_cast<std::uint8_t>(can::Cmd::move));
      const char* profile = can::name_of(can::kProfileNames, rq.move.profile);
      what = "move to " + mm_of(rq.move.target_um) + " (" + profile;
      if (rq.move.profile == can::kRobustProfile) {
        what += ", omega +-" + std::to_string(rq.move.robust_omega_pct) + " %, zeta +-" +
                std::to_string(rq.move.robust_zeta_pct) + " %";
        j["robust_omega_pct"] = rq.move.robust_omega_pct;
        j["robust_zeta_pct"] = rq.move.robust_zeta_pct;
      }
      what += ")";
      j["target_um"] = rq.move.target_um;
      j["profile"] = profile;
      break;
    }
    case Op::stages:
      for (const can::Stages& s : rq.stages) frames.push_back(can::encode(n, s));
      commands.push_back(static_cast<std::uint8_t>(can::Cmd::stages));
      what = "stages (" + std::to_string(rq.stages.size()) + ")";
      j["stages"] = rq.stages.size();
      break;
    case Op::stop:
      frames.push_back(can::encode(n, can::Stop{}));
      commands.push_back(static_cast<std::uint8_t>(can::Cmd::stop));
      what = "stop";
      break;
    case Op::estop:
      frames.push_back(can::encode(n, can::Estop{}));
      commands.push_back(static_cast<std::uint8_t>(can::Cmd::estop));
      what = "estop";
      break;
    case Op::clear:
      frames.push_back(can::encode(n, can::ClearFault{}));
      commands.push_back(static_cast<std::uint8_t>(can::Cmd::clear_fault));
      what = "clear";
      break;
    default: return failure(rq, "internal: not an action");
  }
  const auto deadline = after(rq.timeout_s);
  for (const hal::CanFrame& f : frames) link.send(f, deadline);
  const auto sent_at = Clock::now();
  const bool moves = rq.op == Op::move || rq.op == Op::stop || rq.op == Op::stages;
  // The robust profile is planned by the node after it has taken the frame (up to about a
  // second), and refused only then if no profile settles its set: without --wait, the command is
  // confirmed once a heartbeat says the profile plays (moving), or has played (idle, done).
  const bool planned_later = rq.op == Op::move && rq.move.profile == can::kRobustProfile;
  const bool watch = rq.wait || planned_later;
  // The marker: a GetParam after the command's frames. The node handles its frames in order, so
  // its answer (a ParamValue, told apart from every other frame) says it has the command; what
  // the node refuses when it takes it follows within a tick or two. A heartbeat describes the
  // command only once the node's tick has taken it: the ones that left before the answer, and
  // one that may follow it from the same pass of the node's main loop, do not; from kFresh after
  // the answer they all do. A remote Heartbeat frame then asks for one at once, and again while
  // the node's heartbeats are further apart than kAskEvery.
  const auto tick_us = static_cast<std::uint16_t>(can::Param::tick_us);
  if (n != can::kBroadcast) link.send(can::encode(n, can::GetParam{tick_us}), deadline);
  hal::CanFrame ask;
  ask.id = can::frame_id(n, can::Cmd::heartbeat);
  ask.remote = true;
  ask.len = can::message_of(can::Cmd::heartbeat).len;
  std::optional<Clock::time_point> taken_at;  // when the marker's answer came
  auto last_heard = Clock::now();
  std::optional<can::Heartbeat> last;
  for (;;) {
    const auto now = Clock::now();
    if (!rq.wait && !planned_later && now - sent_at >= kConfirmWindow && (taken_at || n == can::kBroadcast)) {
      j["ok"] = true;
      j["done"] = false;
      print(rq, node_text(n) + " " + what + ": " + (rq.op == Op::estop ? "sent" : "accepted"), j);
      return 0;
    }
    if (watch && taken_at && now - *taken_at >= kFresh && now - last_heard >= kAskEvery) {
      link.send(ask, deadline);
      last_heard = now;
    }
    if (now >= deadline) {
      if (interrupted()) return failure(rq, "interrupted", j);
      if (!taken_at)
        return failure(rq,
                       node_text(n) + ": no answer within " + seconds_text(rq.timeout_s) + " after " + what +
                           " (is the node on the bus, at this bit rate, with this node number?)",
                       j);
      return failure(
          rq,
          node_text(n) + ": " + what + (rq.wait ? " not done" : " not planned") + " within " +
              seconds_text(rq.timeout_s) +
              (last ? " (last heartbeat: " + heartbeat_text(*last) + ")" : std::string(" (no heartbeat)")),
          j);
    }
    hal::CanFrame f;
    if (!link.receive(f, std::min(deadline, now + milliseconds(10)))) {
      if (interrupted()) return failure(rq, "interrupted", j);
      continue;
    }
    if (const auto e = refusal(f, n, commands)) return refused(rq, f, *e);
    if (n == can::kBroadcast) continue;
    if (!taken_at && is(f, n, can::Cmd::param_value)) {
      const auto d = can::decode<can::ParamValue>(f);
      if (d.ok() && d.msg.param == tick_us) {
        taken_at = Clock::now();
        last_heard = *taken_at - kAskEvery;  // ask at kFresh
      }
      continue;
    }
    if (!is(f, n, can::Cmd::heartbeat)) continue;
    const auto d = can::decode<can::Heartbeat>(f);
    if (!d.ok()) continue;
    const can::Heartbeat& hb = d.msg;
    last = hb;
    last_heard = Clock::now();
    if (!watch || !taken_at || last_heard - *taken_at < kFresh) continue;
    if (!rq.wait) {  // planned_later: confirmed once the profile plays (or has played)
      if (hb.state == can::NodeState::fault)
        return failure(rq,
                       node_text(n) + " went to its fault state (fault=" + fault_name(hb.fault) +
                           ") before the " + what + " was planned",
                       j);
      if (hb.state == can::NodeState::moving || (hb.state == can::NodeState::idle && hb.move_done)) {
        j["ok"] = true;
        j["done"] = hb.state == can::NodeState::idle;
        j["heartbeat"] = heartbeat_json(hb);
        print(rq,
              node_text(n) + " " + what + ": planned, " +
                  (hb.state == can::NodeState::idle ? "done" : "playing"),
              j);
        return 0;
      }
      continue;
    }
    bool done = false;
    switch (rq.op) {
      case Op::estop: done = hb.state == can::NodeState::fault; break;
      case Op::clear: done = hb.state != can::NodeState::fault; break;
      default:
        if (hb.state == can::NodeState::fault)
          return failure(rq,
                         node_text(n) + " went to its fault state (fault=" + fault_name(hb.fault) +
                             ") before the " + what + " was done",
                         j);
        done = moves && hb.state == can::NodeState::idle && hb.move_done;
        break;
    }
    if (done) {
      const double elapsed = seconds_since(sent_at);
      j["ok"] = true;
      j["done"] = true;
      j["elapsed_s"] = elapsed;
      j["heartbeat"] = heartbeat_json(hb);
      print(
          rq,
          node_text(n) + " " + what + ": done in " + seconds_text(elapsed) + " (" + heartbeat_text(hb) + ")",
          j);
      return 0;
    }
  }
}

// get, set, save: the request and its ParamValue (or the Error about it).
int param(const Request& rq, Link& link) {
  const std::uint8_t n = rq.node;
  hal::CanFrame request;
  can::Cmd cmd = can::Cmd::get_param;
  std::uint16_t answer_param = rq.param;
  switch (rq.op) {
    case Op::get: request = can::encode(n, can::GetParam{rq.param}); break;
    case Op::set:
      request = can::encode(n, can::SetParam{rq.param, rq.value});
      cmd = can::Cmd::set_param;
      break;
    default:
      request = can::encode(n, can::SaveParams{});
      cmd = can::Cmd::save_params;
      answer_param = static_cast<std::uint16_t>(can::Param::saved);
      break;
  }
  const std::string label = param_label(rq.param, rq.param_info);
  const auto deadline = after(rq.timeout_s);
  link.send(request, deadline);
  const std::vector<std::uint8_t> commands{static_cast<std::uint8_t>(cmd)};
  for (;;) {
    hal::CanFrame f;
    if (!link.receive(f, deadline)) {
      if (interrupted()) return failure(rq, "interrupted");
      return failure(rq, node_text(n) + ": no answer to " + can::message_of(cmd).name + " within " +
                             seconds_text(rq.timeout_s) +
                             " (is the node on the bus, with this node number?)");
    }
    if (const auto e = refusal(f, n, commands)) return refused(rq, f, *e);
    if (!is(f, n, can::Cmd::param_value)) continue;
    const auto d = can::decode<can::ParamValue>(f);
    if (!d.ok() || d.msg.param != answer_param) continue;
    if (rq.op == Op::save) {
      print(rq, node_text(n) + " parameters saved", {{"node", n}, {"ok", true}, {"saved", true}});
      return 0;
    }
    const can::ParamInfo* info = rq.param_info;
    const std::string unit = info != nullptr && info->unit[0] != '\0' ? std::string(" ") + info->unit : "";
    std::string text = node_text(n) + " " + label + " = " + std::to_string(d.msg.value) + unit;
    json j = {{"node", n}, {"param", label}, {"number", rq.param}, {"value", d.msg.value}, {"ok", true}};
    if (info != nullptr) j["unit"] = info->unit;
    if (rq.op == Op::set && info != nullptr) {
      text += info->applies_now ? " (applies now; save keeps it)"
                                : " (stored; takes effect at the next start: save it)";
      j["applies_now"] = info->applies_now;
    }
    print(rq, text, j);
    return 0;
  }
}

std::string hex16(std::uint16_t v) {
  char text[8];
  std::snprintf(text, sizeof text, "0x%04X", v);
  return text;
}

// curve: the table's Curve frames (or the clear), the marker (a GetParam: its answer says the node
// has them all), kFresh for a refusal from the node's tick, then CurveInfo remote frames until one
// is not pending: its count and checksum must be the table's.
int curve(const Request& rq, Link& link) {
  const std::uint8_t n = rq.node;
  const auto count = static_cast<std::uint8_t>(rq.curve.size());
  const std::uint16_t want = can::curve_checksum(std::span<const CurvePoint>(rq.curve));
  const std::string what = count == 0 ? "curve clear" : "curve of " + std::to_string(count) + " points";
  json j = {{"node", n}, {"command", "curve"}};
  const auto deadline = after(rq.timeout_s);
  if (count == 0) {
    link.send(can::encode(n, can::CurveEntry{0, 0, 0, 0}), deadline);
  } else {
    for (std::uint8_t i = 0; i < count; ++i)
      link.send(can::encode(n, can::CurveEntry{i, count, rq.curve[i].duty.q16(), rq.curve[i].rest.nm()}),
                deadline);
  }
  const auto tick_us = static_cast<std::uint16_t>(can::Param::tick_us);
  link.send(can::encode(n, can::GetParam{tick_us}), deadline);
  const std::vector<std::uint8_t> commands{static_cast<std::uint8_t>(can::Cmd::curve)};
  hal::CanFrame ask;
  ask.id = can::frame_id(n, can::Cmd::curve_info);
  ask.remote = true;
  ask.len = can::message_of(can::Cmd::curve_info).len;
  std::optional<Clock::time_point> taken_at;  // when the marker's answer came
  std::optional<Clock::time_point> asked_at;
  for (;;) {
    const auto now = Clock::now();
    if (taken_at && now - *taken_at >= kFresh && (!asked_at || now - *asked_at >= kFresh)) {
      link.send(ask, deadline);
      asked_at = now;
    }
    hal::CanFrame f;
    if (!link.receive(f, std::min(deadline, now + kFresh))) {
      if (interrupted()) return failure(rq, "interrupted", j);
      if (Clock::now() < deadline) continue;
      return failure(rq,
                     node_text(n) + ": no " + (taken_at ? "CurveInfo" : "answer") + " within " +
                         seconds_text(rq.timeout_s) + " after the " + what +
                         (taken_at ? " (the node does not know the Curve message: older firmware?)"
                                   : " (is the node on the bus, with this node number?)"),
                     j);
    }
    if (const auto e = refusal(f, n, commands)) return refused(rq, f, *e);
    if (!taken_at && is(f, n, can::Cmd::param_value)) {
      const auto d = can::decode<can::ParamValue>(f);
      if (d.ok() && d.msg.param == tick_us) taken_at = Clock::now();
      continue;
    }
    if (!asked_at || !is(f, n, can::Cmd::curve_info)) continue;
    const auto d = can::decode<can::CurveInfo>(f);
    if (!d.ok() || d.msg.pending) continue;  // pending: asked again after kFresh
    j["count"] = d.msg.count;
    j["checksum"] = d.msg.checksum;
    if (d.msg.count != count || d.msg.checksum != want)
      return failure(rq,
                     node_text(n) + ": the node's curve is not the one sent (it has " +
                         std::to_string(d.msg.count) + " points, checksum " + hex16(d.msg.checksum) +
                         "; sent " + std::to_string(count) + ", " + hex16(want) + ")",
                     j);
    j["ok"] = true;
    if (count == 0) {
      print(rq, node_text(n) + " curve cleared: the model's linear gain", j);
      return 0;
    }
    std::string text = node_text(n) + " curve installed: " + std::to_string(count) + " points, checksum " +
                       hex16(want) + ":";
    json points = json::array();
    for (const CurvePoint& p : rq.curve) {
      const double pct = static_cast<double>(p.duty.q16()) * 100.0 / Duty::kOne;
      const double mm = static_cast<double>(p.rest.nm()) * 1e-6;
      text += " " + fixed(pct, 3) + ":" + fixed(mm, 6);
      points.push_back(
          {{"duty_q16", p.duty.q16()}, {"rest_nm", p.rest.nm()}, {"duty_pct", pct}, {"rest_mm", mm}});
    }
    j["points"] = points;
    print(rq, text, j);
    return 0;
  }
}

// curve --show: CurveInfo remote frames until one is not pending; with a table, it must be that one.
int curve_show(const Request& rq, Link& link) {
  const std::uint8_t n = rq.node;
  json j = {{"node", n}, {"command", "curve"}};
  const auto deadline = after(rq.timeout_s);
  hal::CanFrame ask;
  ask.id = can::frame_id(n, can::Cmd::curve_info);
  ask.remote = true;
  ask.len = can::message_of(can::Cmd::curve_info).len;
  std::optional<Clock::time_point> asked_at;
  for (;;) {
    // Asked again every kFresh until a CurveInfo that is not pending (an upload in progress) comes.
    if (!asked_at || Clock::now() - *asked_at >= kFresh) {
      link.send(ask, deadline);
      asked_at = Clock::now();
    }
    hal::CanFrame f;
    if (!link.receive(f, std::min(deadline, *asked_at + kFresh))) {
      if (interrupted()) return failure(rq, "interrupted", j);
      if (Clock::now() >= deadline)
        return failure(rq,
                       node_text(n) + ": no CurveInfo within " + seconds_text(rq.timeout_s) +
                           " (is the node on the bus, with this node number? older firmware?)",
                       j);
      continue;
    }
    if (!is(f, n, can::Cmd::curve_info)) continue;
    const auto d = can::decode<can::CurveInfo>(f);
    if (!d.ok() || d.msg.pending) continue;
    j["count"] = d.msg.count;
    j["checksum"] = d.msg.checksum;
    const std::string has = d.msg.count == 0
                                ? "none (the model's linear gain)"
                                : std::to_string(d.msg.count) + " points, checksum " + hex16(d.msg.checksum);
    if (rq.curve_compare) {
      const auto count = static_cast<std::uint8_t>(rq.curve.size());
      const std::uint16_t want = can::curve_checksum(std::span<const CurvePoint>(rq.curve));
      j["matches"] = d.msg.count == count && d.msg.checksum == want;
      if (!j["matches"].get<bool>())
        return failure(rq,
                       node_text(n) + ": the node's curve is not the table given (it has " + has +
                           "; the table: " + std::to_string(count) + " points, checksum " + hex16(want) + ")",
                       j);
    }
    j["ok"] = true;
    print(rq, node_text(n) + " curve: " + has + (rq.curve_compare ? ": the table given" : ""), j);
    return 0;
  }
}

// status: a remote Status frame, its answer, then the node's next heartbeat.
int status(const Request& rq, Link& link) {
  const std::uint8_t n = rq.node;
  hal::CanFrame ask;
  ask.id = can::frame_id(n, can::Cmd::status);
  ask.remote = true;
  ask.len = can::message_of(can::Cmd::status).len;
  const auto deadline = after(rq.timeout_s);
  link.send(ask, deadline);
  std::optional<can::Status> st;
  for (;;) {
    hal::CanFrame f;
    if (!link.receive(f, deadline)) {
      if (interrupted()) return failure(rq, "interrupted");
      return failure(rq, node_text(n) + ": " + (st ? "no heartbeat" : "no Status answer") + " within " +
                             seconds_text(rq.timeout_s) +
                             " (is the node on the bus, with this node number?)");
    }
    if (!st && is(f, n, can::Cmd::status)) {
      const auto d = can::decode<can::Status>(f);
      if (d.ok()) st = d.msg;
      continue;
    }
    if (!st || !is(f, n, can::Cmd::heartbeat)) continue;
    const auto d = can::decode<can::Heartbeat>(f);
    if (!d.ok()) continue;
    const can::Heartbeat& hb = d.msg;
    const std::string text = node_text(n) + ": " + state_name(hb.state) + ", fault " + fault_name(hb.fault) +
                             ", " + (hb.move_done ? "move done" : "move not done") + "; position " +
                             mm_of(st->position_um) + ", target " + mm_of(st->target_um) + ", duty " +
                             fixed(static_cast<double>(st->duty_pct_x100) / 100.0, 2) + " %";
    json j = heartbeat_json(hb);
    j["node"] = n;
    j["ok"] = true;
    j["position_um"] = st->position_um;
    j["target_um"] = st->target_um;
    j["duty_pct"] = static_cast<double>(st->duty_pct_x100) / 100.0;
    print(rq, text, j);
    return 0;
  }
}

int monitor(const Request& rq, Link& link) {
  const auto start = Clock::now();
  const auto end = rq.duration_s > 0 ? after(rq.duration_s) : Clock::time_point::max();
  long shown = 0;
  while (rq.count == 0 || shown < rq.count) {
    hal::CanFrame f;
    if (!link.receive(f, end)) return 0;  // the duration is over, or interrupted: a normal end
    if (rq.node_given) {
      const std::uint8_t to = can::node_of(f.id);
      if (to != rq.node && to != can::kBroadcast) continue;
    }
    json j = describe_json(f);
    j["t_s"] = seconds_since(start);
    print(rq, describe(f), j);
    ++shown;
  }
  return 0;
}

int scan(const Request& rq, Link& link) {
  const auto send_deadline = after(rq.timeout_s);
  const std::uint8_t hb_len = can::message_of(can::Cmd::heartbeat).len;
  std::map<std::uint8_t, can::Heartbeat> found;
  auto take = [&](const hal::CanFrame& f) {
    if (f.remote || can::command_of(f.id) != static_cast<std::uint8_t>(can::Cmd::heartbeat)) return;
    const std::uint8_t node = can::node_of(f.id);
    const auto d = can::decode<can::Heartbeat>(f);
    if (node != can::kBroadcast && d.ok()) found[node] = d.msg;
  };
  for (std::uint8_t node = 1; node <= can::kMaxNode; ++node) {
    hal::CanFrame ask;
    ask.id = can::frame_id(node, can::Cmd::heartbeat);
    ask.remote = true;
    ask.len = hb_len;
    link.send(ask, send_deadline);
    hal::CanFrame f;
    while (link.receive(f, Clock::now())) take(f);  // what came meanwhile
  }
  const auto deadline = Clock::now() + milliseconds(rq.scan_timeout_ms);
  hal::CanFrame f;
  while (link.receive(f, deadline)) take(f);
  if (interrupted()) return failure(rq, "interrupted");
  if (found.empty())
    return failure(rq, "no node answered within " + std::to_string(rq.scan_timeout_ms) +
                           " ms (no heartbeat, no answer to a remote Heartbeat frame)");
  for (const auto& [node, hb] : found) {
    json j = heartbeat_json(hb);
    j["node"] = node;
    print(rq, node_text(node) + " " + heartbeat_text(hb), j);
  }
  return 0;
}

}  // namespace

int run(const Request& rq, Bus& bus) {
  Link link{bus};
  try {
    switch (rq.op) {
      case Op::move:
      case Op::stages:
      case Op::stop:
      case Op::estop:
      case Op::clear: return act(rq, link);
      case Op::get:
      case Op::set:
      case Op::save: return param(rq, link);
      case Op::status: return status(rq, link);
      case Op::monitor: return monitor(rq, link);
      case Op::scan: return scan(rq, link);
      case Op::calibrate: return calibrate(rq, link);
      case Op::curve: return rq.curve_show ? curve_show(rq, link) : curve(rq, link);
    }
  } catch (const BusFailure& e) {
    return failure(rq, e.what());
  }
  return 1;
}

}  // namespace ldm::ctl
