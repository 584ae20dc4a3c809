// ldm-node --curve end to end, without a kernel: `ldmctl --socket PATH move T --wait` against
// `ldm-node --socket PATH --plant bent.toml` on the bent plant of tests/sim/test_curve_moves.cpp
// (a hardening spring, k3 = 4000 N/m^3, and a force constant falling 12 % toward the stops;
// friction 0, so that only the calibration decides where the coil rests). The table is the
// plant's own, measured as a user would (sim::measure_curve: 16 duties, each held until at
// rest). With it the optimal move and the robust profile (the node's host planner, mapped onto
// the model's line through the curve's duties) land within 0.5 % of the move; without it the
// linear gain lands them measurably off. The plant's position is the node's --state-out at exit
// (SIGTERM), after the move is done and has had time to settle.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/sim/runner.hpp"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

using ldm::test::read_text;
using ldm::test::spawn;
using ldm::test::wait_for;

// A scratch directory of this test's.
class Scratch : public ldm::test::Scratch {
 public:
  Scratch() : ldm::test::Scratch{"ldm-node-curve"} {}
};

constexpr const char* kBentPlantFile =
    "[plant]\nfriction_n = 0\ncubic_stiffness_n_per_m3 = 4000\nforce_constant_falloff = 0.12\n"
    "force_constant_falloff_m = 0.02\n";

ldm::host::PlantParams bent_plant() {
  ldm::host::PlantParams p = ldm::host::default_plant();
  p.friction_n = 0.0;
  p.cubic_stiffness_n_per_m3 = 4000.0;
  p.force_constant_falloff = 0.12;
  p.force_constant_falloff_m = 0.02;
  return p;
}

// The plant's static curve as a user measures it, as --curve text (duty %, rest mm).
std::string measured_curve() {
  ldm::sim::RunConfig config;
  config.plant = bent_plant();
  std::string text;
  for (const ldm::sim::CurvePointSpec& p : ldm::sim::measure_curve(config, 16)) {
    char point[64];
    std::snprintf(point, sizeof point, "%s%.6f:%.6f", text.empty() ? "" : ",", p.duty * 100.0,
                  p.rest_m * 1e3);
    text += point;
  }
  return text;
}

struct Landing {
  bool ok = false;
  std::string why;         // when not ok
  double x_mm = 0.0;       // the plant's position at exit
  std::string before_out;  // the stdout of the `before` commands
};

// ldm-node on the bent plant (`node_args` added), the ldmctl commands `before` (each must exit 0),
// one `ldmctl move` per target in turn (each with --wait, then `settle_s` to come to rest), the
// ldmctl commands `after`, then SIGTERM: where the plant is.
Landing land(const Scratch& dir, const std::string& name, const std::vector<std::string>& node_args,
             const std::vector<std::vector<std::string>>& moves, double settle_s,
             const std::vector<std::vector<std::string>>& before = {},
             const std::vector<std::vector<std::string>>& after = {}) {
  Landing r;
  const fs::path plant = dir / "bent.toml";
  if (!fs::exists(plant)) std::ofstream(plant) << kBentPlantFile;
  const std::string sock = (dir / (name + ".sock")).string();
  const fs::path state = dir / (name + ".json");
  std::vector<std::string> args{"--socket",    sock,           "--node",       "1",
                                "--plant",     plant.string(), "--duration-s", "300",
                                "--state-out", state.string(), "--quiet"};
  args.insert(args.end(), node_args.begin(), node_args.end());
  const pid_t node = spawn(LDM_NODE_EXE, args, dir / (name + ".out"), dir / (name + ".err"));
  const auto until = Clock::now() + std::chrono::seconds(20);
  while (!fs::exists(sock) && Clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  if (!fs::exists(sock)) {
    kill(node, SIGTERM);
    wait_for(node);
    r.why = name + ": no socket: " + read_text(dir / (name + ".err"));
    return r;
  }
  const auto run_ctl = [&](const std::vector<std::string>& cmd) {
    std::vector<std::string> ctl{"--socket", sock, "--timeout-s", "60"};
    ctl.insert(ctl.end(), cmd.begin(), cmd.end());
    const int status = wait_for(spawn(LDMCTL_EXE, ctl, dir / "ctl.out", dir / "ctl.err"));
    if (status != 0 && r.why.empty())
      r.why = name + ": ldmctl " + cmd[0] + " exited " + std::to_string(status) + ": " +
              read_text(dir / "ctl.err");
    return status == 0;
  };
  for (const std::vector<std::string>& cmd : before) {
    if (!run_ctl(cmd)) break;
    r.before_out += read_text(dir / "ctl.out");
  }
  for (std::vector<std::string> move : moves) {
    if (!r.why.empty()) break;
    std::vector<std::string> ctl{"--socket", sock, "--timeout-s", "60", "move"};
    ctl.insert(ctl.end(), move.begin(), move.end());
    ctl.push_back("--wait");
    const int status = wait_for(spawn(LDMCTL_EXE, ctl, dir / "ctl.out", dir / "ctl.err"));
    if (status != 0) {
      r.why = name + ": ldmctl move " + move[0] + " exited " + std::to_string(status) + ": " +
              read_text(dir / "ctl.err");
      break;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(settle_s));
  }
  for (const std::vector<std::string>& cmd : after)
    if (r.why.empty()) run_ctl(cmd);
  kill(node, SIGTERM);
  const int status = wait_for(node);
  if (!r.why.empty()) return r;
  if (status != 0) {
    r.why = name + ": ldm-node exited " + std::to_string(status) + ": " + read_text(dir / (name + ".err"));
    return r;
  }
  const nlohmann::json j = nlohmann::json::parse(read_text(state));
  r.x_mm = j["plant"]["x_m"].get<double>() * 1e3;
  r.ok = true;
  return r;
}

// The landing's error in % of the move from `from_mm` to `to_mm`.
double error_pct(const Landing& l, double from_mm, double to_mm) {
  return std::fabs(l.x_mm - to_mm) / std::fabs(to_mm - from_mm) * 100.0;
}

TEST(LdmNodeCurve, TheTableLandsTheMovesWhereTheLinearGainMisses) {
  Scratch dir;
  const std::string curve = measured_curve();
  // 0 -> 10 mm (the optimal move), then from that rest to -8 mm (from a held start).
  const Landing table10 = land(dir, "table10", {"--curve", curve}, {{"10"}}, 0.5);
  ASSERT_TRUE(table10.ok) << table10.why;
  const Landing linear10 = land(dir, "linear10", {}, {{"10"}}, 0.5);
  ASSERT_TRUE(linear10.ok) << linear10.why;
  const Landing table_8 = land(dir, "table_8", {"--curve", curve}, {{"10"}, {"-8"}}, 0.5);
  ASSERT_TRUE(table_8.ok) << table_8.why;
  const Landing linear_8 = land(dir, "linear_8", {}, {{"10"}, {"-8"}}, 0.5);
  ASSERT_TRUE(linear_8.ok) << linear_8.why;
  const double table_worst = std::max(error_pct(table10, 0, 10), error_pct(table_8, 10, -8));
  const double linear_best = std::min(error_pct(linear10, 0, 10), error_pct(linear_8, 10, -8));
  std::printf("figure node_curve_table_error_10mm %.4g %% (limit 0.5)\n", error_pct(table10, 0, 10));
  std::printf("figure node_curve_table_error_10_to_-8mm %.4g %% (limit 0.5)\n", error_pct(table_8, 10, -8));
  std::printf("figure node_curve_linear_error_10mm %.4g %% (limit >= 1)\n", error_pct(linear10, 0, 10));
  std::printf("figure node_curve_linear_error_10_to_-8mm %.4g %% (limit >= 1)\n",
              error_pct(linear_8, 10, -8));
  EXPECT_LE(table_worst, 0.5);
  EXPECT_GE(linear_best, 1.0);  // the table is what lands them
}

// The robust profile (Move profile 5, planned by the node's host planner): its request mapped
// through the curve, so that it ends on the curve's hold.
TEST(LdmNodeCurve, TheRobustProfileEndsOnTheTablesHold) {
  Scratch dir;
  const std::string curve = measured_curve();
  const Landing table = land(dir, "table", {"--curve", curve}, {{"10", "--profile", "robust"}}, 0.8);
  ASSERT_TRUE(table.ok) << table.why;
  const Landing linear = land(dir, "linear", {}, {{"10", "--profile", "robust"}}, 0.8);
  ASSERT_TRUE(linear.ok) << linear.why;
  std::printf("figure node_curve_robust_table_error %.4g %% (limit 0.5)\n", error_pct(table, 0, 10));
  std::printf("figure node_curve_robust_linear_error %.4g %% (limit >= 1)\n", error_pct(linear, 0, 10));
  EXPECT_LE(error_pct(table, 0, 10), 0.5);
  EXPECT_GE(error_pct(linear, 0, 10), 1.0);
}

// `ldmctl curve` uploads the measured table over the protocol (Curve frames, confirmed by
// CurveInfo) to a node started without one: the move then lands as with --curve, where without the
// upload the linear gain misses it; `ldmctl curve --clear` gives the linear gain back.
TEST(LdmNodeCurve, AnUploadedTableLandsTheMoveWhereTheLinearGainMisses) {
  Scratch dir;
  const std::string curve = measured_curve();
  // --show reads the node's table: none before the upload, then the table sent.
  const Landing uploaded =
      land(dir, "uploaded", {}, {{"10"}}, 0.5,
           {{"curve", "--show"}, {"curve", curve}, {"curve", "--show", curve}, {"curve", "--show"}});
  ASSERT_TRUE(uploaded.ok) << uploaded.why;
  EXPECT_NE(
      uploaded.before_out.find(
          "node 1 curve: none (the model's linear gain)\nnode 1 curve installed: 16 points, checksum 0x"),
      std::string::npos)
      << uploaded.before_out;
  const std::size_t at = uploaded.before_out.find("checksum 0x");
  ASSERT_NE(at, std::string::npos);
  const std::string checksum = uploaded.before_out.substr(at, 15);  // "checksum 0xABCD"
  EXPECT_NE(uploaded.before_out.find("node 1 curve: 16 points, " + checksum + ": the table given\n"),
            std::string::npos)
      << uploaded.before_out;
  EXPECT_NE(uploaded.before_out.find("node 1 curve: 16 points, " + checksum + "\n"), std::string::npos)
      << uploaded.before_out;
  const Landing linear = land(dir, "linear", {}, {{"10"}}, 0.5);
  ASSERT_TRUE(linear.ok) << linear.why;
  const Landing cleared = land(dir, "cleared", {}, {{"10"}}, 0.5, {{"curve", curve}, {"curve", "--clear"}});
  ASSERT_TRUE(cleared.ok) << cleared.why;
  EXPECT_NE(cleared.before_out.find("node 1 curve cleared"), std::string::npos) << cleared.before_out;
  std::printf("figure node_curve_uploaded_error_10mm %.4g %% (limit 0.5)\n", error_pct(uploaded, 0, 10));
  std::printf("figure node_curve_not_uploaded_error_10mm %.4g %% (limit >= 1)\n", error_pct(linear, 0, 10));
  std::printf("figure node_curve_cleared_error_10mm %.4g %% (limit >= 1)\n", error_pct(cleared, 0, 10));
  EXPECT_LE(error_pct(uploaded, 0, 10), 0.5);
  EXPECT_GE(error_pct(linear, 0, 10), 1.0);
  EXPECT_GE(error_pct(cleared, 0, 10), 1.0);
  EXPECT_NEAR(cleared.x_mm, linear.x_mm, 1e-3);  // the clear is the linear gain (to the plant's settling)
}

// Refusals are one line and exit status 1 (the node's) or 2 (bad input, nothing sent).
TEST(LdmNodeCurve, LdmctlCurveRefusalsAreOneLine) {
  Scratch dir;
  const int bad = wait_for(spawn(LDMCTL_EXE, {"--socket", (dir / "none.sock").string(), "curve", "10:5,5:6"},
                                 dir / "out", dir / "err"));
  std::string err = read_text(dir / "err");
  EXPECT_EQ(bad, 2) << err;
  EXPECT_NE(err.find("ldmctl: curve: curve table: point 2 (5 %, 6 mm): duties must increase"),
            std::string::npos)
      << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  // While a move plays the node refuses the table (busy, not at rest): exit 1, one line.
  const fs::path plant = dir / "bent.toml";
  std::ofstream(plant) << kBentPlantFile;
  const std::string sock = (dir / "busy.sock").string();
  const pid_t node =
      spawn(LDM_NODE_EXE,
            {"--socket", sock, "--node", "1", "--plant", plant.string(), "--duration-s", "60", "--quiet"},
            dir / "node.out", dir / "node.err");
  const auto until = Clock::now() + std::chrono::seconds(20);
  while (!fs::exists(sock) && Clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_TRUE(fs::exists(sock)) << read_text(dir / "node.err");
  // A staged profile of 10 % for 2 s before its hold: the table comes while it plays.
  EXPECT_EQ(
      wait_for(spawn(LDMCTL_EXE, {"--socket", sock, "stages", "10:2000", "5"}, dir / "out", dir / "err")), 0)
      << read_text(dir / "err");
  const int busy =
      wait_for(spawn(LDMCTL_EXE, {"--socket", sock, "curve", measured_curve()}, dir / "out", dir / "err"));
  err = read_text(dir / "err");
  const int not_it = wait_for(spawn(LDMCTL_EXE, {"--socket", sock, "curve", "--show", measured_curve()},
                                    dir / "show.out", dir / "show.err"));
  kill(node, SIGTERM);
  wait_for(node);
  EXPECT_EQ(busy, 1) << err;
  EXPECT_NE(err.find("ldmctl: node 1 refused Curve: busy (a curve is taken at rest only"), std::string::npos)
      << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  // --show with a table the node does not have: exit 1, one line saying what each is.
  err = read_text(dir / "show.err");
  EXPECT_EQ(not_it, 1) << err;
  EXPECT_NE(
      err.find("ldmctl: node 1: the node's curve is not the table given (it has none (the model's linear "
               "gain); the table: 16 points, checksum 0x"),
      std::string::npos)
      << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  // --show and --clear contradict each other: exit 2, nothing sent.
  const int both =
      wait_for(spawn(LDMCTL_EXE, {"--socket", sock, "curve", "--show", "--clear"}, dir / "out", dir / "err"));
  err = read_text(dir / "err");
  EXPECT_EQ(both, 2) << err;
  EXPECT_NE(err.find("ldmctl: curve: --show reads the node's table, --clear removes it: not both"),
            std::string::npos)
      << err;
}

// With --params, save keeps the uploaded table: the node restarted without it (no --curve) lands
// the move as the uploaded table does.
TEST(LdmNodeCurve, SaveKeepsTheUploadedTableOverARestart) {
  Scratch dir;
  const std::string curve = measured_curve();
  const std::string params = (dir / "node.toml").string();
  const Landing first = land(dir, "first", {"--params", params}, {}, 0.0, {{"curve", curve}, {"save"}});
  ASSERT_TRUE(first.ok) << first.why;
  const std::string saved = read_text(params);
  EXPECT_NE(saved.find("curve_duty_q16 = ["), std::string::npos) << saved;
  const Landing restarted = land(dir, "restarted", {"--params", params}, {{"10"}}, 0.5);
  ASSERT_TRUE(restarted.ok) << restarted.why;
  std::printf("figure node_curve_saved_error_10mm %.4g %% (limit 0.5)\n", error_pct(restarted, 0, 10));
  EXPECT_LE(error_pct(restarted, 0, 10), 0.5);
  // The saved table over a --curve given at the start: still the saved one (the moves land alike).
  const Landing over = land(dir, "over", {"--params", params, "--curve", "-50:-30,50:30"}, {{"10"}}, 0.5);
  ASSERT_TRUE(over.ok) << over.why;
  EXPECT_NEAR(over.x_mm, restarted.x_mm, 1e-3);
}

// A start-up table cleared over CAN and saved stays cleared: restarted with the same --curve, the
// node has no table (ldmctl curve --show: none) and the move lands as the linear gain's.
TEST(LdmNodeCurve, AClearedStartUpTableStaysClearedOverARestart) {
  Scratch dir;
  const std::string curve = measured_curve();
  const std::string params = (dir / "node.toml").string();
  const Landing first =
      land(dir, "first", {"--params", params, "--curve", curve}, {}, 0.0, {{"curve", "--clear"}, {"save"}});
  ASSERT_TRUE(first.ok) << first.why;
  const std::string saved = read_text(params);
  EXPECT_NE(saved.find("curve_duty_q16 = []\ncurve_rest_nm = []\n"), std::string::npos) << saved;
  const Landing restarted =
      land(dir, "restarted", {"--params", params, "--curve", curve}, {{"10"}}, 0.5, {{"curve", "--show"}});
  ASSERT_TRUE(restarted.ok) << restarted.why;
  EXPECT_NE(restarted.before_out.find("node 1 curve: none (the model's linear gain)"), std::string::npos)
      << restarted.before_out;
  const Landing linear = land(dir, "linear", {}, {{"10"}}, 0.5);
  ASSERT_TRUE(linear.ok) << linear.why;
  std::printf("figure node_curve_cleared_saved_error_10mm %.4g %% (limit >= 1)\n",
              error_pct(restarted, 0, 10));
  EXPECT_GE(error_pct(restarted, 0, 10), 1.0);
  EXPECT_NEAR(restarted.x_mm, linear.x_mm, 1e-3);
  // Without --params' clear the same --curve is the table again.
  const Landing fresh = land(dir, "fresh", {"--curve", curve}, {{"10"}}, 0.5, {{"curve", "--show", curve}});
  ASSERT_TRUE(fresh.ok) << fresh.why;
  EXPECT_LE(error_pct(fresh, 0, 10), 0.5);
}

// --curve is ldm-sim's: the same rules, one line naming the flag.
TEST(LdmNodeCurve, BadTablesExitTwoWithOneLine) {
  const struct {
    std::string curve;
    const char* needle;
  } cases[] = {{"10:5", "--curve: curve table: 1 point: a curve needs at least 2 points"},
               {"10:5,5:6", "--curve: curve table: point 2 (5 %, 6 mm): duties must increase"},
               {"10:x,20:3", "--curve: point 1: the rest is not a number (mm)"},
               {"10,20:3", "--curve: point 1 '10' is not DUTY_PCT:MM"},
               {"", "--curve: empty"}};
  Scratch dir;
  for (const auto& c : cases) {
    const int status = wait_for(
        spawn(LDM_NODE_EXE, {"--socket", (dir / "x.sock").string(), "--node", "1", "--curve", c.curve},
              dir / "out", dir / "err"));
    const std::string err = read_text(dir / "err");
    EXPECT_EQ(status, 2) << c.curve << ": " << err;
    EXPECT_NE(err.find(c.needle), std::string::npos) << err;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  }
  const int help = wait_for(spawn(LDM_NODE_EXE, {"--help"}, dir / "out", dir / "err"));
  EXPECT_EQ(help, 0);
  EXPECT_NE(read_text(dir / "out").find("--curve"), std::string::npos);
}

}  // namespace
