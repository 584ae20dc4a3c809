// ldmctl's command line: CLI11 collects the arguments as text; the checks below turn them into a
// Request, each value in the protocol's units and within its signal's range in the table, with
// one-line messages that name the argument, the rule and the value given.
#include "options.hpp"

#include <CLI/CLI.hpp>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string_view>

#include "ldm/hal/linux/slcan_serial.hpp"
#include "ldm/hal/slcan.hpp"
#include "ldm/host/text.hpp"
#include "ldm/sim/runner.hpp"

#ifndef LDM_VERSION
#define LDM_VERSION "unknown"
#endif

namespace ldm::ctl {
namespace {

using host::text::fmt;
using host::text::parse_integer;
using host::text::parse_number;
using host::text::trim;

struct Invalid {
  std::string message;
};
[[noreturn]] void fail(std::string message) { throw Invalid{std::move(message)}; }

// `value` in units of 1/scale as a whole number, or the reason it is not one.
std::int64_t whole(const std::string& what, double value, double scale, const std::string& unit) {
  const double scaled = value * scale;
  const double rounded = std::round(scaled);
  if (std::fabs(scaled - rounded) > 1e-6 * std::max(1.0, std::fabs(rounded)))
    fail(what + " is not a whole number of " + unit + " (the protocol's unit)");
  if (std::fabs(rounded) > 9e15) fail(what + " is far out of range");
  return static_cast<std::int64_t>(rounded);
}

// The signal `name` of a message, from the table.
const can::Signal& signal_of(can::Cmd cmd, std::string_view name) {
  const can::Message& m = can::message_of(cmd);
  for (unsigned i = 0; i < m.signal_count; ++i)
    if (name == m.signals[i].name) return m.signals[i];
  throw std::logic_error("no signal " + std::string(name) + " in " + m.name);
}

// Fails unless `v` (in the signal's unit) is within the signal's range; `shown` turns a value in
// that unit into the text the user gave it in.
template <class Show>
void check_range(const std::string& what, can::Cmd cmd, std::string_view signal, std::int64_t v, Show shown) {
  const can::Signal& s = signal_of(cmd, signal);
  if (v < s.min || v > s.max)
    fail(what + " " + shown(v) + " is outside " + can::message_of(cmd).name + "." + s.name + "'s range " +
         shown(s.min) + " .. " + shown(s.max));
}

std::string mm_text(std::int64_t um) { return fmt(static_cast<double>(um) / 1000.0) + " mm"; }
std::string ms_text(std::int64_t us) { return fmt(static_cast<double>(us) / 1000.0) + " ms"; }
std::string pct_text(std::int64_t x100) { return fmt(static_cast<double>(x100) / 100.0) + " %"; }

std::string names_of(std::span<const can::ValueName> names) {
  std::string s;
  for (const can::ValueName& n : names) s += (s.empty() ? "" : ", ") + std::string(n.name);
  return s;
}
std::string param_names() {
  std::string s;
  for (const can::ParamInfo& p : can::kParams) s += (s.empty() ? "" : ", ") + std::string(p.name);
  return s;
}

// Every value ldmctl takes, as given.
struct Flags {
  std::string interface, serial, socket, baud, bitrate, node = "1", timeout_s = "5";
  bool wait = false, json = false;
  std::string target_mm, profile = "optimal", t_ms[3];
  std::string robust_pct[2] = {"10", "0"};  // omega, zeta
  std::vector<std::string> stages;
  std::string param, value;
  std::string count, duration_s;
  std::string scan_timeout_ms = "500";
  std::string duty_pct, doublet_ms = "20", record_ms = "400", csv, supply_v;
  bool no_upload = false, no_save = false;
  std::string curve_table;
  bool curve_clear = false, curve_show = false;
  CLI::Option *duty_opt = nullptr, *csv_opt = nullptr, *supply_opt = nullptr;
  CLI::Option *interface_opt = nullptr, *serial_opt = nullptr, *socket_opt = nullptr, *baud_opt = nullptr,
              *bitrate_opt = nullptr, *node_opt = nullptr, *timeout_opt = nullptr, *profile_opt = nullptr,
              *t_opt[3] = {}, *robust_opt[2] = {}, *count_opt = nullptr, *duration_opt = nullptr;
};

bool given(const CLI::Option* o) { return o != nullptr && o->count() > 0; }

void build_move(const Flags& f, Request& r) {
  const auto mm = parse_number(f.target_mm);
  if (!mm) fail("move: TARGET_MM '" + f.target_mm + "' is not a number (millimetres)");
  const std::int64_t um = whole("move: TARGET_MM " + fmt(*mm) + " mm", *mm, 1000.0, "micrometres");
  check_range("move: TARGET_MM", can::Cmd::move, "target_um", um, mm_text);
  r.move.target_um = static_cast<std::int32_t>(um);

  const can::Signal& kind = signal_of(can::Cmd::move, "profile");
  std::optional<std::int32_t> profile;
  for (const can::ValueName& n : kind.values)
    if (f.profile == n.name) profile = n.value;
  if (!profile) fail("--profile: '" + f.profile + "' is not a profile (" + names_of(kind.values) + ")");
  r.move.profile = static_cast<std::uint8_t>(*profile);

  // The paper's kinds use t1 (dual), t1 and t2 (triple), t1..t3 (quadruple); PaperTimes sets
  // all three at once, so either every time the kind uses is given, or none (the node's last).
  const int used = *profile >= 2 && *profile <= 4 ? *profile - 1 : 0;
  static const char* const users[] = {"dual, triple or quadruple", "triple or quadruple", "quadruple"};
  int count = 0;
  for (int i = 0; i < 3; ++i) {
    const std::string flag = "--t" + std::to_string(i + 1) + "-ms";
    if (!given(f.t_opt[i])) continue;
    if (i >= used) fail(flag + ": only --profile " + std::string(users[i]) + " uses it");
    ++count;
    const auto ms = parse_number(f.t_ms[i]);
    if (!ms) fail(flag + ": '" + f.t_ms[i] + "' is not a number (milliseconds)");
    if (!(*ms > 0.0)) fail(flag + ": must be > 0 ms (got " + fmt(*ms) + ")");
    const std::int64_t us = whole(flag + " " + fmt(*ms) + " ms", *ms, 1000.0, "microseconds");
    const std::string signal = "t" + std::to_string(i + 1) + "_us";
    check_range(flag, can::Cmd::paper_times, signal, us, ms_text);
    std::uint32_t* const fields[] = {&r.times.t1_us, &r.times.t2_us, &r.times.t3_us};
    *fields[i] = static_cast<std::uint32_t>(us);
  }
  if (count != 0 && count != used) {
    std::string need = "--t1-ms";
    if (used >= 2) need += used == 2 ? " and --t2-ms" : ", --t2-ms and --t3-ms";
    fail("--profile " + f.profile + ": give " + need +
         " (one PaperTimes frame sets them together), or none to use the node's last ones");
  }
  r.send_times = count != 0;

  // The robust profile's uncertainty set: whole percent, 0..50 each (the Move's own fields, 0 for
  // the other kinds).
  static const char* const pct_flags[] = {"--robust-omega-pct", "--robust-zeta-pct"};
  static const char* const pct_signals[] = {"robust_omega_pct", "robust_zeta_pct"};
  std::uint8_t* const pct_fields[] = {&r.move.robust_omega_pct, &r.move.robust_zeta_pct};
  for (int i = 0; i < 2; ++i) {
    const std::string flag = pct_flags[i];
    if (*profile != can::kRobustProfile) {
      if (given(f.robust_opt[i])) fail(flag + ": only --profile robust uses it");
      continue;
    }
    const auto pct = parse_number(f.robust_pct[i]);
    if (!pct) fail(flag + ": '" + f.robust_pct[i] + "' is not a number (percent)");
    const std::int64_t whole_pct = whole(flag + " " + fmt(*pct) + " %", *pct, 1.0, "percent");
    check_range(flag, can::Cmd::move, pct_signals[i], whole_pct,
                [](std::int64_t v) { return std::to_string(v) + " %"; });
    *pct_fields[i] = static_cast<std::uint8_t>(whole_pct);
  }
}

void build_stages(const Flags& f, Request& r) {
  const can::Signal& count_signal = signal_of(can::Cmd::stages, "count");
  if (f.stages.empty()) fail("stages: give DUTY_PCT:DURATION_MS ... (the last one holds)");
  if (static_cast<std::int64_t>(f.stages.size()) > count_signal.max)
    fail("stages: at most " + std::to_string(count_signal.max) + " stages (got " +
         std::to_string(f.stages.size()) + ")");
  const auto n = static_cast<std::uint8_t>(f.stages.size());
  for (std::size_t i = 0; i < f.stages.size(); ++i) {
    const std::string where = "stages: stage " + std::to_string(i + 1);
    const std::string_view item = trim(f.stages[i]);
    const bool last = i + 1 == f.stages.size();
    const std::size_t colon = item.find(':');
    const std::string_view duty_text = item.substr(0, colon);
    const auto duty = parse_number(duty_text);
    if (!duty) fail(where + ": duty '" + std::string(duty_text) + "' is not a number (percent)");
    const std::int64_t x100 = whole(where + ": duty " + fmt(*duty) + " %", *duty, 100.0, "0.01 %");
    check_range(where + ": duty", can::Cmd::stages, "duty_pct_x100", x100, pct_text);
    std::int64_t us = 0;
    if (colon == std::string_view::npos) {
      if (!last)
        fail(where + " '" + std::string(item) +
             "' needs a duration (DUTY_PCT:DURATION_MS); only the last stage holds");
    } else {
      const std::string_view ms_part = item.substr(colon + 1);
      const auto ms = parse_number(ms_part);
      if (!ms) fail(where + ": duration '" + std::string(ms_part) + "' is not a number (milliseconds)");
      us = whole(where + ": duration " + fmt(*ms) + " ms", *ms, 1000.0, "microseconds");
      check_range(where + ": duration", can::Cmd::stages, "duration_us", us, ms_text);
      if (!last && us == 0)
        fail(where + ": duration must be > 0 ms (only the last stage, which holds, may have none)");
    }
    can::Stages s;
    s.index = static_cast<std::uint8_t>(i);
    s.count = n;
    s.duty_pct_x100 = static_cast<std::int16_t>(x100);
    s.duration_us = static_cast<std::uint32_t>(us);
    r.stages.push_back(s);
  }
}

// The table as ldm-sim's --curve takes it (sim::parse_curve), rounded as the firmware holds it
// (sim::curve_for: Q16 duties, whole nm), every rule checked before anything is sent.
void build_curve(const Flags& f, Request& r) {
  const bool table = !f.curve_table.empty();
  if (f.curve_show && f.curve_clear)
    fail("curve: --show reads the node's table, --clear removes it: not both");
  r.curve_show = f.curve_show;
  r.curve_compare = f.curve_show && table;
  if (f.curve_show && !table) return;
  if (table == f.curve_clear)
    fail(table ? "curve: give the table or --clear, not both"
               : "curve: give the table \"D1:MM1,D2:MM2,...\" (duty %: rest mm), --clear, or --show");
  if (f.curve_clear) return;
  std::vector<sim::CurvePointSpec> points;
  if (std::string bad = sim::parse_curve(f.curve_table, "curve", points); !bad.empty()) fail(bad);
  Curve c;
  if (std::string bad = sim::curve_for(points, c); !bad.empty()) fail("curve: " + bad);
  for (std::size_t i = 0; i < c.size(); ++i) r.curve.push_back(c.point(i));
}

void build_calibrate(const Flags& f, Request& r) {
  if (given(f.duty_opt)) {
    const auto pct = parse_number(f.duty_pct);
    if (!pct) fail("--duty-pct: '" + f.duty_pct + "' is not a number (percent)");
    const std::int64_t x100 = whole("--duty-pct " + fmt(*pct) + " %", *pct, 100.0, "0.01 %");
    check_range("--duty-pct", can::Cmd::calibrate, "duty_pct_x100", x100, pct_text);
    if (x100 == 0) fail("--duty-pct: 0 % is no excitation (the doublet plays +D, then -D)");
    r.duty_pct_x100 = static_cast<std::int32_t>(x100);
  }
  // Times: turned into the node's ticks once its tick is known (the node's limits are checked then).
  const auto time = [](const std::string& flag, const std::string& text) {
    const auto ms = parse_number(text);
    if (!ms) fail(flag + ": '" + text + "' is not a number (milliseconds)");
    if (!(*ms > 0.0 && *ms <= 3.6e6)) fail(flag + ": must be > 0 ms (got " + fmt(*ms) + ")");
    return *ms;
  };
  r.doublet_ms = time("--doublet-ms", f.doublet_ms);
  r.record_ms = time("--record-ms", f.record_ms);
  if (r.record_ms < 2.0 * r.doublet_ms)
    fail("--record-ms " + fmt(r.record_ms) +
         " ms is shorter than the doublet (2 x --doublet-ms = " + fmt(2.0 * r.doublet_ms) + " ms)");
  if (given(f.csv_opt)) {
    if (f.csv.empty()) fail("--csv: empty file name");
    r.csv = f.csv;
  }
  if (given(f.supply_opt)) {
    const auto v = parse_number(f.supply_v);
    if (!v || !(*v > 0.0 && *v <= 1e4))
      fail("--supply: must be the bridge's supply in volts, > 0 (got '" + f.supply_v + "')");
    r.supply_v = *v;
  }
  if (!r.supply_v && r.csv.empty())
    fail(
        "calibrate: give --supply V (to identify the resonance and upload it), --csv FILE (to keep the "
        "recording), or both");
  r.upload = !f.no_upload;
  r.save = !f.no_save && !f.no_upload;
}

// NAME or NUMBER: a parameter of the table, or a number GetParam can carry.
void build_param(const std::string& cmd, const std::string& text, Request& r) {
  for (const can::ParamInfo& p : can::kParams) {
    if (text == p.name) {
      r.param = static_cast<std::uint16_t>(p.id);
      r.param_info = &p;
      return;
    }
  }
  const auto number = parse_integer(text);
  if (!number) fail(cmd + ": unknown parameter '" + text + "' (" + param_names() + ", or a number)");
  check_range(cmd + ": parameter number", can::Cmd::get_param, "param", *number,
              [](std::int64_t v) { return std::to_string(v); });
  r.param = static_cast<std::uint16_t>(*number);
  r.param_info = can::find_param(r.param);
}

void build_set_value(const std::string& text, Request& r) {
  const std::string label = param_label(r.param, r.param_info);
  const std::string unit = r.param_info != nullptr && r.param_info->unit[0] != '\0'
                               ? std::string(" ") + r.param_info->unit
                               : std::string();
  const auto v = parse_integer(text);
  if (!v)
    fail("set: " + label + ": VALUE '" + text + "' is not a whole number (in" +
         (unit.empty() ? " units" : unit) + ")");
  check_range("set: " + label + ": VALUE", can::Cmd::set_param, "value", *v,
              [](std::int64_t x) { return std::to_string(x); });
  if (r.param_info != nullptr && (*v < r.param_info->min || *v > r.param_info->max))
    fail("set: " + label + " " + std::to_string(*v) + unit + " is outside its range " +
         std::to_string(r.param_info->min) + " .. " + std::to_string(r.param_info->max) + unit);
  r.value = static_cast<std::int32_t>(*v);
}

void build_common(const Flags& f, Request& r) {
  const bool iface = given(f.interface_opt), serial = given(f.serial_opt), socket = given(f.socket_opt);
  if (int{iface} + int{serial} + int{socket} > 1)
    fail("--interface, --serial and --socket: give one of them, not several");
  if (!iface && !serial && !socket)
    fail(
        "no bus: give --interface IF (SocketCAN), --serial DEV (an SLCAN adapter) or --socket PATH (a "
        "daemon's "
        "Unix socket)");
  if (iface && f.interface.empty()) fail("--interface: empty interface name");
  if (serial && f.serial.empty()) fail("--serial: empty device name");
  if (socket && f.socket.empty()) fail("--socket: empty path");
  r.interface = f.interface;
  r.serial = f.serial;
  r.socket = f.socket;
  if (given(f.baud_opt)) {
    if (!serial) fail("--baud: only with --serial (the serial line's rate)");
    const auto baud = parse_integer(f.baud);
    if (!baud || *baud <= 0 || *baud > 4'000'000 ||
        !hal::linux_can::SlcanSerial::baud_supported(static_cast<unsigned>(*baud)))
      fail("--baud: '" + f.baud +
           "' is not a serial line rate (9600, 19200, 38400, 57600, 115200, 230400, 460800, "
           "500000, 921600, 1000000 .. 4000000)");
    r.baud = static_cast<unsigned>(*baud);
  }
  if (given(f.bitrate_opt)) {
    if (!serial) fail("--bitrate: only with --serial (a SocketCAN interface's bit rate is set with ip link)");
    const auto kbit = parse_integer(f.bitrate);
    if (!kbit || *kbit <= 0 || *kbit > 1000 || slcan::bitrate_code(static_cast<unsigned>(*kbit)) < 0)
      fail("--bitrate: '" + f.bitrate +
           "' kbit/s is not an SLCAN bit rate (10, 20, 50, 100, 125, 250, 500, 800, 1000)");
    r.bitrate_kbit = static_cast<unsigned>(*kbit);
  }

  const auto node = parse_integer(f.node);
  if (!node || *node < 0 || *node > can::kMaxNode)
    fail("--node: '" + f.node + "' is not a node number 1.." + std::to_string(can::kMaxNode) +
         " (0: the broadcast, for estop, stop and clear)");
  r.node = static_cast<std::uint8_t>(*node);
  r.node_given = given(f.node_opt);
  const bool broadcast_ok = r.op == Op::estop || r.op == Op::stop || r.op == Op::clear || r.op == Op::monitor;
  if (r.node == can::kBroadcast && !broadcast_ok)
    fail("--node 0: the broadcast takes only estop, stop and clear (not " + std::string(op_name(r.op)) + ")");
  if (r.op == Op::scan && r.node_given) fail("--node: scan asks every node");

  r.wait = f.wait;
  const bool waits =
      r.op == Op::move || r.op == Op::stages || r.op == Op::stop || r.op == Op::clear || r.op == Op::estop;
  if (r.wait && !waits)
    fail("--wait: only for move, stages, stop, clear and estop (not " + std::string(op_name(r.op)) + ")");
  if (r.wait && r.node == can::kBroadcast)
    fail("--wait: not with --node 0 (the broadcast has no heartbeat to wait for)");
  r.json = f.json;

  const auto timeout = parse_number(f.timeout_s);
  if (!timeout || !(*timeout > 0.0) || *timeout > 3600.0)
    fail("--timeout-s: must be a number of seconds in (0, 3600] (got '" + f.timeout_s + "')");
  r.timeout_s = *timeout;
}

std::string one_line(std::string text) {
  for (char& ch : text)
    if (ch == '\n' || ch == '\r') ch = ' ';
  while (!text.empty() && text.back() == ' ') text.pop_back();
  return text;
}

constexpr const char* kFooter = R"(
Units are the protocol's: positions in mm with um resolution, times in ms with us resolution,
duties in % with 0.01 % resolution, parameters as integers in their unit (see `get`); every value
is checked against the protocol's table before anything is sent.
A command is confirmed: a GetParam follows it (the node answers it once it has the command), and
ldmctl watches the node for 300 ms for an Error frame about it. --wait (move, stages, stop, clear,
estop) waits until the node's heartbeat says the move is done (clear: the fault is gone; estop: it
is in its fault state), asking for heartbeats with remote frames when they are slow to come.
Exit status: 0 success; 1 a node refused the command (its reason is printed), no answer within
--timeout-s, or a bus failure (bus-off, the interface or device gone); 2 bad input (nothing sent).
Examples:
  ldmctl --interface can0 move 5 --wait
  ldmctl --serial /dev/ttyACM0 --node 2 move -3.5 --profile quadruple --t1-ms 20 --t2-ms 8 --t3-ms 2
  ldmctl --socket /run/ldmd/ldmd.sock move 4 --profile robust --robust-omega-pct 20 --wait
  ldmctl --interface can0 stages 60:2 -60:1 7.5 --wait
  ldmctl --interface can0 set heartbeat_ms 50 && ldmctl --interface can0 save
  ldmctl --interface can0 monitor --count 20 --json
  ldmctl --interface can0 --node 0 estop
  ldmctl --socket /run/ldmd/ldmd.sock move 2 --wait
  ldmctl --socket /tmp/node1.sock calibrate --supply 12 --csv rec.csv)";

constexpr const char* kMoveFooter = R"(
optimal is the time-optimal move the node plans for its calibration; single, dual, triple and
quadruple are the paper's staged kinds at the node's duty limit, timed by the node's last
PaperTimes, or by --t1-ms.. (a PaperTimes frame first: give every time the kind uses). robust is
the fastest staged profile (up to 18 stages) that settles every plant with omega within
+-P % and zeta within +-Z % of the node's calibration (--robust-omega-pct P, default 10;
--robust-zeta-pct Z, default 0; whole percent, 0..50 each), planned by the node on its host
(ldm-node, ldmd: tens of ms to about a second; the boards answer unsupported). It starts from
rest: move there first with --wait (else the node answers busy). Without --wait, ldmctl waits for
the plan (the node's Error, or its heartbeat saying the profile plays). With --wait the move is
done when the node's heartbeat says its hold stage plays: at rest on target for optimal and
robust, while a paper kind timed for another plant may still ring into its hold.)";

constexpr const char* kStagesFooter = R"(
Each stage is a signed duty in % (0.01 % steps, within the node's duty limit) and its duration in
ms (us steps, at least one tick of the node); the last stage holds and needs no duration. At most
8 stages; nothing plays until the node has them all. Example: ldmctl stages 60:2 -60:1 7.5)";

constexpr const char* kCurveFooter = R"(
The drive's static curve (README, calibration item 1): 2..16 points DUTY_PCT:REST_MM, duties and
rests strictly increasing, the syntax of ldm-sim's --curve (duties rounded to Q16, rests to nm).
From rest (the node idle with its move done, or safe), the node checks the table and uses it for
every later move in place of its linear gain; ldmctl confirms it with a CurveInfo remote frame
(the count and the CRC-16 of the points) and prints what was installed. --clear: back to the
model's linear gain. ldm-node and ldmd keep it with save; a board forgets it at a reset.
--show: send nothing but the CurveInfo remote frame and print the node's table (count and
checksum; "none" for the linear gain); with a table too, exit 1 unless the node's is that table.
Examples: ldmctl --socket /tmp/node1.sock curve "-40:-12.1,-10:-2.9,0:0,20:5.6,40:10.2"
          ldmctl --interface can0 curve --show "-40:-12.1,-10:-2.9,0:0,20:5.6,40:10.2")";

constexpr const char* kMonitorFooter = R"(
Every frame decoded by the protocol's table: "node 1 Heartbeat state=moving fault=none move_done=0
seq=17"; an id whose command the table does not know as candump shows it (hex id, [length], data
bytes). --json: one object per frame, with t_s since the start. Ends at --count, at --duration-s,
or at Ctrl-C (exit status 0).)";

constexpr const char* kCalibrateFooter = R"(
From rest (the node idle with its move done, or safe at 0), the node plays a doublet, +D for T
then -D for T, then the duty that held the coil before (0 from safe, with the bridge enabled),
and records the coil current on every tick for --record-ms from the doublet's first (its current
sense: ldm-node has one; the boards and ldmd answer unsupported). ldmctl waits for the recording,
reads it out (progress on stderr), and with --csv writes it as ldm-sim does: a header
t_s,duty,current_a, then one line per sample; a line's duty is the one applied during the
interval ending at its t_s, so the first line (t = 0) has the held duty and line k + 1 the
doublet's duty[k]. With --supply V (the bridge's supply: the current's scale is V / R) it
identifies omega and zeta from the current (the back-EMF shows the resonance), prints the fit and,
unless --no-upload, sets omega_urad_s and zeta_ppm to it and, unless --no-save, saves them (they
take effect at the node's next start). --duty-pct defaults to 40 %, or just under the node's duty
limit when that is lower. Times round to whole ticks of the node.
Exit status: 0 done; 1 a refusal (busy: not at rest, or a recording in progress; out_of_range;
unsupported: no recorder; faulted), a recording that stopped early (another command, a fault),
no answer within --timeout-s, a failed identification, a failed write of the CSV; 2 bad input.
Example: ldmctl --socket /tmp/node1.sock calibrate --supply 12 --csv rec.csv --no-save)";

constexpr const char* kScanFooter = R"(
Asks every node 1..63 with a remote Heartbeat frame and lists those that answer or send their
heartbeat within --timeout-ms, with their state. Exit status 1 when no node answers.)";

// The parameters of the table: name, number, range, unit, when a new value applies.
std::string params_footer() {
  std::string s = "\nParameters (name, number: range unit, when a set applies):\n";
  for (const can::ParamInfo& p : can::kParams) {
    char line[160];
    std::snprintf(line, sizeof line, "  %-20s %2u: %d .. %d%s%s, %s\n", p.name, static_cast<unsigned>(p.id),
                  p.min, p.max, p.unit[0] != '\0' ? " " : "", p.unit,
                  p.applies_now ? "at once" : "at the next start");
    s += line;
  }
  s += "save stores them (a set is lost at a restart without it).";
  return s;
}

}  // namespace

const char* op_name(Op op) {
  switch (op) {
    case Op::move: return "move";
    case Op::stages: return "stages";
    case Op::stop: return "stop";
    case Op::estop: return "estop";
    case Op::clear: return "clear";
    case Op::get: return "get";
    case Op::set: return "set";
    case Op::save: return "save";
    case Op::status: return "status";
    case Op::monitor: return "monitor";
    case Op::scan: return "scan";
    case Op::calibrate: return "calibrate";
    case Op::curve: return "curve";
  }
  return "?";
}

std::string param_label(std::uint16_t param, const can::ParamInfo* info) {
  return info != nullptr ? std::string(info->name) : "parameter " + std::to_string(param);
}

Parsed parse(int argc, const char* const* argv) {
  Flags f;
  CLI::App app{
      "ldmctl: commands and watches ldm motor nodes over CAN (a SocketCAN interface or an SLCAN adapter) or "
      "a "
      "daemon's Unix socket.",
      "ldmctl"};
  app.fallthrough();  // the global options may come after the subcommand too
  app.set_version_flag("--version", LDM_VERSION);
  const char* bus = "Bus (exactly one of --interface, --serial and --socket)";
  f.interface_opt = app.add_option("--interface", f.interface, "SocketCAN interface (can0, vcan0)")
                        ->type_name("IF")
                        ->group(bus);
  f.serial_opt = app.add_option("--serial", f.serial, "SLCAN adapter's serial device (/dev/ttyACM0)")
                     ->type_name("DEV")
                     ->group(bus);
  f.socket_opt =
      app.add_option("--socket", f.socket, "a daemon's Unix socket carrying the frames (ldmd, ldm-node)")
          ->type_name("PATH")
          ->group(bus);
  f.baud_opt = app.add_option("--baud", f.baud, "serial line rate with --serial (default 115200)")
                   ->type_name("B")
                   ->group(bus);
  f.bitrate_opt = app.add_option("--bitrate", f.bitrate, "CAN bit rate in kbit/s with --serial (default 500)")
                      ->type_name("KBIT")
                      ->group(bus);
  const char* general = "Options";
  f.node_opt = app.add_option("--node", f.node, "node number 1..63 (default 1; 0: the broadcast)")
                   ->type_name("N")
                   ->group(general);
  app.add_flag("--wait", f.wait, "move, stages, stop, clear, estop: wait until the node has done it")
      ->group(general);
  app.add_flag("--json", f.json, "one JSON object per answer or line on stdout")->group(general);
  f.timeout_opt = app.add_option("--timeout-s", f.timeout_s, "how long to wait for the node (default 5)")
                      ->type_name("S")
                      ->group(general);

  CLI::App* move = app.add_subcommand("move", "Move to rest at TARGET_MM");
  move->add_option("TARGET_MM", f.target_mm, "target position in mm")->required();
  f.profile_opt =
      move->add_option("--profile", f.profile, "optimal (default), single, dual, triple, quadruple, robust")
          ->type_name("KIND");
  for (int i = 0; i < 3; ++i) {
    static const char* const help[] = {"first stage of dual/triple/quadruple (sends PaperTimes first)",
                                       "reversal stage of triple/quadruple",
                                       "second drive stage of quadruple"};
    f.t_opt[i] = move->add_option("--t" + std::to_string(i + 1) + "-ms", f.t_ms[i], help[i])->type_name("MS");
  }
  f.robust_opt[0] = move->add_option("--robust-omega-pct", f.robust_pct[0],
                                     "robust: omega uncertainty, +- whole % 0..50 (default 10)")
                        ->type_name("P");
  f.robust_opt[1] = move->add_option("--robust-zeta-pct", f.robust_pct[1],
                                     "robust: zeta uncertainty, +- whole % 0..50 (default 0)")
                        ->type_name("Z");
  CLI::App* stages =
      app.add_subcommand("stages", "Play an explicit profile: DUTY_PCT:DURATION_MS ..., the last holds");
  stages->add_option("STAGE", f.stages, "DUTY_PCT:DURATION_MS (the last one's duration may be omitted)")
      ->required();
  CLI::App* stop = app.add_subcommand("stop", "Come to rest at the present position");
  CLI::App* estop = app.add_subcommand("estop", "Bridge off at once, latched until clear");
  CLI::App* clear = app.add_subcommand("clear", "Leave the fault state");
  CLI::App* get = app.add_subcommand("get", "Read a parameter");
  get->add_option("PARAM", f.param, "name (" + param_names() + ") or number")->required();
  CLI::App* set =
      app.add_subcommand("set", "Set a parameter (periods apply at once, the rest at the next start)");
  set->add_option("PARAM", f.param, "name or number")->required();
  set->add_option("VALUE", f.value, "integer, in the parameter's unit")->required();
  CLI::App* save = app.add_subcommand("save", "Store the parameters");
  CLI::App* status = app.add_subcommand("status", "The node's state, position, target and duty");
  CLI::App* monitor =
      app.add_subcommand("monitor", "Decode the bus live (every node unless --node is given)");
  f.count_opt = monitor->add_option("--count", f.count, "stop after N frames")->type_name("N");
  f.duration_opt = monitor->add_option("--duration-s", f.duration_s, "stop after S seconds")->type_name("S");
  CLI::App* scan = app.add_subcommand("scan", "List the nodes on the bus and their state");
  scan->add_option("--timeout-ms", f.scan_timeout_ms, "how long to listen (default 500)")->type_name("MS");
  CLI::App* calibrate = app.add_subcommand(
      "calibrate", "Excite the coil from rest, record its current, identify omega and zeta from it");
  f.duty_opt =
      calibrate
          ->add_option("--duty-pct", f.duty_pct, "the doublet's duty D, % (default 40, or under the limit)")
          ->type_name("D");
  calibrate->add_option("--doublet-ms", f.doublet_ms, "each half of the doublet, ms (default 20)")
      ->type_name("T");
  calibrate
      ->add_option("--record-ms", f.record_ms,
                   "how long to record from the doublet's start, ms (default 400)")
      ->type_name("N");
  f.csv_opt =
      calibrate->add_option("--csv", f.csv, "write the recording: t_s,duty,current_a")->type_name("FILE");
  f.supply_opt =
      calibrate->add_option("--supply", f.supply_v, "the bridge's supply, V: identify from the recording")
          ->type_name("V");
  calibrate->add_flag("--no-upload", f.no_upload, "identify, but set no parameter");
  calibrate->add_flag("--no-save", f.no_save, "set the parameters, but do not save them");
  CLI::App* curve = app.add_subcommand(
      "curve", "Upload the static curve DUTY_PCT:REST_MM,... (or --clear it, --show the node's)");
  curve->add_option("TABLE", f.curve_table, "\"D1:MM1,D2:MM2,...\": duty % and rest mm, 2..16 points");
  curve->add_flag("--clear", f.curve_clear, "remove the table: the model's linear gain again");
  curve->add_flag("--show", f.curve_show,
                  "only read the node's table (count, checksum); with TABLE, whether it is that one");
  curve->footer(kCurveFooter);
  app.require_subcommand(1);
  calibrate->footer(kCalibrateFooter);
  move->footer(kMoveFooter);
  stages->footer(kStagesFooter);
  get->footer(params_footer());
  set->footer(params_footer());
  monitor->footer(kMonitorFooter);
  scan->footer(kScanFooter);
  app.footer(kFooter);  // after the subcommands, which would inherit it

  Parsed p;
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    p.text = app.help();
    return p;
  } catch (const CLI::CallForAllHelp&) {
    p.text = app.help("", CLI::AppFormatMode::All);
    return p;
  } catch (const CLI::CallForVersion& e) {
    p.text = std::string(e.what()) + "\n";
    return p;
  } catch (const CLI::ParseError& e) {
    p.exit_status = 2;
    p.text = one_line("ldmctl: " + std::string(e.what()) + " (ldmctl --help)");
    // A word that is no subcommand: say so rather than that one is missing.
    const std::vector<std::string> rest = app.remaining();
    if (app.get_subcommands().empty() && !rest.empty() && rest.front().rfind('-', 0) != 0) {
      std::string names;
      for (const CLI::App* sub : app.get_subcommands({}))
        names += (names.empty() ? "" : ", ") + sub->get_name();
      p.text = "ldmctl: unknown command '" + rest.front() + "' (" + names + ")";
    }
    return p;
  }

  Request& r = p.request;
  const std::pair<CLI::App*, Op> ops[] = {
      {move, Op::move},     {stages, Op::stages},   {stop, Op::stop}, {estop, Op::estop},
      {clear, Op::clear},   {get, Op::get},         {set, Op::set},   {save, Op::save},
      {status, Op::status}, {monitor, Op::monitor}, {scan, Op::scan}, {calibrate, Op::calibrate},
      {curve, Op::curve}};
  for (const auto& [sub, op] : ops)
    if (sub->parsed()) r.op = op;
  try {
    build_common(f, r);
    switch (r.op) {
      case Op::move: build_move(f, r); break;
      case Op::stages: build_stages(f, r); break;
      case Op::calibrate: build_calibrate(f, r); break;
      case Op::curve: build_curve(f, r); break;
      case Op::get: build_param("get", f.param, r); break;
      case Op::set:
        build_param("set", f.param, r);
        build_set_value(f.value, r);
        break;
      case Op::monitor:
        if (given(f.count_opt)) {
          const auto n = parse_integer(f.count);
          if (!n || *n < 1) fail("--count: must be a whole number >= 1 (got '" + f.count + "')");
          r.count = static_cast<long>(*n);
        }
        if (given(f.duration_opt)) {
          const auto s = parse_number(f.duration_s);
          if (!s || !(*s > 0.0) || *s > 1e7)
            fail("--duration-s: must be a number of seconds > 0 (got '" + f.duration_s + "')");
          r.duration_s = *s;
        }
        break;
      case Op::scan: {
        const auto ms = parse_integer(f.scan_timeout_ms);
        if (!ms || *ms < 1 || *ms > 60'000)
          fail("--timeout-ms: must be a whole number of milliseconds in 1..60000 (got '" + f.scan_timeout_ms +
               "')");
        r.scan_timeout_ms = static_cast<int>(*ms);
        break;
      }
      default: break;
    }
  } catch (const Invalid& bad) {
    p.exit_status = 2;
    p.text = one_line("ldmctl: " + bad.message);
    return p;
  }
  p.run = true;
  return p;
}

}  // namespace ldm::ctl
