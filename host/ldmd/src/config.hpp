// ldmd's configuration file (TOML): the board's wiring (GPIO chip and lines, PWM), the bridge
// style, the calibration, the tick, the command transports (CAN interface, Unix socket) and the
// parameter file. Every key, its unit and its default are in host/ldmd/ldmd.example.toml, which
// the tests load, so the documented example is a valid configuration.
//
// Reading checks everything that can be checked without the hardware: a TOML syntax error, an
// unknown table or key, a value of the wrong type or outside its range, a missing key that is
// required: one message "FILE: line N: KEY: why" (the first problem only).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "ldm/curve.hpp"

namespace ldm::ldmd {

// A GPIO line: a chip (label, name, path or number) and a line (name or offset).
struct LineConfig {
  std::string chip;
  std::string line;
  bool given() const { return !chip.empty(); }
};

// What sets a duty: a kernel PWM channel (sysfs), or a GPIO line switched by the tick thread.
struct DutyOutputConfig {
  enum class Kind { sysfs, software } kind = Kind::sysfs;
  // sysfs
  std::string pwm_chip;  // "pwmchip0" or "0"
  unsigned channel = 0;
  std::uint32_t period_ns = 50'000;  // 20 kHz
  // software
  LineConfig line;
};

struct BridgeConfig {
  enum class Style { pwm_dir, in1_in2 } style = Style::pwm_dir;
  enum class Decay { slow, fast } decay = Decay::slow;  // in1_in2 only
  DutyOutputConfig pwm;                                 // pwm_dir
  LineConfig direction;                                 // pwm_dir
  DutyOutputConfig in1, in2;                            // in1_in2
  LineConfig enable;                                    // optional: the driver's enable / nSLEEP line
  std::string pwm_root = "/sys/class/pwm";
};

struct ModelConfig {
  std::string plant_file;  // an ldm-sim plant file: the calibration derived from it
  std::optional<double> omega_rad_s, zeta, gain_mm_per_duty;
  std::optional<double> duty_limit_pct;  // default: the paper's 57.97
  // `curve = [[DUTY_PCT, MM], ...]`: the firmware's static curve (AppConfig::curve), 2..16
  // points, duties rounded to Q16 and rests to whole nm, checked as the firmware's make_curve
  // checks it (ldm::sim::curve_for). None: the model's linear gain.
  std::optional<Curve> curve;
};

struct DaemonConfig {
  std::string path;  // the file it came from
  std::string consumer = "ldmd";
  BridgeConfig bridge;
  ModelConfig model;
  std::uint32_t tick_us = 100;
  int priority = 40;          // SCHED_FIFO priority of the tick thread; 0: normal scheduling
  std::string can_interface;  // empty: none
  std::string socket_path;    // empty: none
  unsigned socket_mode = 0660;
  int node_id = 1;
  std::string params_file;  // empty: SaveParams fails
  std::optional<int> watchdog_ms, heartbeat_ms, status_ms;
};

// Reads and checks `path`. Returns the message on failure.
std::optional<std::string> read_config(const std::string& path, DaemonConfig& out);
// The same from text (tests); `name` stands for the file in messages.
std::optional<std::string> parse_config(const std::string& text, const std::string& name, DaemonConfig& out);

}  // namespace ldm::ldmd
