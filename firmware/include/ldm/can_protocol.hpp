// The CAN protocol (docs/can/protocol.md; docs/can/ldm.dbc describes node 1): classic CAN 2.0,
// 11-bit identifiers `node << 5 | command` (nodes 1..63, node 0 the broadcast), little-endian
// signals in integer units. One table, kMessages, describes every message and its signals; the
// codec below packs and unpacks through it, and the DBC is generated from it (host/can/dbc.cpp)
// and checked against it (tests/firmware/test_can_codec.cpp), so the three cannot drift apart.
//
// Integer-only, no heap. Typed encode/decode evaluate the table at compile time (the message is
// a template argument), so an image carries no table and no names, only the shifts.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <utility>

#include "ldm/curve.hpp"
#include "ldm/expected.hpp"
#include "ldm/fixed.hpp"
#include "ldm/hal/can.hpp"

namespace ldm::can {

using hal::CanFrame;

inline constexpr std::uint8_t kProtocolVersion = 2;  // 2: Move is 7 bytes (the robust profile's set)
inline constexpr std::uint8_t kBroadcast = 0;        // node 0: every node takes it (estop, stop, clear)
inline constexpr std::uint8_t kMaxNode = 63;

enum class Cmd : std::uint8_t {
  heartbeat = 0x01,    // node -> host, periodic
  estop = 0x02,        // host -> node: bridge off at once, latched
  error = 0x03,        // node -> host: a command refused, and why
  move = 0x04,         // host -> node
  paper_times = 0x05,  // host -> node: the stage times of the paper's kinds, for later moves
  stages = 0x06,       // host -> node: one stage of an explicit profile
  stop = 0x07,         // host -> node: to rest at the present estimate, via the planner
  clear_fault = 0x08,  // host -> node
  get_param = 0x09,    // host -> node, answered by param_value
  set_param = 0x0A,    // host -> node, answered by param_value (the value now stored)
  param_value = 0x0B,  // node -> host
  save_params = 0x0C,  // host -> node, answered by param_value (param 0) once saved
  status = 0x0D,       // node -> host: periodic (off by default), and once per remote frame
  // The calibration recording (nodes with a current recorder; the others answer unsupported):
  calibrate = 0x0E,          // host -> node: play a doublet from rest and record the coil current
  record_read = 0x0F,        // host -> node: answered by record_data frames
  record_data = 0x10,        // node -> host: three samples of the recording
  record_info = 0x11,        // node -> host, once per remote frame: the recording's state and count
  record_excitation = 0x12,  // node -> host, once per remote frame: the excitation played
  record_scale = 0x13,       // node -> host, once per remote frame: the current sense's scale
  // The static curve (curve.hpp), uploaded point by point:
  curve = 0x14,       // host -> node: one point of the table, index 0..count-1 in order
  curve_info = 0x15,  // node -> host, once per remote frame: the table installed (count, checksum)
};

constexpr std::uint16_t frame_id(std::uint8_t node, Cmd c) {
  return static_cast<std::uint16_t>(node << 5 | static_cast<std::uint8_t>(c));
}
constexpr std::uint8_t node_of(std::uint16_t id) { return static_cast<std::uint8_t>((id >> 5) & 0x3F); }
constexpr std::uint8_t command_of(std::uint16_t id) { return static_cast<std::uint8_t>(id & 0x1F); }

// Why a command was refused (Error.reason).
enum class Reason : std::uint8_t {
  none = 0,
  wrong_length = 1,        // detail: the length received
  unknown_command = 2,     // not a command a host sends (detail: the command number)
  out_of_range = 3,        // detail: the index of the first signal out of its range
  not_holdable = 4,        // the target needs a hold duty beyond the limit
  busy = 5,                // the command queue was full
  faulted = 6,             // a move while the fault latch is set: clear it first
  plan_failed = 7,         // detail: the planner's PlanError
  profile_incomplete = 8,  // a stage (or a curve point) out of sequence, or a new upload over an
                           // unfinished one (detail: the index expected); nothing of it is used
  unknown_param = 9,       // detail: the parameter number
  save_failed = 10,        // the parameters could not be stored (detail: the store's code)
  not_broadcast = 11,      // a command nodes do not take from the broadcast id
  unsupported = 12,        // valid, but not on this node (the robust profile on a node without
                           // its planner; the recording's messages on a node without a recorder;
                           // a remote frame of a command)
  infeasible = 13,         // the robust profile: no staged profile within the duty limit settles
                           // every plant of the uncertainty set
};
inline constexpr std::uint8_t kReasonCount = 14;

// The node's state (Heartbeat.state).
enum class NodeState : std::uint8_t {
  safe = 0,    // bridge off, no fault (after power-on, before the first move)
  idle = 1,    // holding at rest on the last target (the move is done)
  moving = 2,  // a move playing (or the driver waking for it)
  fault = 3,   // bridge off, latched: Heartbeat.fault says why; ClearFault leaves it
};

// Heartbeat.fault: the scheduler's Fault codes (scheduler.hpp, 0..5) and the node's own.
enum class FaultCode : std::uint8_t {
  none = 0,
  estop = 1,            // Fault::external
  bridge_io = 2,        // Fault::bridge_io
  invalid_profile = 3,  // Fault::invalid_profile
  watchdog_reset = 4,   // Fault::watchdog_reset: the MCU's watchdog reset it
  cpu_fault = 5,        // Fault::cpu_fault
  watchdog = 6,         // Fault::comm_timeout: no valid frame for this node within the timeout
  bus_off = 7,          // Fault::bus_fault: the port went bus-off or vanished
};
inline constexpr std::uint8_t kFaultCodeCount = 8;

// Parameters (GetParam / SetParam / ParamValue.param). Periods apply at once; the rest is stored
// and takes effect at the next start (after SaveParams, a reset or restart). Param 0 in a
// ParamValue acknowledges SaveParams.
enum class Param : std::uint16_t {
  saved = 0,
  omega_urad_s = 1,
  zeta_ppm = 2,
  gain_nm_per_duty = 3,
  duty_limit_pct_x100 = 4,
  tick_us = 5,
  watchdog_ms = 6,  // 0: off
  heartbeat_ms = 7,
  status_ms = 8,  // 0: off
  node_id = 9,
};

struct ParamInfo {
  Param id;
  const char* name;
  std::int32_t min;
  std::int32_t max;
  bool applies_now;  // else at the next start
  const char* unit;
};

inline constexpr std::array<ParamInfo, 9> kParams{{
    {Param::omega_urad_s, "omega_urad_s", 5'000'000, 500'000'000, false, "urad/s"},
    {Param::zeta_ppm, "zeta_ppm", 0, 1'500'000, false, "ppm"},
    {Param::gain_nm_per_duty, "gain_nm_per_duty", 1'000, 1 << 29, false, "nm"},
    {Param::duty_limit_pct_x100, "duty_limit_pct_x100", 1, 10'000, false, "0.01%"},
    {Param::tick_us, "tick_us", 20, 1'000, false, "us"},
    {Param::watchdog_ms, "watchdog_ms", 0, 60'000, true, "ms"},
    {Param::heartbeat_ms, "heartbeat_ms", 10, 10'000, true, "ms"},
    {Param::status_ms, "status_ms", 0, 10'000, true, "ms"},
    {Param::node_id, "node_id", 1, kMaxNode, false, ""},
}};

// The periods' defaults (the calibration's, the limit and the tick come from the board).
inline constexpr std::int32_t kDefaultHeartbeatMs = 100;
inline constexpr std::int32_t kDefaultStatusMs = 0;
inline constexpr std::int32_t kDefaultWatchdogMs = 0;

constexpr const ParamInfo* find_param(std::uint16_t id) {
  for (const ParamInfo& p : kParams)
    if (static_cast<std::uint16_t>(p.id) == id) return &p;
  return nullptr;
}

// Names of the values of an enumerated signal (the DBC's VAL_ lines, ldmctl's decoding).
struct ValueName {
  std::int32_t value;
  const char* name;
};

inline constexpr std::array<ValueName, 6> kProfileNames{
    {{0, "optimal"}, {1, "single"}, {2, "dual"}, {3, "triple"}, {4, "quadruple"}, {5, "robust"}}};
inline constexpr std::array<ValueName, 4> kStateNames{
    {{0, "safe"}, {1, "idle"}, {2, "moving"}, {3, "fault"}}};
inline constexpr std::array<ValueName, 5> kRecordStateNames{
    {{0, "none"}, {1, "armed"}, {2, "recording"}, {3, "done"}, {4, "stopped"}}};
inline constexpr std::array<ValueName, kFaultCodeCount> kFaultNames{{{0, "none"},
                                                                     {1, "estop"},
                                                                     {2, "bridge_io"},
                                                                     {3, "invalid_profile"},
                                                                     {4, "watchdog_reset"},
                                                                     {5, "cpu_fault"},
                                                                     {6, "watchdog"},
                                                                     {7, "bus_off"}}};
inline constexpr std::array<ValueName, kReasonCount> kReasonNames{{{0, "none"},
                                                                   {1, "wrong_length"},
                                                                   {2, "unknown_command"},
                                                                   {3, "out_of_range"},
                                                                   {4, "not_holdable"},
                                                                   {5, "busy"},
                                                                   {6, "faulted"},
                                                                   {7, "plan_failed"},
                                                                   {8, "profile_incomplete"},
                                                                   {9, "unknown_param"},
                                                                   {10, "save_failed"},
                                                                   {11, "not_broadcast"},
                                                                   {12, "unsupported"},
                                                                   {13, "infeasible"}}};

constexpr const char* name_of(std::span<const ValueName> names, std::int64_t v) {
  for (const ValueName& n : names)
    if (n.value == v) return n.name;
  return nullptr;
}

// One signal: `bits` bits from bit `start` (bit 0 is byte 0's least significant; little-endian,
// the DBC's `@1`), two's complement when signed. [min, max] is the valid range: a host-to-node
// frame with a value outside is refused (out_of_range).
struct Signal {
  const char* name;
  std::uint8_t start;
  std::uint8_t bits;  // 1..32
  bool is_signed;
  std::int64_t min;
  std::int64_t max;
  const char* unit;
  std::span<const ValueName> values{};  // the names of an enumerated signal (none: empty)
};

enum class Sender : std::uint8_t { host, node };

inline constexpr std::size_t kMaxSignals = 4;

struct Message {
  const char* name;
  Cmd cmd;
  Sender sender;
  std::uint8_t len;  // the exact data length
  bool broadcast;    // taken from the broadcast id (node 0) too
  bool remote;       // a remote frame with this id asks the node for it once
  std::uint8_t signal_count;
  std::array<Signal, kMaxSignals> signals;
  const char* comment;
};

namespace detail {
constexpr std::int64_t umax(unsigned bits) { return (std::int64_t{1} << bits) - 1; }
constexpr std::int64_t smin(unsigned bits) { return -(std::int64_t{1} << (bits - 1)); }
constexpr std::int64_t smax(unsigned bits) { return (std::int64_t{1} << (bits - 1)) - 1; }
}  // namespace detail

// |target| < 2^30 nm, the planner's range (planner.hpp).
inline constexpr std::int64_t kMaxTargetUm = 1'073'741;
// The robust profile's uncertainty (Move.robust_omega_pct, robust_zeta_pct): 0..50 % each.
inline constexpr std::int64_t kMaxRobustPct = 50;
// Move.profile's robust kind, and the details of its refusals (besides those every Move has).
inline constexpr std::uint8_t kRobustProfile = 5;
inline constexpr std::uint16_t kBusyNotAtRest = 1;          // busy: the node is not at rest
inline constexpr std::uint16_t kRobustPlannerFailed = 256;  // plan_failed: the planner itself failed

// The calibration recording. Calibrate (from rest: idle with the latest move done, or safe at the
// spring's rest) plays a doublet through the scheduler as an uploaded profile plays: duty D for T
// ticks, -D for T ticks, then the duty that held the coil before (0 from safe: the bridge is
// enabled, as for a move, and stays enabled holding 0), and records one current-sense code per
// tick for N ticks from the doublet's first. Alignment: sample k is the code the tick reads at the
// tick where the excitation's duty[k] is applied (duty[k] = D for k < T, -D for T <= k < 2T, the
// held duty after), the conversion at the middle of the PWM on-pulse of that tick's first period
// (hal/current_sense.hpp): the current at the tick's start, before duty[k] acts; before sample 0
// the held duty held the coil. The record ends early (stopped) when another profile starts or a
// fault comes. RecordRead streams it back, RecordInfo, RecordExcitation and RecordScale (remote
// frames) describe it. Refusals besides the codec's: unsupported (no recorder), faulted,
// out_of_range detail 0 (|D| above the duty limit) or 2 (N beyond the capacity), busy detail 1
// (not at rest) or kBusyRecording (a recording armed or in progress); RecordRead out_of_range
// detail 0 for an index at or past the samples recorded.
inline constexpr std::uint16_t kBusyRecording = 2;     // busy: a recording is armed or in progress
inline constexpr unsigned kRecordCodesPerFrame = 3;    // RecordData carries samples index..index+2
inline constexpr std::int64_t kMaxRecordFrames = 255;  // RecordRead.frames
// The node's recording state (RecordInfo.state).
enum class RecordState : std::uint8_t {
  none = 0,       // no Calibrate since start
  armed = 1,      // accepted: waiting for the doublet's first tick
  recording = 2,  // samples coming (count < samples)
  done = 3,       // count == samples
  stopped = 4,    // ended early (another profile started, a fault, or the doublet never played)
};

// The table. Order is by command number; message_of(cmd) finds one.
// The static curve's upload (Curve, CurveInfo). Curve frames carry the points of a table in order,
// index 0..count-1 (count 2..16), as Stages frames carry a profile's stages; Curve index 0 count 0
// clears the table (back to the model's linear gain). On the last point the node checks the table
// (make_curve, curve.hpp) and, from rest (idle with the latest move done, or safe; no motion
// command pending), installs it in place of the one before (the start-up table too). Refusals
// besides the codec's: profile_incomplete (a point out of sequence, detail the index expected),
// out_of_range detail kCurveRuleDetail x (CurveError + 1) + the point that broke the rule (a table
// make_curve refuses), faulted, busy kBusyNotAtRest (not at rest) or 0 (a change not yet taken by
// the tick). CurveInfo (a remote frame) reports the table installed: its count (0: none, the
// linear gain) and curve_checksum() of its points.
inline constexpr std::int64_t kMaxCurvePoints = static_cast<std::int64_t>(Curve::kMaxPoints);
inline constexpr std::uint16_t kCurveRuleDetail = 256;
inline constexpr std::int64_t kMaxCurveRestNm = (std::int64_t{1} << 30) - 1;

// CurveInfo.checksum: CRC-16/CCITT-FALSE (polynomial 0x1021, initial 0xFFFF, no reflection, no
// final xor) over the points in order, each its duty_q16 then its rest_nm as 4 bytes
// little-endian (two's complement). No points: 0xFFFF.
constexpr std::uint16_t crc16_ccitt(std::uint16_t crc, std::uint8_t byte) {
  std::uint32_t c = crc ^ (std::uint32_t{byte} << 8u);  // (bits above 15 never reach below)
  for (unsigned k = 0; k < 8; ++k) c = (c & 0x8000u) != 0 ? (c << 1u) ^ 0x1021u : c << 1u;
  return static_cast<std::uint16_t>(c);
}
constexpr std::uint16_t curve_checksum_add(std::uint16_t crc, const CurvePoint& p) {
  const std::uint32_t words[2] = {static_cast<std::uint32_t>(p.duty.q16()),
                                  static_cast<std::uint32_t>(p.rest.nm())};
  for (const std::uint32_t w : words)
    for (unsigned b = 0; b < 4; ++b) crc = crc16_ccitt(crc, static_cast<std::uint8_t>(w >> (8 * b)));
  return crc;
}
constexpr std::uint16_t curve_checksum(std::span<const CurvePoint> points) {
  std::uint16_t crc = 0xFFFF;
  for (const CurvePoint& p : points) crc = curve_checksum_add(crc, p);
  return crc;
}
// The checksum of an installed table (nullptr: none, 0xFFFF).
constexpr std::uint16_t curve_checksum(const Curve* c) {
  std::uint16_t crc = 0xFFFF;
  if (c != nullptr)
    for (std::size_t i = 0; i < c->size(); ++i) crc = curve_checksum_add(crc, c->point(i));
  return crc;
}

inline constexpr std::array<Message, 21> kMessages{{
    {"Heartbeat",
     Cmd::heartbeat,
     Sender::node,
     4,
     false,
     true,
     4,
     {{{"state", 0, 8, false, 0, 3, "", kStateNames},
       {"fault", 8, 8, false, 0, kFaultCodeCount - 1, "", kFaultNames},
       {"move_done", 16, 1, false, 0, 1, ""},
       {"seq", 24, 8, false, 0, 255, ""}}},
     "Every heartbeat_ms (default 100 ms): the node's state, its fault latch, whether the latest "
     "move plays its hold stage (for the optimal profile: at rest on the target), and a counter"},
    {"Estop",
     Cmd::estop,
     Sender::host,
     0,
     true,
     false,
     0,
     {},
     "Bridge off at once, latched until ClearFault"},
    {"Error",
     Cmd::error,
     Sender::node,
     4,
     false,
     false,
     3,
     {{{"command", 0, 8, false, 0, 31, ""},
       {"reason", 8, 8, false, 0, kReasonCount - 1, "", kReasonNames},
       {"detail", 16, 16, false, 0, detail::umax(16), ""}}},
     "A command refused: its command number, the reason, and a detail (see protocol.md)"},
    {"Move",
     Cmd::move,
     Sender::host,
     7,
     false,
     false,
     4,
     {{{"target_um", 0, 32, true, -kMaxTargetUm, kMaxTargetUm, "um"},
       {"profile", 32, 8, false, 0, 5, "", kProfileNames},
       {"robust_omega_pct", 40, 8, false, 0, kMaxRobustPct, "%"},
       {"robust_zeta_pct", 48, 8, false, 0, kMaxRobustPct, "%"}}},
     "Move to rest at target_um with the profile kind (the paper's kinds use the last PaperTimes; "
     "robust plans for omega and zeta within +-robust_omega_pct and +-robust_zeta_pct, 0 for the "
     "other kinds)"},
    {"PaperTimes",
     Cmd::paper_times,
     Sender::host,
     8,
     false,
     false,
     3,
     {{{"t1_us", 0, 21, false, 0, detail::umax(21), "us"},
       {"t2_us", 21, 21, false, 0, detail::umax(21), "us"},
       {"t3_us", 42, 21, false, 0, detail::umax(21), "us"}}},
     "Stage times for the paper's dual, triple and quadruple kinds, used by later moves"},
    {"Stages",
     Cmd::stages,
     Sender::host,
     7,
     false,
     false,
     4,
     {{{"index", 0, 4, false, 0, 7, ""},
       {"count", 4, 4, false, 1, 8, ""},
       {"duty_pct_x100", 8, 16, true, -10'000, 10'000, "0.01%"},
       {"duration_us", 24, 32, false, 0, detail::umax(32), "us"}}},
     "One stage of an explicit profile, index 0..count-1 in order; the last holds (its duration is "
     "ignored); the profile plays once complete"},
    {"Stop",
     Cmd::stop,
     Sender::host,
     0,
     true,
     false,
     0,
     {},
     "Come to rest at the present estimate, via the planner"},
    {"ClearFault",
     Cmd::clear_fault,
     Sender::host,
     0,
     true,
     false,
     0,
     {},
     "Leave the fault state (bridge stays off)"},
    {"GetParam",
     Cmd::get_param,
     Sender::host,
     2,
     false,
     false,
     1,
     {{{"param", 0, 16, false, 1, detail::umax(16), ""}}},
     "Ask for a parameter; answered by ParamValue"},
    {"SetParam",
     Cmd::set_param,
     Sender::host,
     6,
     false,
     false,
     2,
     {{{"param", 0, 16, false, 1, detail::umax(16), ""},
       {"value", 16, 32, true, detail::smin(32), detail::smax(32), ""}}},
     "Set a parameter; answered by ParamValue with the value now stored"},
    {"ParamValue",
     Cmd::param_value,
     Sender::node,
     6,
     false,
     false,
     2,
     {{{"param", 0, 16, false, 0, detail::umax(16), ""},
       {"value", 16, 32, true, detail::smin(32), detail::smax(32), ""}}},
     "A parameter's value (param 0: the parameters were saved)"},
    {"SaveParams",
     Cmd::save_params,
     Sender::host,
     0,
     false,
     false,
     0,
     {},
     "Store the parameters; answered by ParamValue param 0"},
    {"Status",
     Cmd::status,
     Sender::node,
     8,
     false,
     true,
     3,
     {{{"position_um", 0, 24, true, detail::smin(24), detail::smax(24), "um"},
       {"target_um", 24, 24, true, detail::smin(24), detail::smax(24), "um"},
       {"duty_pct_x100", 48, 16, true, -10'000, 10'000, "0.01%"}}},
     "Every status_ms (0: off, the default), and once per remote frame: the estimate, the target, the duty"},
    {"Calibrate",
     Cmd::calibrate,
     Sender::host,
     6,
     false,
     false,
     3,
     {{{"duty_pct_x100", 0, 16, true, -10'000, 10'000, "0.01%"},
       {"doublet_ticks", 16, 16, false, 1, detail::umax(16), "ticks"},
       {"samples", 32, 16, false, 1, detail::umax(16), ""}}},
     "From rest: a doublet (duty_pct_x100 for doublet_ticks ticks, then its negative as long, then the "
     "duty that held the coil before), and the coil current recorded for samples ticks from its first"},
    {"RecordRead",
     Cmd::record_read,
     Sender::host,
     3,
     false,
     false,
     2,
     {{{"index", 0, 16, false, 0, detail::umax(16), ""}, {"frames", 16, 8, false, 1, kMaxRecordFrames, ""}}},
     "Asks for the recording from sample index: RecordData frames of 3 samples each, at most frames of "
     "them, up to the samples recorded when it came"},
    {"RecordData",
     Cmd::record_data,
     Sender::node,
     8,
     false,
     false,
     4,
     {{{"index", 0, 16, false, 0, detail::umax(16), ""},
       {"code0", 16, 16, false, 0, detail::umax(16), ""},
       {"code1", 32, 16, false, 0, detail::umax(16), ""},
       {"code2", 48, 16, false, 0, detail::umax(16), ""}}},
     "Samples index, index + 1 and index + 2 of the recording, as current-sense codes (RecordScale "
     "converts them); a code past the samples recorded when the RecordRead came is 0"},
    {"RecordInfo",
     Cmd::record_info,
     Sender::node,
     7,
     false,
     true,
     4,
     {{{"state", 0, 8, false, 0, 4, "", kRecordStateNames},
       {"count", 8, 16, false, 0, detail::umax(16), ""},
       {"samples", 24, 16, false, 0, detail::umax(16), ""},
       {"capacity", 40, 16, false, 1, detail::umax(16), ""}}},
     "The latest recording: its state, the samples recorded so far (0..count-1 can be read), the samples "
     "Calibrate asked for, and the most the node records"},
    {"RecordExcitation",
     Cmd::record_excitation,
     Sender::node,
     8,
     false,
     true,
     4,
     {{{"duty_pct_x100", 0, 16, true, -10'000, 10'000, "0.01%"},
       {"doublet_ticks", 16, 16, false, 0, detail::umax(16), "ticks"},
       {"held_pct_x100", 32, 16, true, -10'000, 10'000, "0.01%"},
       {"tick_us", 48, 16, false, 20, 1000, "us"}}},
     "The latest recording's excitation: the doublet's duty and ticks (0 before the first Calibrate), the "
     "duty held before and after it, and the tick the node runs"},
    {"RecordScale",
     Cmd::record_scale,
     Sender::node,
     7,
     false,
     true,
     3,
     {{{"adc_bits", 0, 8, false, 8, 16, "bits"},
       {"zero_code", 8, 16, false, 0, detail::umax(16), ""},
       {"span_ma", 24, 32, false, 1, detail::smax(32), "mA"}}},
     "The current sense's scale: current = (code - zero_code) x span_ma / 2^adc_bits mA"},
    {"Curve",
     Cmd::curve,
     Sender::host,
     8,
     false,
     false,
     4,
     {{{"index", 0, 4, false, 0, kMaxCurvePoints - 1, ""},
       {"count", 4, 5, false, 0, kMaxCurvePoints, ""},
       {"duty_q16", 9, 18, true, -65'536, 65'536, "1/65536"},
       {"rest_nm", 27, 31, true, -kMaxCurveRestNm, kMaxCurveRestNm, "nm"}}},
     "One point of the static curve, index 0..count-1 in order (count 2..16): the rest position held by "
     "duty_q16; installed from rest once complete; index 0 count 0 clears the table (the linear gain)"},
    {"CurveInfo",
     Cmd::curve_info,
     Sender::node,
     4,
     false,
     true,
     3,
     {{{"count", 0, 8, false, 0, kMaxCurvePoints, ""},
       {"checksum", 8, 16, false, 0, detail::umax(16), ""},
       {"pending", 24, 1, false, 0, 1, ""}}},
     "The static curve installed: its points (0: none, the model's linear gain), the CRC-16 of them, and "
     "whether an upload's table is still being taken"},
}};

constexpr const Message* message_of(std::uint8_t cmd) {
  for (const Message& m : kMessages)
    if (static_cast<std::uint8_t>(m.cmd) == cmd) return &m;
  return nullptr;
}
constexpr const Message& message_of(Cmd cmd) { return *message_of(static_cast<std::uint8_t>(cmd)); }

using Values = std::array<std::int64_t, kMaxSignals>;

// The raw little-endian payload as one 64-bit word, and back.
constexpr std::uint64_t payload_word(const CanFrame& f) {
  std::uint64_t w = 0;
  for (unsigned i = 8; i-- > 0;) w = (w << 8) | f.data[i];
  return w;
}

// One signal's value from a payload word (sign-extended when signed).
constexpr std::int64_t get_signal(std::uint64_t word, const Signal& s) {
  const std::uint64_t mask = (std::uint64_t{1} << s.bits) - 1;
  const std::uint64_t raw = fx::shr64(word, s.start) & mask;
  if (s.is_signed && (raw >> (s.bits - 1)) != 0) return static_cast<std::int64_t>(raw | ~mask);
  return static_cast<std::int64_t>(raw);
}
// Puts a value into a payload word (its low `bits` bits).
constexpr std::uint64_t put_signal(std::uint64_t word, const Signal& s, std::int64_t v) {
  const std::uint64_t mask = (std::uint64_t{1} << s.bits) - 1;
  return word | fx::shl64(static_cast<std::uint64_t>(v) & mask, s.start);
}

// The frame of `m` for `node` with the values (clipped to their bits; the caller keeps them in
// range).
constexpr CanFrame pack(const Message& m, std::uint8_t node, const Values& v) {
  CanFrame f;
  f.id = frame_id(node, m.cmd);
  f.len = m.len;
  std::uint64_t w = 0;
  for (unsigned i = 0; i < m.signal_count; ++i) w = put_signal(w, m.signals[i], v[i]);
  for (unsigned i = 0; i < m.len; ++i) f.data[i] = static_cast<std::uint8_t>(w >> (8 * i));
  return f;
}

// The values of `f` read as `m`: wrong_length unless the length is exactly m.len; out_of_range
// (the index of the signal in `bad`) when a value lies outside its range.
struct Unpacked {
  Reason reason = Reason::none;
  std::uint8_t bad = 0;
  Values values{};
};
constexpr Unpacked unpack(const Message& m, const CanFrame& f) {
  Unpacked u;
  if (f.len != m.len) {
    u.reason = Reason::wrong_length;
    return u;
  }
  const std::uint64_t w = payload_word(f);
  for (unsigned i = 0; i < m.signal_count; ++i) {
    const std::int64_t v = get_signal(w, m.signals[i]);
    u.values[i] = v;
    if (u.reason == Reason::none && (v < m.signals[i].min || v > m.signals[i].max)) {
      u.reason = Reason::out_of_range;
      u.bad = static_cast<std::uint8_t>(i);
    }
  }
  return u;
}

// The typed messages. Each names its command; to_values/from_values list its signals in the
// table's order (a test checks every one round-trips through the table).
struct Heartbeat {
  static constexpr Cmd kCmd = Cmd::heartbeat;
  NodeState state = NodeState::safe;
  FaultCode fault = FaultCode::none;
  bool move_done = false;
  std::uint8_t seq = 0;
  constexpr Values to_values() const {
    return {static_cast<std::int64_t>(state), static_cast<std::int64_t>(fault), move_done ? 1 : 0, seq};
  }
  static constexpr Heartbeat from_values(const Values& v) {
    return {static_cast<NodeState>(v[0]), static_cast<FaultCode>(v[1]), v[2] != 0,
            static_cast<std::uint8_t>(v[3])};
  }
};
struct Estop {
  static constexpr Cmd kCmd = Cmd::estop;
  constexpr Values to_values() const { return {}; }
  static constexpr Estop from_values(const Values&) { return {}; }
};
struct Error {
  static constexpr Cmd kCmd = Cmd::error;
  std::uint8_t command = 0;
  Reason reason = Reason::none;
  std::uint16_t detail = 0;
  constexpr Values to_values() const { return {command, static_cast<std::int64_t>(reason), detail}; }
  static constexpr Error from_values(const Values& v) {
    return {static_cast<std::uint8_t>(v[0]), static_cast<Reason>(v[1]), static_cast<std::uint16_t>(v[2])};
  }
};
struct Move {
  static constexpr Cmd kCmd = Cmd::move;
  std::int32_t target_um = 0;
  std::uint8_t profile = 0;           // kProfileNames
  std::uint8_t robust_omega_pct = 0;  // the robust profile's uncertainty (0 for the other kinds)
  std::uint8_t robust_zeta_pct = 0;
  constexpr Values to_values() const { return {target_um, profile, robust_omega_pct, robust_zeta_pct}; }
  static constexpr Move from_values(const Values& v) {
    return {static_cast<std::int32_t>(v[0]), static_cast<std::uint8_t>(v[1]), static_cast<std::uint8_t>(v[2]),
            static_cast<std::uint8_t>(v[3])};
  }
};
struct PaperTimes {
  static constexpr Cmd kCmd = Cmd::paper_times;
  std::uint32_t t1_us = 0, t2_us = 0, t3_us = 0;
  constexpr Values to_values() const { return {t1_us, t2_us, t3_us}; }
  static constexpr PaperTimes from_values(const Values& v) {
    return {static_cast<std::uint32_t>(v[0]), static_cast<std::uint32_t>(v[1]),
            static_cast<std::uint32_t>(v[2])};
  }
};
struct Stages {
  static constexpr Cmd kCmd = Cmd::stages;
  std::uint8_t index = 0;
  std::uint8_t count = 1;
  std::int16_t duty_pct_x100 = 0;
  std::uint32_t duration_us = 0;
  constexpr Values to_values() const { return {index, count, duty_pct_x100, duration_us}; }
  static constexpr Stages from_values(const Values& v) {
    return {static_cast<std::uint8_t>(v[0]), static_cast<std::uint8_t>(v[1]), static_cast<std::int16_t>(v[2]),
            static_cast<std::uint32_t>(v[3])};
  }
};
struct Stop {
  static constexpr Cmd kCmd = Cmd::stop;
  constexpr Values to_values() const { return {}; }
  static constexpr Stop from_values(const Values&) { return {}; }
};
struct ClearFault {
  static constexpr Cmd kCmd = Cmd::clear_fault;
  constexpr Values to_values() const { return {}; }
  static constexpr ClearFault from_values(const Values&) { return {}; }
};
struct GetParam {
  static constexpr Cmd kCmd = Cmd::get_param;
  std::uint16_t param = 0;
  constexpr Values to_values() const { return {param}; }
  static constexpr GetParam from_values(const Values& v) { return {static_cast<std::uint16_t>(v[0])}; }
};
struct SetParam {
  static constexpr Cmd kCmd = Cmd::set_param;
  std::uint16_t param = 0;
  std::int32_t value = 0;
  constexpr Values to_values() const { return {param, value}; }
  static constexpr SetParam from_values(const Values& v) {
    return {static_cast<std::uint16_t>(v[0]), static_cast<std::int32_t>(v[1])};
  }
};
struct ParamValue {
  static constexpr Cmd kCmd = Cmd::param_value;
  std::uint16_t param = 0;
  std::int32_t value = 0;
  constexpr Values to_values() const { return {param, value}; }
  static constexpr ParamValue from_values(const Values& v) {
    return {static_cast<std::uint16_t>(v[0]), static_cast<std::int32_t>(v[1])};
  }
};
struct SaveParams {
  static constexpr Cmd kCmd = Cmd::save_params;
  constexpr Values to_values() const { return {}; }
  static constexpr SaveParams from_values(const Values&) { return {}; }
};
struct Status {
  static constexpr Cmd kCmd = Cmd::status;
  std::int32_t position_um = 0;  // |x| < 2^30 nm: always fits the 24 bits
  std::int32_t target_um = 0;
  std::int16_t duty_pct_x100 = 0;
  constexpr Values to_values() const { return {position_um, target_um, duty_pct_x100}; }
  static constexpr Status from_values(const Values& v) {
    return {static_cast<std::int32_t>(v[0]), static_cast<std::int32_t>(v[1]),
            static_cast<std::int16_t>(v[2])};
  }
};
struct Calibrate {
  static constexpr Cmd kCmd = Cmd::calibrate;
  std::int16_t duty_pct_x100 = 0;   // D: +D, then -D
  std::uint16_t doublet_ticks = 1;  // T: each half of the doublet
  std::uint16_t samples = 1;        // N: ticks recorded from the doublet's first
  constexpr Values to_values() const { return {duty_pct_x100, doublet_ticks, samples}; }
  static constexpr Calibrate from_values(const Values& v) {
    return {static_cast<std::int16_t>(v[0]), static_cast<std::uint16_t>(v[1]),
            static_cast<std::uint16_t>(v[2])};
  }
};
struct RecordRead {
  static constexpr Cmd kCmd = Cmd::record_read;
  std::uint16_t index = 0;
  std::uint8_t frames = 1;
  constexpr Values to_values() const { return {index, frames}; }
  static constexpr RecordRead from_values(const Values& v) {
    return {static_cast<std::uint16_t>(v[0]), static_cast<std::uint8_t>(v[1])};
  }
};
struct RecordData {
  static constexpr Cmd kCmd = Cmd::record_data;
  std::uint16_t index = 0;
  std::array<std::uint16_t, kRecordCodesPerFrame> codes{};
  constexpr Values to_values() const { return {index, codes[0], codes[1], codes[2]}; }
  static constexpr RecordData from_values(const Values& v) {
    return {static_cast<std::uint16_t>(v[0]),
            {static_cast<std::uint16_t>(v[1]), static_cast<std::uint16_t>(v[2]),
             static_cast<std::uint16_t>(v[3])}};
  }
};
struct RecordInfo {
  static constexpr Cmd kCmd = Cmd::record_info;
  RecordState state = RecordState::none;
  std::uint16_t count = 0;
  std::uint16_t samples = 0;
  std::uint16_t capacity = 1;
  constexpr Values to_values() const { return {static_cast<std::int64_t>(state), count, samples, capacity}; }
  static constexpr RecordInfo from_values(const Values& v) {
    return {static_cast<RecordState>(v[0]), static_cast<std::uint16_t>(v[1]),
            static_cast<std::uint16_t>(v[2]), static_cast<std::uint16_t>(v[3])};
  }
};
struct RecordExcitation {
  static constexpr Cmd kCmd = Cmd::record_excitation;
  std::int16_t duty_pct_x100 = 0;
  std::uint16_t doublet_ticks = 0;
  std::int16_t held_pct_x100 = 0;
  std::uint16_t tick_us = 100;
  constexpr Values to_values() const { return {duty_pct_x100, doublet_ticks, held_pct_x100, tick_us}; }
  static constexpr RecordExcitation from_values(const Values& v) {
    return {static_cast<std::int16_t>(v[0]), static_cast<std::uint16_t>(v[1]),
            static_cast<std::int16_t>(v[2]), static_cast<std::uint16_t>(v[3])};
  }
};
struct RecordScale {
  static constexpr Cmd kCmd = Cmd::record_scale;
  std::uint8_t adc_bits = 12;
  std::uint16_t zero_code = 2048;
  std::uint32_t span_ma = 8192;
  constexpr Values to_values() const { return {adc_bits, zero_code, span_ma}; }
  static constexpr RecordScale from_values(const Values& v) {
    return {static_cast<std::uint8_t>(v[0]), static_cast<std::uint16_t>(v[1]),
            static_cast<std::uint32_t>(v[2])};
  }
};

struct CurveEntry {  // the Curve message (ldm::Curve is the table it fills)
  static constexpr Cmd kCmd = Cmd::curve;
  std::uint8_t index = 0;
  std::uint8_t count = 2;
  std::int32_t duty_q16 = 0;
  std::int32_t rest_nm = 0;
  constexpr Values to_values() const { return {index, count, duty_q16, rest_nm}; }
  static constexpr CurveEntry from_values(const Values& v) {
    return {static_cast<std::uint8_t>(v[0]), static_cast<std::uint8_t>(v[1]), static_cast<std::int32_t>(v[2]),
            static_cast<std::int32_t>(v[3])};
  }
};
struct CurveInfo {
  static constexpr Cmd kCmd = Cmd::curve_info;
  std::uint8_t count = 0;
  std::uint16_t checksum = 0xFFFF;
  bool pending = false;
  constexpr Values to_values() const { return {count, checksum, pending ? 1 : 0}; }
  static constexpr CurveInfo from_values(const Values& v) {
    return {static_cast<std::uint8_t>(v[0]), static_cast<std::uint16_t>(v[1]), v[2] != 0};
  }
};

namespace detail {
// The typed path: each signal's layout is a constant of the template, so the shifts and masks
// fold into the code and no table (nor any name) reaches an image.
// (Constant shifts here: the compiler emits them inline.)
template <Cmd C, std::size_t I>
constexpr std::uint64_t put(std::int64_t v) {
  constexpr Signal s = message_of(C).signals[I];
  constexpr std::uint64_t mask = (std::uint64_t{1} << s.bits) - 1;
  return (static_cast<std::uint64_t>(v) & mask) << s.start;
}
template <Cmd C, std::size_t I>
constexpr std::int64_t get(std::uint64_t w) {
  constexpr Signal s = message_of(C).signals[I];
  constexpr std::uint64_t mask = (std::uint64_t{1} << s.bits) - 1;
  const std::uint64_t raw = (w >> s.start) & mask;
  if (s.is_signed && (raw >> (s.bits - 1)) != 0) return static_cast<std::int64_t>(raw | ~mask);
  return static_cast<std::int64_t>(raw);
}
template <Cmd C, std::size_t I>
constexpr bool in_range(std::int64_t v) {
  constexpr Signal s = message_of(C).signals[I];
  return v >= s.min && v <= s.max;
}
template <Cmd C, std::size_t... I>
constexpr std::uint64_t pack_word(const Values& v, std::index_sequence<I...>) {
  (void)v;
  return (std::uint64_t{0} | ... | put<C, I>(v[I]));
}
template <Cmd C, std::size_t... I>
constexpr void unpack_word(std::uint64_t w, Values& v, std::uint8_t& bad, std::index_sequence<I...>) {
  (void)w;  // (a message without signals)
  ((v[I] = get<C, I>(w)), ...);
  bad = kMaxSignals;
  ((bad == kMaxSignals && !in_range<C, I>(v[I]) ? (bad = static_cast<std::uint8_t>(I), 0) : 0), ...);
}
}  // namespace detail

// The frame of a typed message for `node`.
template <class T>
constexpr CanFrame encode(std::uint8_t node, const T& msg) {
  constexpr Message m = message_of(T::kCmd);
  CanFrame f;
  f.id = frame_id(node, T::kCmd);
  f.len = m.len;
  const std::uint64_t w =
      detail::pack_word<T::kCmd>(msg.to_values(), std::make_index_sequence<m.signal_count>{});
  for (unsigned i = 0; i < m.len; ++i) f.data[i] = static_cast<std::uint8_t>(w >> (8 * i));
  return f;
}

// A typed message from a frame whose command is T's (the caller dispatched on command_of()):
// wrong_length or out_of_range (with the signal's index) when it is not a valid one. The same
// checks as unpack() (a test holds the two equal).
template <class T>
struct Decoded {
  Reason reason = Reason::none;
  std::uint8_t bad = 0;
  T msg{};
  constexpr bool ok() const { return reason == Reason::none; }
};
template <class T>
constexpr Decoded<T> decode(const CanFrame& f) {
  constexpr Message m = message_of(T::kCmd);
  Decoded<T> d;
  if (f.len != m.len) {
    d.reason = Reason::wrong_length;
    return d;
  }
  Values v{};
  std::uint8_t bad = kMaxSignals;
  detail::unpack_word<T::kCmd>(payload_word(f), v, bad, std::make_index_sequence<m.signal_count>{});
  if (bad != kMaxSignals) {
    d.reason = Reason::out_of_range;
    d.bad = bad;
    return d;
  }
  d.msg = T::from_values(v);
  return d;
}

// A parameter's range and when it applies, by number, without the table: false for a number
// that names none (param 0 included).
struct ParamLimits {
  Param id{};
  std::int32_t min = 0;
  std::int32_t max = 0;
  bool applies_now = false;
};
namespace detail {
template <std::size_t... I>
constexpr bool param_limits(std::uint16_t id, ParamLimits& out, std::index_sequence<I...>) {
  return (
      (id == static_cast<std::uint16_t>(kParams[I].id)
           ? (out = ParamLimits{kParams[I].id, kParams[I].min, kParams[I].max, kParams[I].applies_now}, true)
           : false) ||
      ...);
}
}  // namespace detail
constexpr bool param_limits(std::uint16_t id, ParamLimits& out) {
  return detail::param_limits(id, out, std::make_index_sequence<kParams.size()>{});
}

}  // namespace ldm::can
