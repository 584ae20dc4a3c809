// ldmctl's command line: CLI11 collects the arguments as text, and the checks below turn them
// into a Request in the protocol's units, every value checked against the protocol's table
// (can_protocol.hpp) before anything is sent, or into the one-line message that says what is
// wrong (exit status 2).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ldm/can_protocol.hpp"

namespace ldm::ctl {

enum class Op { move, stages, stop, estop, clear, get, set, save, status, monitor, scan, calibrate, curve };

const char* op_name(Op op);

struct Request {
  Op op = Op::status;
  // The bus: a SocketCAN interface, an SLCAN adapter on a serial line, or a daemon's Unix socket
  // carrying the same frames (exactly one is set).
  std::string interface;
  std::string serial;
  std::string socket;
  unsigned baud = 115200;
  unsigned bitrate_kbit = 500;
  std::uint8_t node = 1;    // 0: the broadcast (estop, stop, clear)
  bool node_given = false;  // monitor: only this node's frames (and the broadcast's)
  bool wait = false;
  bool json = false;
  double timeout_s = 5.0;

  // move
  can::Move move{};
  bool send_times = false;  // a PaperTimes first
  can::PaperTimes times{};
  // stages
  std::vector<can::Stages> stages;
  // get, set
  std::uint16_t param = 0;
  const can::ParamInfo* param_info = nullptr;  // null: a number the table does not know
  std::int32_t value = 0;
  // monitor
  long count = 0;           // 0: no limit
  double duration_s = 0.0;  // 0: no limit
  // scan
  int scan_timeout_ms = 500;
  // calibrate: the doublet and the recording in the user's units (the node's tick turns them into
  // ticks), the CSV, and the identification's supply (none: record only, nothing identified).
  std::optional<std::int32_t> duty_pct_x100;  // none: 40 %, or just under the node's limit
  double doublet_ms = 20.0;
  double record_ms = 400.0;
  std::string csv;  // empty: none
  std::optional<double> supply_v;
  bool upload = true;  // set omega_urad_s and zeta_ppm to the fit's
  bool save = true;    // then SaveParams
  // curve: the table's points as the firmware holds them (Q16 duty, nm; empty: clear the table)
  std::vector<CurvePoint> curve;
  // curve --show: only read the node's table (its count and checksum); with a table, compare.
  bool curve_show = false;
  bool curve_compare = false;
};

struct Parsed {
  bool run = false;     // false: print `text` and exit with `exit_status`
  int exit_status = 0;  // 0 with `text` for stdout (--help), 2 with the message for stderr
  std::string text;
  Request request;
};

Parsed parse(int argc, const char* const* argv);

// The name of a parameter, or its number when the table has no name for it.
std::string param_label(std::uint16_t param, const can::ParamInfo* info);

}  // namespace ldm::ctl
