// ldm-node's command line (CLI11), checked into Options with messages that name the flag, the
// rule and the value given.
#include "options.hpp"

#include <CLI/CLI.hpp>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <string_view>

#include "ldm/can_protocol.hpp"
#include "ldm/host/text.hpp"

#ifndef LDM_VERSION
#define LDM_VERSION "unknown"
#endif

namespace ldm::node {
namespace {

using host::text::parse_number;
using host::text::trim;

struct Invalid {
  std::string message;
};
[[noreturn]] void fail(std::string message) { throw Invalid{std::move(message)}; }

std::string one_line(std::string text) {
  for (char& ch : text) {
    if (ch == '\n' || ch == '\r') ch = ' ';
  }
  while (!text.empty() && text.back() == ' ') text.pop_back();
  return text;
}

// The longest --duration-s: far beyond any test, and well inside the nanosecond clock.
constexpr double kMaxDurationS = 1e7;

constexpr const char* kFooter = R"(
The node: the firmware application and CAN node (the same code a board runs) on a simulated
bridge driving the host plant in real time, one tick every --tick-us on CLOCK_MONOTONIC, behind
the CAN protocol (firmware/include/ldm/can_protocol.hpp, docs/can/ldm.dbc) on a SocketCAN
interface (vcan0 for tests) and/or a Unix socket carrying the same frames (--socket; the record
format is in docs/can/protocol.md). Bus-off: the node trips (fault bus_off) and runs on; the interface
gone (deleted, set down): bridge off, exit 1.
--plant FILE: ldm-sim's plant file (TOML, a [plant] table; see ldm-sim --help); default: the
  plant fitted to the paper, full model (inductance, back-EMF, friction).
--curve "D1:MM1,...": the firmware's static curve (the paper's Figure 7) as ldm-sim's --curve: 2..16
  points of duty % and the rest in mm it holds, both strictly increasing; the hold duties, the
  stop's edges and the robust profile's request come from it (default: the model's linear gain).
--params FILE: TOML, one integer per parameter named as the protocol's (omega_urad_s, zeta_ppm,
  gain_nm_per_duty, duty_limit_pct_x100, tick_us, watchdog_ms, heartbeat_ms, status_ms, node_id);
  missing keys, or a missing file, take the defaults: the calibration derived from the plant as
  ldm-sim derives its firmware model, the paper's duty limit 57.97 %, tick 100 us. SaveParams
  writes it atomically (FILE.tmp, fsync, rename). --node and --tick-us override the file.
Real time: the tick thread asks for SCHED_FIFO and the process for mlockall; without the
  permission it warns once and runs at normal priority. Late ticks (started a whole tick or more
  after their deadline) are counted; the plant still advances one tick per tick.
Calibrate (the calibration recording, ldmctl calibrate): the doublet plays as an uploaded profile
  and the coil current is recorded, up to 16384 samples, from a simulated current-sense ADC: the
  plant's current at each tick boundary with Gaussian noise (--current-noise-ma rms, --adc-seed),
  rounded to the codes of --adc-bits bits spanning --adc-span-a (bipolar: 0 A at mid-scale),
  clipped at both ends. Sample k is the code read on the tick that applies the doublet's duty[k]:
  the current at that tick's start.
Move profile 5 (robust): planned here from rest (host/robust's LP over the uncertainty set the
  Move names, on a worker thread at nice 10: tens of ms to about a second, the ticks and the bus
  run on meanwhile), then played as a staged profile; one line per plan on stderr.
SIGTERM, SIGINT or the end of --duration-s: bridge off, a summary line on stderr, exit 0.
Exit status: 0 stopped by a signal or --duration-s; 1 runtime failure (no CAN in this kernel, the
  interface missing or gone, a breakdown of the plant model, cannot write --state-out); 2 bad input
  (flags, the plant or params file, a calibration outside the firmware's model range).
Examples:
  ldm-node --interface vcan0 --node 1
  ldm-node --interface vcan0 --node 2 --params node2.toml --plant myplant.toml
  ldm-node --socket /tmp/node1.sock --node 1
  ldm-node --interface vcan0 --node 1 --duration-s 5 --state-out state.json --quiet)";

}  // namespace

ParseResult parse(int argc, const char* const* argv) {
  CLI::App app{
      "Simulated LDM driver node: the real firmware application and CAN node on the host plant, in "
      "real time, on a SocketCAN interface.",
      "ldm-node"};
  app.set_version_flag("--version", LDM_VERSION);
  app.footer(kFooter);
  std::string interface, socket, node, plant, params, tick_us, duration_s, state_out, curve;
  std::string adc_bits = "12", adc_span_a = "8.192", noise_ma = "0", seed = "1";
  bool quiet = false;
  app.add_option("--interface", interface, "SocketCAN interface, e.g. vcan0 (this or --socket, or both)")
      ->type_name("IF");
  CLI::Option* socket_opt =
      app.add_option("--socket", socket,
                     "also (or only) serve the frames on this Unix socket (ldmctl --socket)")
          ->type_name("PATH");
  CLI::Option* node_opt =
      app.add_option("--node", node, "node id 1..63 (required unless the params file has node_id)")
          ->type_name("N");
  CLI::Option* plant_opt =
      app.add_option("--plant", plant, "TOML plant file as ldm-sim's (default: the paper's plant)")
          ->type_name("FILE");
  CLI::Option* curve_opt =
      app.add_option(
             "--curve", curve,
             "the firmware's static curve: 2..16 points of duty % and the rest in mm, both increasing "
             "(default: the model's linear gain)")
          ->type_name("\"D1:MM1,...\"");
  CLI::Option* params_opt =
      app.add_option("--params", params, "TOML parameter file: read at start, written by SaveParams")
          ->type_name("FILE");
  CLI::Option* tick_opt =
      app.add_option("--tick-us", tick_us,
                     "scheduler tick, whole us in 20..1000 (default: the file's, else 100)")
          ->type_name("US");
  CLI::Option* duration_opt =
      app.add_option("--duration-s", duration_s,
                     "run this long, then stop as on SIGTERM (default: until a signal)")
          ->type_name("S");
  CLI::Option* state_opt = app.add_option("--state-out", state_out,
                                          "write the final plant state, counters and status as JSON at exit")
                               ->type_name("FILE");
  app.add_flag("--quiet", quiet, "print nothing at start");
  app.add_option("--adc-bits", adc_bits, "the current sense's resolution, 8..16 bits (default 12)")
      ->type_name("N");
  app.add_option(
         "--adc-span-a", adc_span_a,
         "the current its codes span, A, whole mA (default 8.192: +-4.096 A about the mid-scale zero)")
      ->type_name("A");
  app.add_option("--current-noise-ma", noise_ma, "the current sense's white noise, mA rms (default 0)")
      ->type_name("MA");
  app.add_option("--adc-seed", seed, "the seed of that noise (default 1)")->type_name("N");

  ParseResult r;
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    r.exit_status = 0;
    r.text = app.help();
    return r;
  } catch (const CLI::CallForAllHelp&) {
    r.exit_status = 0;
    r.text = app.help("", CLI::AppFormatMode::All);
    return r;
  } catch (const CLI::CallForVersion& e) {
    r.exit_status = 0;
    r.text = std::string(e.what()) + "\n";
    return r;
  } catch (const CLI::ParseError& e) {
    r.exit_status = 2;
    r.text = one_line("ldm-node: " + std::string(e.what()));
    return r;
  }

  try {
    Options& o = r.options;
    if (socket_opt->count() > 0) {
      if (socket.empty()) fail("--socket: empty path");
      o.socket_path = socket;
    }
    if (trim(interface).empty() && o.socket_path.empty())
      fail("--interface: required (the SocketCAN interface, e.g. vcan0), unless --socket PATH is given");
    o.interface = trim(interface);
    if (node_opt->count() > 0) {
      const auto n = host::text::parse_integer(node);
      if (!n || *n < 1 || *n > can::kMaxNode)
        fail("--node: must be a whole number in 1.." + std::to_string(can::kMaxNode) + " (got '" + node +
             "')");
      o.node = static_cast<int>(*n);
    }
    if (plant_opt->count() > 0) {
      if (plant.empty()) fail("--plant: empty file name");
      o.plant_file = plant;
    }
    if (curve_opt->count() > 0) {
      if (std::string bad = sim::parse_curve(curve, "--curve", o.curve); !bad.empty()) fail(bad);
    }
    if (params_opt->count() > 0) {
      if (params.empty()) fail("--params: empty file name");
      o.params_file = params;
    }
    if (tick_opt->count() > 0) {
      const auto t = host::text::parse_integer(tick_us);
      if (!t || *t < 20 || *t > 1000)
        fail("--tick-us: must be a whole number of microseconds in 20..1000 (got '" + tick_us + "')");
      o.tick_us = static_cast<std::uint32_t>(*t);
    }
    if (duration_opt->count() > 0) {
      const auto d = parse_number(duration_s);
      if (!d) fail("--duration-s: '" + duration_s + "' is not a number (seconds)");
      if (!(*d > 0.0 && *d <= kMaxDurationS))
        fail("--duration-s: must be in (0, 1e7] s (got '" + duration_s + "')");
      o.duration_s = *d;
    }
    if (state_opt->count() > 0) {
      if (state_out.empty()) fail("--state-out: empty file name");
      o.state_out = state_out;
    }
    o.quiet = quiet;
    const auto bits = host::text::parse_integer(adc_bits);
    if (!bits || *bits < 8 || *bits > 16)
      fail("--adc-bits: must be a whole number in 8..16 (got '" + adc_bits + "')");
    o.adc_bits = static_cast<int>(*bits);
    const auto span = parse_number(adc_span_a);
    if (!span) fail("--adc-span-a: '" + adc_span_a + "' is not a number (amps)");
    const double span_ma = *span * 1000.0;
    if (!(span_ma >= 1.0 && span_ma <= 1e9) || std::fabs(span_ma - std::round(span_ma)) > 1e-6 * span_ma)
      fail("--adc-span-a: must be a whole number of mA in 0.001..1e6 A (got '" + adc_span_a + "')");
    o.adc_span_ma = static_cast<std::int32_t>(std::lround(span_ma));
    const auto noise = parse_number(noise_ma);
    if (!noise || !(*noise >= 0.0 && *noise <= 1e9))
      fail("--current-noise-ma: must be a number of mA >= 0 (got '" + noise_ma + "')");
    o.current_noise_a = *noise * 1e-3;
    const auto s = host::text::parse_integer(seed);
    if (!s || *s < 0) fail("--adc-seed: must be a whole number >= 0 (got '" + seed + "')");
    o.current_seed = static_cast<std::uint64_t>(*s);
  } catch (const Invalid& bad) {
    r.exit_status = 2;
    r.text = one_line("ldm-node: " + bad.message);
  }
  return r;
}

}  // namespace ldm::node
