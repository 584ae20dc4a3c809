// ldmd: the driver on a Linux single-board computer. The firmware's application and CAN node
// (ldm::App and ldm::can::Node, unchanged: the code a board runs) on the Linux H-bridge backend
// (GPIO lines through libgpiod, PWM through sysfs or a software PWM), in real time, commanded
// over SocketCAN and/or a Unix socket carrying the same frames (ldmctl --socket).
//
// Threads: the tick thread (runtime::TickLoop: absolute deadlines, SCHED_FIFO when permitted,
// app.on_tick() and the software PWM's edges); the main thread: the ports, the App's main loop
// (planning) and the node's (runtime::run_node_loop).
//
// Safety: the bridge is built off (enable low, duties 0) and only the App enables it; SIGTERM,
// SIGINT, a tick failure, the CAN interface gone, an exception: the tick thread stops, the
// bridge is disabled (App::trip), then every line is released and the PWM channels disabled and
// unexported (destructors). A SIGKILL skips all that: the kernel releases the GPIO lines (what
// the pins do then is the board's: README, boards/raspberry-pi-*), a sysfs PWM keeps its last
// duty (so wire the driver's enable line, whose release turns the driver off).
#include <signal.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <new>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "board.hpp"
#include "config.hpp"
#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/hal/linux/gpio.hpp"
#include "ldm/hal/linux/linux_bridge.hpp"
#include "ldm/hal/linux/pwm_sysfs.hpp"
#include "ldm/hal/linux/socketcan.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/node/param_file.hpp"
#include "ldm/runtime/frame_socket.hpp"
#include "ldm/runtime/node_loop.hpp"
#include "ldm/runtime/pi_mutex.hpp"
#include "ldm/runtime/stop_signals.hpp"
#include "ldm/runtime/tick_loop.hpp"
#include "ldm/sim/runner.hpp"
#include "plant_file.hpp"

namespace {

using namespace ldm;
using hal::linux_gpio::LinuxBridge;

using ldmd::Board;
using ldmd::DaemonApp;
using ldmd::tick_board;

const char* fault_name(Fault f) {
  const char* n = can::name_of(can::kFaultNames, static_cast<std::int64_t>(f));
  return n != nullptr ? n : "unknown";
}

struct Options {
  std::string config;
  bool check = false;
  bool quiet = false;
  std::optional<double> duration_s;
  std::string trace_out;
};

constexpr const char* kFooter = R"(
The configuration (TOML) names the hardware (GPIO chip and lines, PWM chip and channel or a
software PWM line, the bridge style), the calibration, the tick, the CAN interface and node id,
the Unix socket and the parameter file; every key is in host/ldmd/ldmd.example.toml; boards'
configurations are in boards/raspberry-pi-4/, boards/raspberry-pi-5/ and boards/qemu-x86_64/. Parameters saved over CAN (SaveParams) go to [params] file
atomically (FILE.tmp, fsync, rename) and override the configuration's values at the next start.
--check: read the configuration, open every line, PWM channel, CAN interface and the socket's
  directory, print what was found, release it all and exit (0 when all is well).
Real time: SCHED_FIFO at [tick] priority and mlockall; without the permission a warning, and the
  ticks run at normal priority (late ticks counted). The tick loop's wake latency (p50, p99,
  p99.9, max) is printed at exit and on SIGUSR1.
Move profile 5 (robust): planned here from rest (host/robust's LP, on a worker thread at nice
  10: tens of ms to about a second, the ticks and the bus run on meanwhile), then played as a
  staged profile; one line per plan on stderr.
SIGTERM, SIGINT: bridge off, lines released, PWM disabled, a summary line, exit 0.
Exit status: 0 stopped by a signal or --duration-s, or --check passed; 1 the hardware or the
  system refused (a chip, line or PWM missing or busy, no permission, the CAN interface gone);
  2 bad input (flags, the configuration, a calibration outside the firmware's range).
Examples:
  ldmd --config /etc/ldmd/ldmd.toml
  ldmd --config /etc/ldmd/ldmd.toml --check)";

// -1: run; else the exit status (help printed, or the error).
int parse(int argc, char** argv, Options& o) {
  CLI::App app{"ldmd: the LDM driver daemon for a Linux single-board computer (GPIO, PWM, CAN).", "ldmd"};
  app.set_version_flag("--version", LDM_VERSION);
  app.footer(kFooter);
  app.add_option("--config", o.config, "the configuration file (TOML)")->type_name("FILE")->required();
  app.add_flag("--check", o.check, "check the configuration and the hardware, then exit");
  app.add_flag("--quiet", o.quiet, "print nothing at start");
  std::string duration;
  CLI::Option* d =
      app.add_option("--duration-s", duration, "run this long, then stop as on SIGTERM")->type_name("S");
  app.add_option("--trace-out", o.trace_out, "write every write to the bridge's outputs at exit (tests)")
      ->type_name("FILE");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::fputs(app.help().c_str(), stdout);
    return 0;
  } catch (const CLI::CallForVersion& e) {
    std::printf("%s\n", e.what());
    return 0;
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "ldmd: %s (ldmd --help)\n", e.what());
    return 2;
  }
  if (d->count() > 0) {
    char* end = nullptr;
    const double v = std::strtod(duration.c_str(), &end);
    if (end == duration.c_str() || *end != '\0' || !(v > 0 && v <= 1e7)) {
      std::fprintf(stderr, "ldmd: --duration-s: must be a number of seconds in (0, 1e7] (got '%s')\n",
                   duration.c_str());
      return 2;
    }
    o.duration_s = v;
  }
  return -1;
}

// The node's parameters: the configuration's, then what the parameter file saved over them.
struct Params {
  can::NodeParams p;
  std::string calibration_from;
  bool file_found = false;
  std::optional<Curve> saved_curve;  // the static curve SaveParams stored in [params] file
  bool saved_clear = false;          // or the clear of [model] curve it stored
};

int bad_input(const std::string& message) {
  std::fprintf(stderr, "ldmd: %s\n", message.c_str());
  return 2;
}

std::optional<int> make_params(const ldmd::DaemonConfig& c, node::ParamFile& store, Params& out) {
  can::NodeParams& p = out.p;
  p.node_id = c.node_id;
  p.tick_us = static_cast<std::int32_t>(c.tick_us);
  if (c.watchdog_ms) p.watchdog_ms = *c.watchdog_ms;
  if (c.heartbeat_ms) p.heartbeat_ms = *c.heartbeat_ms;
  if (c.status_ms) p.status_ms = *c.status_ms;
  p.duty_limit_pct_x100 = static_cast<std::int32_t>(
      std::lround(c.model.duty_limit_pct.value_or(host::default_duty_max() * 100.0) * 100.0));
  if (c.model.omega_rad_s) {
    p.omega_urad_s = static_cast<std::int32_t>(std::lround(*c.model.omega_rad_s * 1e6));
    p.zeta_ppm = static_cast<std::int32_t>(std::lround(*c.model.zeta * 1e6));
    p.gain_nm_per_duty = static_cast<std::int32_t>(std::lround(*c.model.gain_mm_per_duty * 1e6));
    out.calibration_from = c.path + " [model]";
  } else {
    // A plant file, or the paper's plant: calibrated as ldm-sim calibrates its firmware model.
    host::PlantParams plant = host::default_plant();
    out.calibration_from = "the paper's plant (no [model] calibration given)";
    if (!c.model.plant_file.empty()) {
      if (auto bad = sim::cli::read_plant_file(c.model.plant_file, plant))
        return bad_input(c.path + ": model.plant: " + c.model.plant_file + ": " + *bad);
      out.calibration_from = c.model.plant_file;
    }
    ModelSpec derived;
    if (std::string bad = sim::model_spec_for(plant, c.tick_us * 1e-6, derived); !bad.empty())
      return bad_input(c.path + ": the plant is outside the firmware's model range: " + bad);
    p.omega_urad_s = static_cast<std::int32_t>(derived.omega_urad_s);
    p.zeta_ppm = static_cast<std::int32_t>(derived.zeta_ppm);
    p.gain_nm_per_duty = derived.gain_nm_per_duty;
  }
  node::ParamsGiven given;
  if (auto bad = store.load(p, given, out.file_found, &out.saved_curve, &out.saved_clear))
    return bad_input("[params] file " + *bad);
  if (given.has(can::Param::omega_urad_s) || given.has(can::Param::zeta_ppm) ||
      given.has(can::Param::gain_nm_per_duty))
    out.calibration_from = store.path() + " (saved over the configuration's)";
  for (const can::ParamInfo& info : can::kParams) {
    const std::int32_t v = p.get(info.id);
    if (v < info.min || v > info.max)
      return bad_input(std::string("parameter ") + info.name + " = " + std::to_string(v) + " is outside " +
                       std::to_string(info.min) + ".." + std::to_string(info.max) + " (" + c.path + ")");
  }
  return std::nullopt;
}

hal::linux_gpio::DutyOutput make_duty(const ldmd::DutyOutputConfig& d, const ldmd::DaemonConfig& c) {
  using hal::linux_gpio::DutyOutput;
  if (d.kind == ldmd::DutyOutputConfig::Kind::software)
    return DutyOutput::gpio(hal::linux_gpio::OutputLine({d.line.chip, d.line.line}, c.consumer, false));
  return DutyOutput::sysfs(
      std::make_unique<hal::linux_gpio::PwmSysfs>(c.bridge.pwm_root, d.pwm_chip, d.channel, d.period_ns));
}

std::unique_ptr<hal::linux_gpio::DigitalOutput> make_line(const ldmd::LineConfig& l,
                                                          const ldmd::DaemonConfig& c) {
  if (!l.given()) return nullptr;
  return std::make_unique<hal::linux_gpio::GpioOutput>(
      hal::linux_gpio::OutputLine({l.chip, l.line}, c.consumer, false));
}

// Every output requested, off. Throws std::runtime_error naming the first that failed (the ones
// requested before it are released by their destructors).
LinuxBridge make_bridge(const ldmd::DaemonConfig& c) {
  const ldmd::BridgeConfig& b = c.bridge;
  auto enable = make_line(b.enable, c);  // first: the driver is held off while the rest is set up
  if (b.style == ldmd::BridgeConfig::Style::pwm_dir) {
    auto dir = make_line(b.direction, c);
    return LinuxBridge::pwm_dir(make_duty(b.pwm, c), std::move(dir), std::move(enable));
  }
  auto in1 = make_duty(b.in1, c);
  auto in2 = make_duty(b.in2, c);
  return LinuxBridge::in1_in2(std::move(in1), std::move(in2),
                              b.decay == ldmd::BridgeConfig::Decay::fast ? hal::linux_gpio::Decay::fast
                                                                         : hal::linux_gpio::Decay::slow,
                              std::move(enable));
}

bool uses_sysfs_pwm(const ldmd::BridgeConfig& b) {
  using K = ldmd::DutyOutputConfig::Kind;
  return b.style == ldmd::BridgeConfig::Style::pwm_dir ? b.pwm.kind == K::sysfs
                                                       : (b.in1.kind == K::sysfs || b.in2.kind == K::sysfs);
}

// The bridge's output writes, kept for --trace-out (room reserved up front: the tick thread
// never allocates; past it the rest is counted, not kept).
struct TraceLog {
  std::vector<hal::linux_gpio::OutputEvent> events;
  std::uint64_t lost = 0;
};

const char* signal_name(hal::linux_gpio::OutputEvent::Signal s) {
  switch (s) {
    case hal::linux_gpio::OutputEvent::Signal::enable: return "enable";
    case hal::linux_gpio::OutputEvent::Signal::direction: return "direction";
    case hal::linux_gpio::OutputEvent::Signal::duty_a: return "duty_a";
    case hal::linux_gpio::OutputEvent::Signal::duty_b: return "duty_b";
  }
  return "unknown";
}

std::atomic<bool> g_report{false};
extern "C" void on_report_signal(int) { g_report.store(true, std::memory_order_relaxed); }

// "; static curve of N points (D..D %, X..X mm)", "; static curve: none (cleared and saved in FILE)",
// or nothing without one.
std::string curve_text(const ldmd::DaemonConfig& c, const Params& params) {
  if (!c.model.curve)
    return params.saved_clear ? "; static curve: none (cleared and saved in " + c.params_file + ")" : "";
  const Curve& t = *c.model.curve;
  const CurvePoint lo = t.point(0), hi = t.point(t.size() - 1);
  char text[160];
  std::snprintf(text, sizeof text, "; static curve of %zu points (%.4g..%.4g %% duty, %.4g..%.4g mm)",
                t.size(), lo.duty.q16() * 100.0 / Duty::kOne, hi.duty.q16() * 100.0 / Duty::kOne,
                lo.rest.nm() * 1e-6, hi.rest.nm() * 1e-6);
  return text;
}

int check(const ldmd::DaemonConfig& c, const Params& params) {
  // Each part is opened and released in turn; the first failure is the one line printed.
  try {
    {
      LinuxBridge bridge = make_bridge(c);
      if (!c.can_interface.empty()) hal::linux_can::SocketCan can{c.can_interface};
      std::printf("ldmd: %s: OK\n%s\n", c.path.c_str(), bridge.describe().c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ldmd: %s\n", e.what());
    return 1;
  }
  if (!c.socket_path.empty()) {
    const std::string dir = c.socket_path.find('/') == std::string::npos
                                ? std::string(".")
                                : c.socket_path.substr(0, std::max<std::size_t>(1, c.socket_path.rfind('/')));
    if (::access(dir.c_str(), W_OK | X_OK) != 0) {
      std::fprintf(stderr, "ldmd: %s: socket.path %s: its directory %s is not writable (%s)\n",
                   c.path.c_str(), c.socket_path.c_str(), dir.c_str(), std::strerror(errno));
      return 1;
    }
  }
  const can::NodeParams& p = params.p;
  std::printf(
      "  node %d, tick %d us, calibration from %s: w %.6g rad/s, zeta %.6g, %.6g mm per full duty, "
      "limit %.2f %%%s\n",
      p.node_id, p.tick_us, params.calibration_from.c_str(), p.omega_urad_s * 1e-6, p.zeta_ppm * 1e-6,
      p.gain_nm_per_duty * 1e-6, p.duty_limit_pct_x100 / 100.0, curve_text(c, params).c_str());
  std::printf("  commands: %s%s%s\n", c.can_interface.empty() ? "" : ("CAN " + c.can_interface).c_str(),
              (!c.can_interface.empty() && !c.socket_path.empty()) ? ", " : "",
              c.socket_path.empty() ? "" : ("socket " + c.socket_path).c_str());
  if (uses_sysfs_pwm(c.bridge) && !c.bridge.enable.given())
    std::printf(
        "  warning: a kernel PWM keeps its last duty if ldmd is killed (SIGKILL): wire the driver's "
        "enable line to a GPIO with a pull-down and give it as [bridge] enable\n");
  return 0;
}

int run(const Options& o) {
  ldmd::DaemonConfig c;
  if (auto bad = ldmd::read_config(o.config, c)) return bad_input(*bad);
  node::ParamFile store{c.params_file, stderr, "ldmd"};
  Params params;
  if (auto status = make_params(c, store, params)) return *status;
  // A saved curve (or its clear) takes precedence over [model] curve, as the saved parameters over
  // the config's; a save with no table records the clear when [model] curve gives one.
  store.set_configured_curve(c.model.curve.has_value());
  if (params.saved_curve || params.saved_clear) c.model.curve = params.saved_curve;
  const can::NodeParams& p = params.p;
  const auto model = node::model_for(p);
  if (!model.ok()) return bad_input(node::model_error_text(p, model.error()));
  if (o.check) return check(c, params);

  std::unique_ptr<Board> board;
  std::unique_ptr<hal::linux_can::SocketCan> can;
  std::unique_ptr<runtime::FrameServer> socket;
  TraceLog trace;
  try {
    LinuxBridge bridge = make_bridge(c);
    if (!o.trace_out.empty()) {
      trace.events.reserve(1 << 16);
      bridge.set_event_hook([&trace](const hal::linux_gpio::OutputEvent& e) {
        if (trace.events.size() < trace.events.capacity())
          trace.events.push_back(e);
        else
          ++trace.lost;
      });
    }
    if (!c.can_interface.empty())
      can = std::make_unique<hal::linux_can::SocketCan>(
          c.can_interface, hal::linux_can::node_filters(static_cast<std::uint8_t>(p.node_id)));
    if (!c.socket_path.empty())
      socket = std::make_unique<runtime::FrameServer>(c.socket_path, 8, c.socket_mode);
    const AppConfig config{Duty::from_centi_pct(p.duty_limit_pct_x100),
                           ticks_covering(kPlanDeadlineUs, static_cast<std::uint32_t>(p.tick_us)), Ticks{0}};
    board = std::make_unique<Board>(std::move(bridge), model.value(), config, p, store, c.model.curve);
    // One line per robust plan (from the planner's worker thread).
    board->node->robust_planner().set_log(
        [](const std::string& line) { std::fprintf(stderr, "ldmd: %s\n", line.c_str()); });
  } catch (const std::runtime_error& e) {
    std::fprintf(stderr, "ldmd: %s\n", e.what());
    return 1;
  }
  runtime::NodePort port{can.get(), socket.get()};
  if (!o.quiet) {
    std::printf("ldmd: node %d on %s, tick %d us (%s)\n%s\n", p.node_id, port.name().c_str(), p.tick_us,
                c.path.c_str(), board->bridge.describe().c_str());
    std::printf(
        "  calibration from %s: w %.6g rad/s, zeta %.6g, %.6g mm per full duty%s; limit %.2f %%; heartbeat "
        "%d ms, watchdog %s; params %s\n",
        params.calibration_from.c_str(), p.omega_urad_s * 1e-6, p.zeta_ppm * 1e-6, p.gain_nm_per_duty * 1e-6,
        curve_text(c, params).c_str(), p.duty_limit_pct_x100 / 100.0, p.heartbeat_ms,
        p.watchdog_ms == 0 ? "off" : (std::to_string(p.watchdog_ms) + " ms").c_str(),
        c.params_file.empty() ? "none (SaveParams fails)" : c.params_file.c_str());
    std::fflush(stdout);
  }

  Board& b = *board;
  const std::int64_t tick_ns = std::int64_t{p.tick_us} * 1000;
  runtime::TickLoop ticks{static_cast<std::uint32_t>(p.tick_us),
                          [&b, tick_ns](std::int64_t) { return tick_board(b, tick_ns); }};
  // The tick thread first (it ends after the tick it is in), then the bridge off; the lines are
  // released when the board is destroyed. Also on an exception out of the main loop.
  struct Joiner {
    DaemonApp& app;
    runtime::TickLoop& ticks;
    bool stopped = false;
    void stop() {
      if (stopped) return;
      ticks.stop();
      app.trip(Fault::external);
      stopped = true;
    }
    ~Joiner() { stop(); }
  } joiner{b.app, ticks};
  if (c.priority > 0) {
    if (const std::string missing = ticks.make_real_time(c.priority); !missing.empty())
      std::fprintf(stderr,
                   "ldmd: warning: running without real-time guarantees (%s); ticks may be late under load "
                   "(run as root, or give the user rtprio and memlock limits: see the systemd unit)\n",
                   missing.c_str());
  }
  struct sigaction sa {};
  sa.sa_handler = on_report_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGUSR1, &sa, nullptr);

  const std::int64_t end_ns =
      o.duration_s ? runtime::monotonic_ns() + static_cast<std::int64_t>(std::llround(*o.duration_s * 1e9))
                   : INT64_MAX;
  ticks.go();
  // SIGUSR1 asks for the latency report while running.
  const runtime::LoopEnd end = runtime::run_node_loop(
      b.app, *b.node, port, ticks, runtime::stop_signal(), end_ns, "ldmd",
      [](const DaemonApp& a) { return fault_name(a.status().fault); },
      [&ticks] {
        if (g_report.load(std::memory_order_relaxed) && g_report.exchange(false))
          std::fprintf(stderr, "ldmd: tick loop: %s\n",
                       runtime::describe(ticks.latency(), ticks.counters()).c_str());
      });

  joiner.stop();
  const Fault fault = b.app.status().fault;
  const can::NodeCounters& nc = b.node->counters();
  std::string extra;
  if (socket)
    extra += "; socket: " + std::to_string(socket->malformed()) + " malformed records dropped, " +
             std::to_string(socket->missed()) + " frames a full client missed, " +
             std::to_string(socket->refused()) + " connections refused (over 8)";
  if (b.bridge.soft_pwm_failures() != 0)
    extra += "; software PWM edges failed " + std::to_string(b.bridge.soft_pwm_failures());
  std::fprintf(stderr,
               "ldmd: stopped (%s): bridge off (fault %s); tick loop: %s; frames received %llu, sent %llu, "
               "errors %u, tx dropped %u, rx overruns %u, watchdog trips %u%s\n",
               end.why, fault_name(fault), runtime::describe(ticks.latency(), ticks.counters()).c_str(),
               static_cast<unsigned long long>(port.received), static_cast<unsigned long long>(port.sent),
               nc.errors, nc.tx_dropped, nc.rx_overruns, nc.watchdog_trips, extra.c_str());
  int status = end.status;
  if (!o.trace_out.empty()) {
    std::ofstream out(o.trace_out, std::ios::trunc);
    out << "# t_ns signal value ok (ldmd --trace-out; lost " << trace.lost << ")\n";
    for (const auto& e : trace.events)
      out << e.t_ns << ' ' << signal_name(e.signal) << ' ' << e.value << ' ' << (e.ok ? 1 : 0) << '\n';
    out.close();
    if (!out) {
      std::fprintf(stderr, "ldmd: --trace-out %s: cannot write: %s\n", o.trace_out.c_str(),
                   std::strerror(errno));
      status = 1;
    }
  }
  board.reset();  // the lines released, the PWM off and unexported
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  runtime::install_stop_handlers(true);
  Options o;
  if (const int status = parse(argc, argv, o); status >= 0) return status;
  try {
    return run(o);
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "ldmd: out of memory\n");
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ldmd: %s\n", e.what());
    return 1;
  }
}
