// ldm-node on a machine without kernel CAN: its command line (help, bad arguments, bad files,
// the message when the kernel has no AF_CAN), and its parameter store (TOML, atomic save) on its
// own and behind the real CAN node. The node on a real vcan is tests/can/test_node_vcan.sh.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/node/param_file.hpp"
#include "ldm/node/sim_board.hpp"
#include "ldm/recorder.hpp"
#include "sim_cli.hpp"

namespace {

namespace fs = std::filesystem;
using ldm::can::NodeParams;
using ldm::can::Param;
using ldm::node::ParamFile;
using ldm::node::ParamsGiven;
using ldm::sim::test::TempDir;

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}
void write_text(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << text;
}

// ldm-node as a child process (the CLI tests' runner, built here with ldm-node as its program).
using NodeRun = ldm::sim::test::CliResult;
NodeRun run_node(const std::vector<std::string>& args) { return ldm::sim::test::run_sim(args); }

bool kernel_has_can() {
  const int fd = socket(PF_CAN, SOCK_RAW, 1 /* CAN_RAW */);
  if (fd < 0) return false;
  close(fd);
  return true;
}

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n' ? 1 : 0;
  return n;
}

// ---- the command line

TEST(LdmNodeCli, HelpExitsZeroAndListsTheFlags) {
  const NodeRun r = run_node({"--help"});
  EXPECT_EQ(r.status, 0);
  for (const char* flag :
       {"--interface", "--node", "--plant", "--params", "--tick-us", "--duration-s", "--state-out", "--quiet",
        "--adc-bits", "--adc-span-a", "--current-noise-ma", "--adc-seed", "Calibrate", "Exit status"})
    EXPECT_NE(r.out.find(flag), std::string::npos) << flag;
  EXPECT_EQ(r.err, "");
}

TEST(LdmNodeCli, BadArgumentsExitTwoWithOneLineNamingTheFlag) {
  struct Case {
    std::vector<std::string> args;
    std::string says;
  };
  const std::vector<Case> cases{
      {{"--node", "1"}, "--interface: required"},
      {{"--interface", "vcan0"}, "--node: required"},
      {{"--interface", "vcan0", "--node", "0"}, "--node: must be a whole number in 1..63 (got '0')"},
      {{"--interface", "vcan0", "--node", "64"}, "--node: must be a whole number in 1..63 (got '64')"},
      {{"--interface", "vcan0", "--node", "one"}, "--node: must be a whole number in 1..63 (got 'one')"},
      {{"--interface", "vcan0", "--node", "1", "--tick-us", "10"}, "--tick-us: must be a whole number"},
      {{"--interface", "vcan0", "--node", "1", "--tick-us", "100.5"}, "--tick-us: must be a whole number"},
      {{"--interface", "vcan0", "--node", "1", "--duration-s", "-1"}, "--duration-s: must be in (0, 1e7] s"},
      {{"--interface", "vcan0", "--node", "1", "--duration-s", "soon"},
       "--duration-s: 'soon' is not a number"},
      {{"--interface", "vcan0", "--node", "1", "--state-out", ""}, "--state-out: empty file name"},
      {{"--interface", "vcan0", "--node", "1", "--bogus"}, "--bogus"},
      {{"--interface", "vcan0", "--node", "1", "--plant", "/nonexistent/plant.toml"},
       "--plant /nonexistent/plant.toml: cannot open"},
      {{"--interface", "vcan0", "--node", "1", "--adc-bits", "7"},
       "--adc-bits: must be a whole number in 8..16"},
      {{"--interface", "vcan0", "--node", "1", "--adc-bits", "17"},
       "--adc-bits: must be a whole number in 8..16"},
      {{"--interface", "vcan0", "--node", "1", "--adc-span-a", "0"},
       "--adc-span-a: must be a whole number of mA"},
      {{"--interface", "vcan0", "--node", "1", "--adc-span-a", "1.0005"},
       "--adc-span-a: must be a whole number of mA"},
      {{"--interface", "vcan0", "--node", "1", "--adc-span-a", "lots"},
       "--adc-span-a: 'lots' is not a number"},
      {{"--interface", "vcan0", "--node", "1", "--current-noise-ma", "-1"},
       "--current-noise-ma: must be a number of mA >= 0"},
      {{"--interface", "vcan0", "--node", "1", "--adc-seed", "x"}, "--adc-seed: must be a whole number"},
  };
  for (const Case& c : cases) {
    const NodeRun r = run_node(c.args);
    std::string joined;
    for (const std::string& a : c.args) joined += a + " ";
    EXPECT_EQ(r.status, 2) << joined << r.err;
    EXPECT_NE(r.err.find("ldm-node: "), std::string::npos) << joined << r.err;
    EXPECT_NE(r.err.find(c.says), std::string::npos) << joined << ": " << r.err;
    EXPECT_EQ(lines(r.err), 1) << joined << r.err;
  }
}

TEST(LdmNodeCli, WithoutKernelCanItExitsOneSayingSo) {
  if (kernel_has_can()) {
    // A kernel with CAN (inside UML, say): a missing interface is the failure to show.
    const NodeRun r = run_node({"--interface", "ldmnosuch0", "--node", "1"});
    EXPECT_EQ(r.status, 1);
    EXPECT_NE(r.err.find("ldm-node: ldmnosuch0: no such CAN interface"), std::string::npos) << r.err;
    return;
  }
  const NodeRun r = run_node({"--interface", "vcan0", "--node", "1"});
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(
      r.err,
      "ldm-node: vcan0: this kernel has no CAN support (AF_CAN: Address family not supported by protocol); "
      "run it on a kernel with can and can-raw, e.g. in user-mode Linux (tests/can/uml-run.sh)\n");
  EXPECT_EQ(r.out, "") << "nothing is printed before the interface is open";
}

TEST(LdmNodeCli, AMalformedParamsFileExitsTwoNamingTheFileAndLine) {
  TempDir dir;
  const std::string path = (dir / "node.toml").string();
  struct Case {
    std::string text, says;
  };
  const std::vector<Case> cases{
      {"heartbeat_ms = 100\nnode_id = [\n", path + ": line 2: "},
      {"heartbeat_ms = 100\nwatchdog_ms = 5\nspeed = 3\n", path + ": line 3: unknown key 'speed'"},
      {"zeta_ppm = 0.5\n", path + ": line 1: zeta_ppm must be an integer (in ppm)"},
      {"\n\nheartbeat_ms = 5\n", path + ": line 3: heartbeat_ms = 5 is outside 10..10000 ms"},
      {"tick_us = \"fast\"\n", path + ": line 1: tick_us must be an integer"},
  };
  for (const Case& c : cases) {
    write_text(path, c.text);
    const NodeRun r = run_node({"--interface", "vcan0", "--node", "1", "--params", path});
    EXPECT_EQ(r.status, 2) << c.text << r.err;
    EXPECT_NE(r.err.find("ldm-node: --params " + c.says), std::string::npos) << c.text << ": " << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
  }
  // A directory is no parameter file.
  const NodeRun r = run_node({"--interface", "vcan0", "--node", "1", "--params", (dir / "").string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("is a directory"), std::string::npos) << r.err;
}

TEST(LdmNodeCli, AMissingParamsFileIsFineAndTheFileMayGiveTheNodeId) {
  TempDir dir;
  // Missing: the node goes on to open the interface (which fails here for want of CAN: status 1,
  // not the 2 of bad input).
  const std::string missing = (dir / "absent.toml").string();
  NodeRun r = run_node({"--interface", "ldmnosuch0", "--node", "3", "--params", missing});
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_FALSE(fs::exists(missing)) << "nothing is written before a SaveParams";
  // No --node and no node_id in the file: refused; node_id in the file: taken.
  const std::string file = (dir / "node.toml").string();
  write_text(file, "heartbeat_ms = 50\n");
  r = run_node({"--interface", "ldmnosuch0", "--params", file});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--node: required (" + file + " gives no node_id)"), std::string::npos) << r.err;
  write_text(file, "node_id = 7\n");
  r = run_node({"--interface", "ldmnosuch0", "--params", file});
  EXPECT_EQ(r.status, 1) << r.err;
}

TEST(LdmNodeCli, APlantOutsideTheFirmwaresModelRangeIsBadInput) {
  TempDir dir;
  const std::string plant = (dir / "plant.toml").string();
  write_text(plant, "[plant]\nstiffness_n_per_m = 0.001\n");  // w = 0.3 rad/s
  const NodeRun r = run_node({"--interface", "vcan0", "--node", "1", "--plant", plant});
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("ldm-node: plant: natural frequency"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("the firmware's model range"), std::string::npos) << r.err;
}

// ---- the parameter store

NodeParams sample_params() {
  NodeParams p;
  p.omega_urad_s = 41'265'760;
  p.zeta_ppm = 828'794;
  p.gain_nm_per_duty = 66'666'667;
  p.duty_limit_pct_x100 = 5797;
  p.tick_us = 100;
  p.watchdog_ms = 250;
  p.heartbeat_ms = 50;
  p.status_ms = 20;
  p.node_id = 9;
  return p;
}

TEST(ParamFile, SaveThenLoadGivesEveryParameterBack) {
  TempDir dir;
  ParamFile store{(dir / "node.toml").string(), nullptr};
  const NodeParams saved = sample_params();
  ASSERT_EQ(store.save(saved), 0u) << store.last_error();
  EXPECT_FALSE(fs::exists(store.temp_path())) << "the temporary file is renamed, not left";
  NodeParams loaded;
  ParamsGiven given;
  bool found = false;
  ASSERT_FALSE(store.load(loaded, given, found));
  EXPECT_TRUE(found);
  EXPECT_EQ(loaded, saved);
  for (const auto& info : ldm::can::kParams) EXPECT_TRUE(given.has(info.id)) << info.name;
  // Saved again over itself: the same text.
  const std::string first = read_text(store.path());
  ASSERT_EQ(store.save(saved), 0u);
  EXPECT_EQ(read_text(store.path()), first);
  EXPECT_EQ(first, ldm::node::format_params(saved));
}

// The static curve SaveParams stores: back bit for bit; none saved, none loaded; a table the
// firmware refuses, or half of one, is one message naming the file and the line.
TEST(ParamFile, TheSavedCurveLoadsBackAndABadOneIsRefused) {
  TempDir dir;
  ParamFile store{(dir / "node.toml").string(), nullptr};
  const ldm::CurvePoint points[] = {{ldm::Duty::from_q16(-32'768), ldm::PositionNm{-12'000'000}},
                                    {ldm::Duty::from_q16(0), ldm::PositionNm{0}},
                                    {ldm::Duty::from_q16(32'768), ldm::PositionNm{9'000'000}}};
  const ldm::Curve table = ldm::make_curve(points).value();
  const NodeParams saved = sample_params();
  ASSERT_EQ(store.save(saved, &table), 0u) << store.last_error();
  NodeParams loaded;
  ParamsGiven given;
  bool found = false;
  std::optional<ldm::Curve> curve;
  ASSERT_FALSE(store.load(loaded, given, found, &curve));
  EXPECT_EQ(loaded, saved);
  ASSERT_TRUE(curve.has_value());
  ASSERT_EQ(curve->size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(curve->point(i), points[i]);
  EXPECT_EQ(ldm::can::curve_checksum(&*curve), ldm::can::curve_checksum(points));
  ASSERT_EQ(store.save(saved), 0u);
  bool cleared = true;
  ASSERT_FALSE(store.load(loaded, given, found, &curve, &cleared));
  EXPECT_FALSE(curve.has_value());
  EXPECT_FALSE(cleared) << "no start-up table: a save without one writes no curve keys";
  EXPECT_EQ(read_text(store.path()).find("curve_"), std::string::npos);
  // Started with a table of its configuration, the node saves its clear (empty arrays).
  store.set_configured_curve(true);
  ASSERT_EQ(store.save(saved, &table), 0u);
  ASSERT_FALSE(store.load(loaded, given, found, &curve, &cleared));
  EXPECT_TRUE(curve.has_value());
  EXPECT_FALSE(cleared);
  ASSERT_EQ(store.save(saved), 0u);
  EXPECT_NE(read_text(store.path()).find("curve_duty_q16 = []\ncurve_rest_nm = []\n"), std::string::npos);
  ASSERT_FALSE(store.load(loaded, given, found, &curve, &cleared));
  EXPECT_FALSE(curve.has_value());
  EXPECT_TRUE(cleared);
  EXPECT_EQ(loaded, saved);
  store.set_configured_curve(false);
  const struct {
    const char* keys;
    const char* needle;
  } bad[] = {{"curve_duty_q16 = [0, 0]\ncurve_rest_nm = [0, 1000000]\n",
              "the saved curve: duties must increase strictly (no duplicates) (point 2)"},
             {"curve_duty_q16 = [0, 100]\n", "curve_duty_q16 and curve_rest_nm come together"},
             {"curve_duty_q16 = [0, 100]\ncurve_rest_nm = [0]\n", "arrays of integers of one length"},
             {"curve_duty_q16 = []\ncurve_rest_nm = [0]\n", "arrays of integers of one length"},
             {"curve_duty_q16 = [0, 70000]\ncurve_rest_nm = [0, 1000000]\n", "curve point 2: an integer"}};
  for (const auto& b : bad) {
    std::ofstream(store.path()) << ldm::node::format_params(saved) << b.keys;
    const auto message = store.load(loaded, given, found, &curve);
    ASSERT_TRUE(message.has_value()) << b.keys;
    EXPECT_NE(message->find(store.path() + ": line "), std::string::npos) << *message;
    EXPECT_NE(message->find(b.needle), std::string::npos) << *message;
  }
}

TEST(ParamFile, ALeftoverTempFileFromACrashChangesNothing) {
  TempDir dir;
  ParamFile store{(dir / "node.toml").string(), nullptr};
  const NodeParams before = sample_params();
  ASSERT_EQ(store.save(before), 0u);
  // A crash mid-save: half a file in FILE.tmp, FILE as it was.
  write_text(store.temp_path(), "omega_urad_s = 12\nzeta_pp");
  NodeParams loaded;
  ParamsGiven given;
  bool found = false;
  ASSERT_FALSE(store.load(loaded, given, found)) << "the leftover is not read";
  EXPECT_EQ(loaded, before);
  // The next save goes through it.
  NodeParams after = before;
  after.heartbeat_ms = 200;
  ASSERT_EQ(store.save(after), 0u) << store.last_error();
  EXPECT_FALSE(fs::exists(store.temp_path()));
  ASSERT_FALSE(store.load(loaded, given, found));
  EXPECT_EQ(loaded, after);
  // A crash before the first save ever: only FILE.tmp there, FILE missing: the defaults.
  ParamFile fresh{(dir / "other.toml").string(), nullptr};
  write_text(fresh.temp_path(), "garbage = [");
  NodeParams defaults;
  ParamsGiven none;
  ASSERT_FALSE(fresh.load(defaults, none, found));
  EXPECT_FALSE(found);
  EXPECT_EQ(defaults, NodeParams{});
}

TEST(ParamFile, AFileGivesOnlyItsKeys) {
  TempDir dir;
  const fs::path path = dir / "node.toml";
  write_text(path, "# a comment\nheartbeat_ms = 20   # ms\nnode_id = 4\n");
  ParamFile store{path.string(), nullptr};
  NodeParams p;
  ParamsGiven given;
  bool found = false;
  ASSERT_FALSE(store.load(p, given, found));
  EXPECT_EQ(p.heartbeat_ms, 20);
  EXPECT_EQ(p.node_id, 4);
  EXPECT_EQ(p.status_ms, ldm::can::kDefaultStatusMs);
  EXPECT_TRUE(given.has(Param::heartbeat_ms));
  EXPECT_FALSE(given.has(Param::omega_urad_s));
  // A bad file changes nothing it was given.
  write_text(path, "heartbeat_ms = 30\nnode_id = 99\n");
  NodeParams q = p;
  ParamsGiven g2;
  const auto bad = store.load(q, g2, found);
  ASSERT_TRUE(bad);
  EXPECT_EQ(*bad, path.string() + ": line 2: node_id = 99 is outside 1..63");
  EXPECT_EQ(q, p);
}

TEST(ParamFile, FailedSavesReturnTheirCodeAndSayWhy) {
  TempDir dir;
  ParamFile none{"", nullptr};
  EXPECT_EQ(none.save(sample_params()), ParamFile::kNoFile);
  EXPECT_NE(none.last_error().find("--params"), std::string::npos);

  ParamFile nowhere{(dir / "missing-dir" / "node.toml").string(), nullptr};
  EXPECT_EQ(nowhere.save(sample_params()), ParamFile::kCreate);
  EXPECT_NE(nowhere.last_error().find("node.toml.tmp: cannot create"), std::string::npos)
      << nowhere.last_error();

  NodeParams bad = sample_params();
  bad.heartbeat_ms = 1;
  ParamFile store{(dir / "node.toml").string(), nullptr};
  EXPECT_EQ(store.save(bad), ParamFile::kInvalid);
  EXPECT_FALSE(fs::exists(store.path()));

  // FILE is a directory: the rename fails, and no temporary file stays behind.
  fs::create_directory(dir / "adir");
  ParamFile over_dir{(dir / "adir").string(), nullptr};
  EXPECT_EQ(over_dir.save(sample_params()), ParamFile::kRename);
  EXPECT_FALSE(fs::exists(over_dir.temp_path()));
}

// ---- the store behind the real node: SaveParams over the protocol writes the file

using Dog = ldm::hal::FakeWatchdog;
using TestApp = ldm::App<ldm::hal::FakeBridge, Dog, ldm::hal::SpinLock>;

struct Port {
  std::vector<ldm::hal::CanFrame> sent;
  bool try_send(const ldm::hal::CanFrame& f) {
    sent.push_back(f);
    return true;
  }
  bool try_receive(ldm::hal::CanFrame&) { return false; }
  ldm::hal::CanBusState bus_state() const { return ldm::hal::CanBusState::active; }
};

TEST(ParamFile, SaveParamsThroughTheNodeWritesTheFileAtomically) {
  using namespace ldm;
  TempDir dir;
  const NodeParams params = sample_params();
  const Model model =
      make_model(ModelSpec{static_cast<std::uint32_t>(params.omega_urad_s),
                           static_cast<std::uint32_t>(params.zeta_ppm), params.gain_nm_per_duty,
                           static_cast<std::uint32_t>(params.tick_us)})
          .value();
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock};
  hal::SpinLock lock;
  Dog dog;
  TestApp app{bridge, dog, lock, model,
              AppConfig{Duty::from_centi_pct(params.duty_limit_pct_x100), Ticks{5}, Ticks{0}}};
  app.start();
  ParamFile store{(dir / "node.toml").string(), nullptr};
  can::Node<TestApp, ParamFile> node{app, params, store};
  Port port;
  const auto n = static_cast<std::uint8_t>(params.node_id);
  node.receive(can::encode(n, can::SetParam{static_cast<std::uint16_t>(Param::status_ms), 40}));
  node.receive(can::encode(n, can::SaveParams{}));
  app.on_tick();
  app.poll();
  node.poll(port);
  bool acknowledged = false;
  for (const hal::CanFrame& f : port.sent) {
    if (f.id != can::frame_id(n, can::Cmd::param_value)) continue;
    const auto v = can::decode<can::ParamValue>(f);
    if (v.ok() && v.msg.param == 0) acknowledged = true;
  }
  EXPECT_TRUE(acknowledged) << "SaveParams is answered by ParamValue param 0";
  NodeParams loaded;
  ParamsGiven given;
  bool found = false;
  ASSERT_FALSE(store.load(loaded, given, found));
  NodeParams expected = params;
  expected.status_ms = 40;
  EXPECT_EQ(loaded, expected);
  EXPECT_EQ(store.saves(), 1u);
}

// ldm-node's tick (node::tick_sim_board) with the CAN node's recording, on the ideal plant, whose
// current is duty x V / R of the tick before: the code of sample k + 1 is that of duty[k] x V / R
// (the current at the start of the tick that applies duty[k + 1]), sample 0's the held duty's; to
// the code grid of the current sense (within half a code, with no noise).
TEST(SimBoard, TheCurrentSenseReadsTheCurrentAtTheStartOfEachTick) {
  using namespace ldm;
  NodeParams params = sample_params();
  params.watchdog_ms = 0;
  const Model model =
      make_model(ModelSpec{static_cast<std::uint32_t>(params.omega_urad_s),
                           static_cast<std::uint32_t>(params.zeta_ppm), params.gain_nm_per_duty,
                           static_cast<std::uint32_t>(params.tick_us)})
          .value();
  const host::PlantParams plant = host::plant_from_dynamics(50.0, 0.3, 0.010 / 0.15);
  auto ideal = host::make_ideal_plant(plant);
  ideal->reset({});
  hal::FakeCurrentSenseOptions sense;
  sense.scale = {12, 2048, 8192};
  node::SimBoard b{model, AppConfig{Duty::from_centi_pct(params.duty_limit_pct_x100), Ticks{5}, Ticks{0}},
                   std::move(ideal), sense};
  can::NoParamStore store;
  can::Node<node::SimApp, can::NoParamStore, can::NullRobustPlanner, Recorder<1000>> node{
      b.app, params, store, b.sense.scale()};
  Port port;
  const double tick_s = params.tick_us * 1e-6;
  const auto n = static_cast<std::uint8_t>(params.node_id);
  const auto run = [&](int ticks) {
    for (int i = 0; i < ticks; ++i) {
      ASSERT_TRUE(node::tick_sim_board(b, tick_s, [&] { node.record_tick(b.sense); })) << b.failure;
      b.app.poll();
      node.poll(port);
    }
  };
  run(2);
  node.receive(can::encode(n, can::Move{2000, 0}));  // a hold first: the held duty is not 0
  run(5000);
  node.receive(can::encode(n, can::Calibrate{3500, 30, 300}));
  run(320);
  node.receive(can::encode(n, can::RecordRead{0, 100}));
  run(20);
  std::vector<std::uint16_t> codes(300, 0);
  int frames = 0;
  for (const hal::CanFrame& f : port.sent) {
    if (f.id != can::frame_id(n, can::Cmd::record_data)) continue;
    const auto d = can::decode<can::RecordData>(f).msg;
    for (std::size_t k = 0; k < 3 && d.index + k < 300; ++k) codes[d.index + k] = d.codes[k];
    ++frames;
  }
  ASSERT_EQ(frames, 100);
  // The duty the fake bridge applies for a Q16 duty: its compare value (scheduler.hpp) over its
  // period of 65535 counts.
  const auto applied = [](std::int64_t q16) {
    const std::int64_t mag = q16 < 0 ? -q16 : q16;
    const double d = static_cast<double>((mag * 65535 + 32768) >> 16) / 65535.0;
    return q16 < 0 ? -d : d;
  };
  const double held = applied(std::llround(2e6 * 65536 / params.gain_nm_per_duty));  // the hold of 2 mm
  const double lsb_a = 8.192 / 4096;
  const auto duty = [&](std::size_t k) {
    const std::int64_t d = Duty::from_centi_pct(3500).q16();
    return k < 30 ? applied(d) : k < 60 ? applied(-d) : held;
  };
  double worst_codes = 0.0;
  for (std::size_t k = 0; k < 300; ++k) {
    const double before = k == 0 ? held : duty(k - 1);  // the duty of the tick that ended at sample k
    const double current_a = before * plant.supply_v / plant.resistance_ohm;
    const double error_codes = std::fabs((codes[k] - 2048.0) - current_a / lsb_a);
    worst_codes = std::max(worst_codes, error_codes);
    EXPECT_LE(error_codes, 0.5 + 1e-9)
        << "sample " << k << ": code " << codes[k] << ", current " << current_a;
  }
  std::printf("figure sim_board_sample_error %.3f codes (limit 0.5)\n", worst_codes);
}

}  // namespace
