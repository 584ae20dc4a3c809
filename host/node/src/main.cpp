// ldm-node: a simulated LDM driver node. The real application and CAN node (ldm::App and
// ldm::can::Node, unchanged: the code a board runs) on the fake bridge, whose applied duty drives
// the host plant, in real time, behind the CAN protocol on a SocketCAN interface.
//
// Threads:
// - the tick thread: one tick every tick_us on absolute CLOCK_MONOTONIC deadlines
//   (clock_nanosleep TIMER_ABSTIME): app.on_tick(), the CAN node's calibration recording (this
//   tick's current-sense code), then the plant advanced by one tick with the duty the bridge
//   applies and the current sense fed with its current (node::tick_sim_board). SCHED_FIFO when permitted. A
//   late tick is still run (the deadlines stay absolute, so the simulated time keeps pace with the clock) and
//   counted; a backlog of more than kMaxCatchUp ticks is dropped (counted too), so an overloaded machine
//   still runs the main thread.
// - the main thread: the socket, the App's main loop and the node's (below).
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <fstream>
#include <memory>
#include <new>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>

#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/fake_current_sense.hpp"
#include "ldm/hal/linux/socketcan.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/node/param_file.hpp"
#include "ldm/node/robust_planner.hpp"
#include "ldm/node/sim_board.hpp"
#include "ldm/recorder.hpp"
#include "ldm/runtime/node_loop.hpp"
#include "ldm/runtime/pi_mutex.hpp"
#include "ldm/runtime/stop_signals.hpp"
#include "ldm/runtime/tick_loop.hpp"
#include "ldm/sim/runner.hpp"
#include "options.hpp"
#include "plant_file.hpp"

namespace {

using namespace ldm;
using hal::linux_can::SocketCan;

using NodeApp = node::SimApp;
// The calibration recording's capacity: 1.6 s of 100 us ticks (32 KiB, on the heap with the node).
constexpr std::size_t kRecordSamples = 16384;
// The robust profile (Move profile 5) planned on a worker thread (ldm/node/robust_planner.hpp);
// Calibrate recorded from the simulated current sense (SimBoard::sense).
using CanNode = can::Node<NodeApp, node::ParamFile, node::ThreadedRobustPlanner, Recorder<kRecordSamples>>;

std::string fmt(const char* format, double v) {
  char text[64];
  std::snprintf(text, sizeof text, format, v);
  return text;
}

const char* app_state_name(AppState s) {
  switch (s) {
    case AppState::idle: return "idle";
    case AppState::moving: return "moving";
    case AppState::holding: return "holding";
    case AppState::fault: return "fault";
  }
  return "unknown";
}
const char* fault_name(Fault f) {
  const char* n = can::name_of(can::kFaultNames, static_cast<std::int64_t>(f));
  return n != nullptr ? n : "unknown";
}
const char* node_state_name(AppState s) {
  const char* n = can::name_of(can::kStateNames, static_cast<std::int64_t>(CanNode::node_state(s)));
  return n != nullptr ? n : "unknown";
}

// The simulated board and its CAN node.
struct Board : node::SimBoard {
  Board(const Model& m, const AppConfig& config, const can::NodeParams& params, node::ParamFile& store,
        std::unique_ptr<host::Plant> p, const hal::FakeCurrentSenseOptions& sense_options,
        const std::optional<Curve>& table)
      : SimBoard{m, config, std::move(p), sense_options, table},
        node{std::make_unique<CanNode>(app, params, store, sense.scale())} {}
  std::unique_ptr<CanNode> node;
};

hal::FakeCurrentSenseOptions sense_options(const node::Options& o) {
  hal::FakeCurrentSenseOptions s;
  s.scale.bits = static_cast<std::uint8_t>(o.adc_bits);
  s.scale.zero_code = static_cast<std::uint16_t>(1u << (o.adc_bits - 1));  // bipolar: 0 A at mid-scale
  s.scale.span_ma = o.adc_span_ma;
  s.noise_rms_a = o.current_noise_a;
  s.seed = o.current_seed;
  return s;
}

// Everything worked out before the node starts.
struct Setup {
  host::PlantParams plant;
  std::string plant_name;
  can::NodeParams params;
  bool calibration_derived = false;  // any of omega/zeta/gain from the plant, not the file
  bool params_found = false;
  std::optional<Curve> curve;  // the saved one (--params), else --curve
  bool curve_saved = false;    // from the --params file
};

int bad_input(const std::string& message) {
  std::fprintf(stderr, "ldm-node: %s\n", message.c_str());
  return 2;
}

// The plant, the parameters and the model, or exit status 2 with the message printed.
std::optional<int> prepare(const node::Options& o, node::ParamFile& store, Setup& s) {
  s.plant = host::default_plant();
  s.plant_name = "the paper's (default)";
  if (!o.plant_file.empty()) {
    if (auto bad = sim::cli::read_plant_file(o.plant_file, s.plant))
      return bad_input("--plant " + o.plant_file + ": " + *bad);
    s.plant_name = o.plant_file;
  }
  if (auto bad = s.plant.validate()) return bad_input("plant: " + *bad);

  can::NodeParams& p = s.params;
  node::ParamsGiven given;
  std::optional<Curve> saved_curve;
  bool saved_clear = false;
  if (auto bad = store.load(p, given, s.params_found, &saved_curve, &saved_clear))
    return bad_input("--params " + *bad);
  if (o.tick_us)
    p.tick_us = static_cast<std::int32_t>(*o.tick_us);
  else if (!given.has(can::Param::tick_us))
    p.tick_us = 100;
  // The calibration the file does not give: as ldm-sim calibrates its firmware model.
  if (!given.has(can::Param::omega_urad_s) || !given.has(can::Param::zeta_ppm) ||
      !given.has(can::Param::gain_nm_per_duty)) {
    ModelSpec derived;
    if (std::string bad = sim::model_spec_for(s.plant, p.tick_us * 1e-6, derived); !bad.empty())
      return bad_input("plant: " + bad + " (the firmware's model range)");
    if (!given.has(can::Param::omega_urad_s))
      p.omega_urad_s = static_cast<std::int32_t>(derived.omega_urad_s);
    if (!given.has(can::Param::zeta_ppm)) p.zeta_ppm = static_cast<std::int32_t>(derived.zeta_ppm);
    if (!given.has(can::Param::gain_nm_per_duty)) p.gain_nm_per_duty = derived.gain_nm_per_duty;
    s.calibration_derived = true;
  }
  if (!given.has(can::Param::duty_limit_pct_x100))
    p.duty_limit_pct_x100 = static_cast<std::int32_t>(std::lround(host::default_duty_max() * 10'000));
  if (o.node) {
    p.node_id = *o.node;
  } else if (!given.has(can::Param::node_id)) {
    return bad_input(o.params_file.empty() ? "--node: required (the node id, 1..63)"
                                           : "--node: required (" + o.params_file + " gives no node_id)");
  }
  for (const can::ParamInfo& info : can::kParams) {
    const std::int32_t v = p.get(info.id);
    if (v < info.min || v > info.max)
      return bad_input(std::string("parameter ") + info.name + " = " + std::to_string(v) + " is outside " +
                       std::to_string(info.min) + ".." + std::to_string(info.max));
  }
  if (!o.curve.empty()) {
    Curve table;
    if (std::string bad = sim::curve_for(o.curve, table); !bad.empty()) return bad_input("--curve: " + bad);
    s.curve = table;
  }
  // A save with no table records the clear when a start-up table is configured (param_file.hpp).
  store.set_configured_curve(s.curve.has_value());
  if (saved_curve || saved_clear) {  // saved with SaveParams: over --curve, as the saved parameters are
    s.curve = saved_curve;
    s.curve_saved = true;
  }
  return std::nullopt;
}

void print_start(const node::Options& o, const Setup& s, bool full_model, const std::string& port) {
  const can::NodeParams& p = s.params;
  const host::PlantParams& pl = s.plant;
  std::string model = full_model ? "full model (L " + fmt("%.4g", pl.inductance_h * 1e3) + " mH, back-EMF " +
                                       fmt("%.4g", pl.back_emf_v_s_per_m) + " V s/m, friction " +
                                       fmt("%.4g", pl.friction_n * 1e3) + " mN)"
                                 : std::string("ideal model");
  std::printf("ldm-node: node %d on %s, tick %d us\n", p.node_id, port.c_str(), p.tick_us);
  std::printf("  plant %s: w %.4g rad/s, zeta %.4g, %.4g mm per full duty, stroke %.4g..%.4g mm, %s\n",
              s.plant_name.c_str(), pl.natural_frequency_rad_s(), pl.damping_ratio(),
              pl.gain_m_per_duty() * 1e3, pl.stop_low_m * 1e3, pl.stop_high_m * 1e3, model.c_str());
  std::printf("  calibration %s: w %.6g rad/s, zeta %.6g, %.6g mm per full duty\n",
              s.calibration_derived ? "derived from the plant" : ("from " + o.params_file).c_str(),
              p.omega_urad_s * 1e-6, p.zeta_ppm * 1e-6, p.gain_nm_per_duty * 1e-6);
  if (s.curve) {
    const Curve& c = *s.curve;
    const CurvePoint lo = c.point(0), hi = c.point(c.size() - 1);
    std::printf("  static curve (%s): %zu points, %.4g..%.4g %% duty, rests %.4g..%.4g mm\n",
                s.curve_saved ? ("saved in " + o.params_file).c_str() : "--curve", c.size(),
                lo.duty.q16() * 100.0 / Duty::kOne, hi.duty.q16() * 100.0 / Duty::kOne, lo.rest.nm() * 1e-6,
                hi.rest.nm() * 1e-6);
  } else if (s.curve_saved) {
    std::printf("  static curve: none (cleared and saved in %s), the linear gain\n", o.params_file.c_str());
  }
  std::printf(
      "  current sense %d bits over %.4g A (%.4g mA a code, 0 A at code %u), noise %.4g mA rms; "
      "recorder %zu samples\n",
      o.adc_bits, o.adc_span_ma * 1e-3, o.adc_span_ma / std::ldexp(1.0, o.adc_bits), 1u << (o.adc_bits - 1),
      o.current_noise_a * 1e3, kRecordSamples);
  std::printf("  limit %.2f %%, heartbeat %d ms, status %s, watchdog %s, params %s\n",
              p.duty_limit_pct_x100 / 100.0, p.heartbeat_ms,
              p.status_ms == 0 ? "off" : (std::to_string(p.status_ms) + " ms").c_str(),
              p.watchdog_ms == 0 ? "off" : (std::to_string(p.watchdog_ms) + " ms").c_str(),
              o.params_file.empty() ? "none (SaveParams fails)"
                                    : (o.params_file + (s.params_found ? "" : " (not there yet)")).c_str());
  std::fflush(stdout);
}

struct Summary {
  const char* why = "";
  std::uint64_t ticks = 0, late = 0, dropped = 0;
  double max_latency_us = 0, p99_latency_us = 0;
  std::string ticks_line;  // runtime::describe()
};

bool write_state(const std::string& path, const node::Options& o, const Setup& s, const Board& b,
                 const runtime::NodePort& port, const ldm::Status& before, const Summary& sum,
                 std::string& error) {
  using nlohmann::json;
  const host::PlantState ps = b.plant->state();
  const ldm::Status now = b.app.status();
  const can::NodeCounters& c = b.node->counters();
  json j;
  j["node"] = s.params.node_id;
  j["interface"] = o.interface;
  j["socket"] = o.socket_path;
  j["tick_us"] = s.params.tick_us;
  j["stopped_by"] = sum.why;
  j["plant"] = {
      {"x_m", ps.x_m}, {"v_mps", ps.v_mps}, {"current_a", ps.current_a}, {"time_s", b.plant->time_s()}};
  auto status_json = [](const ldm::Status& st) {
    return json{{"state", app_state_name(st.state)},
                {"node_state", node_state_name(st.state)},
                {"fault", fault_name(st.fault)},
                {"move_done", st.move_done},
                {"target_nm", st.target.nm()},
                {"estimate_nm", st.estimate.nm()},
                {"tick", st.tick},
                {"plans", st.plans},
                {"rejected", st.rejected},
                {"superseded", st.superseded},
                {"late_plans", st.late},
                {"outdated_plans", st.outdated},
                {"refusals_lost", st.refusals_lost}};
  };
  j["app"] = status_json(before);       // when the stop came, before the bridge was turned off
  j["app_at_exit"] = status_json(now);  // after it
  j["counters"] = {{"frames_received", port.received},
                   {"frames_sent", port.sent},
                   {"received", c.received},
                   {"ignored", c.ignored},
                   {"rx_overruns", c.rx_overruns},
                   {"errors", c.errors},
                   {"tx_dropped", c.tx_dropped},
                   {"heartbeats", c.heartbeats},
                   {"watchdog_trips", c.watchdog_trips}};
  j["ticks"] = {{"run", sum.ticks},
                {"late", sum.late},
                {"dropped", sum.dropped},
                {"max_wake_latency_us", sum.max_latency_us},
                {"p99_wake_latency_us", sum.p99_latency_us}};
  j["bus_state"] = hal::to_string(port.bus_state());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << j.dump(2) << "\n";
  out.close();
  if (!out) {
    error = "--state-out " + path + ": cannot write: " + std::strerror(errno);
    return false;
  }
  return true;
}

int run(const node::Options& o) {
  node::ParamFile store{o.params_file};
  Setup s;
  if (auto status = prepare(o, store, s)) return *status;
  const can::NodeParams& p = s.params;
  const auto model = node::model_for(p);
  if (!model.ok()) return bad_input(node::model_error_text(p, model.error()));

  // The plant as ldm-sim builds it: the full model when any non-ideal physics is in it.
  sim::RunConfig plant_config;
  plant_config.plant = s.plant;
  const bool full_model = sim::needs_full_model(plant_config);
  std::unique_ptr<host::Plant> plant;
  try {
    plant = full_model ? host::make_full_plant(s.plant, sim::full_model_options(plant_config))
                       : host::make_ideal_plant(s.plant);
    plant->reset(host::PlantState{});  // at rest at 0, the bridge off
  } catch (const std::invalid_argument& e) {
    return bad_input(std::string("plant: ") + e.what());
  }

  std::unique_ptr<SocketCan> can;
  std::unique_ptr<runtime::FrameServer> socket;
  try {
    if (!o.interface.empty())
      can = std::make_unique<SocketCan>(o.interface,
                                        hal::linux_can::node_filters(static_cast<std::uint8_t>(p.node_id)));
    if (!o.socket_path.empty()) socket = std::make_unique<runtime::FrameServer>(o.socket_path);
  } catch (const std::runtime_error& e) {
    std::fprintf(stderr, "ldm-node: %s\n", e.what());
    return 1;
  }
  runtime::NodePort port{can.get(), socket.get()};
  if (!o.quiet) print_start(o, s, full_model, port.name());

  const AppConfig config{Duty::from_centi_pct(p.duty_limit_pct_x100),
                         ticks_covering(kPlanDeadlineUs, static_cast<std::uint32_t>(p.tick_us)), Ticks{0}};
  auto board =
      std::make_unique<Board>(model.value(), config, p, store, std::move(plant), sense_options(o), s.curve);
  // One line per robust plan (from the planner's worker thread).
  board->node->robust_planner().set_log(
      [](const std::string& line) { std::fprintf(stderr, "ldm-node: %s\n", line.c_str()); });
  const auto tick_us = static_cast<std::uint32_t>(p.tick_us);
  const double tick_s = tick_us * 1e-6;
  Board& b = *board;
  runtime::TickLoop ticks{tick_us, [&b, tick_s](std::int64_t) {
                            return node::tick_sim_board(b, tick_s, [&b] { b.node->record_tick(b.sense); });
                          }};
  // Should the main loop throw (out of memory), the bridge still goes off and the thread is
  // joined before the board it ticks is destroyed.
  struct Joiner {
    NodeApp& app;
    runtime::TickLoop& ticks;
    // The tick thread first (it ends after the tick it is in: no late ticks are caught up with
    // the bridge off, so the plant's state is the one at the stop), then the bridge off. A trip
    // latches the first reason: a fault latched earlier stays.
    void stop() {
      ticks.stop();
      app.trip(Fault::external);
    }
    ~Joiner() { stop(); }
  } joiner{board->app, ticks};
  if (const std::string missing = ticks.make_real_time(40); !missing.empty())
    std::fprintf(
        stderr,
        "ldm-node: warning: running without real-time guarantees (%s); ticks may be late under load\n",
        missing.c_str());

  CanNode& node = *board->node;
  NodeApp& app = board->app;
  const std::int64_t start_ns = runtime::monotonic_ns();
  const std::int64_t end_ns =
      o.duration_s ? start_ns + static_cast<std::int64_t>(std::llround(*o.duration_s * 1e9)) : INT64_MAX;
  ticks.go();
  const runtime::LoopEnd end = runtime::run_node_loop(
      app, node, port, ticks, runtime::stop_signal(), end_ns, "ldm-node",
      [](const NodeApp& a) { return fault_name(a.status().fault); }, [] {});
  Summary sum;
  sum.why = end.why;
  int status = end.status;

  // Stop: the ticks, then the bridge off (Joiner::stop).
  const ldm::Status before = app.status();
  joiner.stop();
  if (ticks.failed()) {
    sum.why = "plant failure";
    std::fprintf(stderr, "ldm-node: plant model: %s; bridge off\n", b.failure.c_str());
  }

  const runtime::TickCounters& tc = ticks.counters();
  sum.ticks = tc.ticks.load();
  sum.late = tc.late.load();
  sum.dropped = tc.dropped.load();
  sum.max_latency_us = static_cast<double>(ticks.latency().max_ns()) / 1000.0;
  sum.p99_latency_us = static_cast<double>(ticks.latency().percentile_us(0.99));
  const can::NodeCounters& c = node.counters();
  std::fprintf(stderr,
               "ldm-node: stopped (%s): %llu ticks (%.3f s), %llu late, %llu dropped, wake latency max %.0f "
               "us, p99 %.0f us; "
               "frames received %llu (for this node %u, others %u), sent %llu; errors %u (Error frames), "
               "tx dropped %u, rx overruns %u, watchdog trips %u\n",
               sum.why, static_cast<unsigned long long>(sum.ticks),
               static_cast<double>(sum.ticks) * tick_us * 1e-6, static_cast<unsigned long long>(sum.late),
               static_cast<unsigned long long>(sum.dropped), sum.max_latency_us, sum.p99_latency_us,
               static_cast<unsigned long long>(port.received), c.received, c.ignored,
               static_cast<unsigned long long>(port.sent), c.errors, c.tx_dropped, c.rx_overruns,
               c.watchdog_trips);
  if (!o.state_out.empty()) {
    std::string error;
    if (!write_state(o.state_out, o, s, *board, port, before, sum, error)) {
      std::fprintf(stderr, "ldm-node: %s\n", error.c_str());
      return 1;
    }
  }
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  runtime::install_stop_handlers(false);
  try {
    const ldm::node::ParseResult parsed = ldm::node::parse(argc, argv);
    if (parsed.exit_status == 0) {
      std::fputs(parsed.text.c_str(), stdout);
      return std::fflush(stdout) == 0 ? 0 : 1;
    }
    if (parsed.exit_status > 0) {
      std::fprintf(stderr, "%s\n", parsed.text.c_str());
      return parsed.exit_status;
    }
    return run(parsed.options);
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "ldm-node: out of memory\n");
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ldm-node: %s\n", e.what());
    return 1;
  }
}
