// ldmctl calibrate end to end, without a kernel: `ldmctl --socket PATH calibrate` against
// `ldm-node --socket PATH` (the default plant, the full model: inductance, back-EMF, friction;
// its simulated current sense). The CSV's columns and length, its duty column in ldm-sim's
// convention (a line's duty is the one applied during the interval ending at its t_s), and its
// current against the plant replayed from rest with that duty column, tick by tick: within half a
// code without noise (an off-by-one tick would be off by a hundred codes on the doublet's edges),
// and with the noise's rms with it; the refusals, and the identification with its upload.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/sim/runner.hpp"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct Outcome {
  int status = -1;
  std::string out, err;
};

using ldm::test::read_text;
using ldm::test::spawn;
using ldm::test::wait_for;

// A scratch directory of this test's.
class Scratch : public ldm::test::Scratch {
 public:
  Scratch() : ldm::test::Scratch{"ldm-calibrate"} {}
};

// An ldm-node on a Unix socket, stopped (SIGTERM) when it goes.
class Node {
 public:
  Node(const Scratch& dir, const std::string& name, const std::vector<std::string>& extra)
      : socket_{(dir / (name + ".sock")).string()}, err_{dir / (name + ".err")} {
    std::vector<std::string> args{"--socket", socket_, "--node", "1", "--duration-s", "600", "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    pid_ = spawn(LDM_NODE_EXE, args, dir / (name + ".out"), err_);
    const auto until = Clock::now() + std::chrono::seconds(20);
    while (!fs::exists(socket_) && Clock::now() < until) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  ~Node() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      wait_for(pid_);
    }
  }
  bool up() const { return pid_ > 0 && fs::exists(socket_); }
  const std::string& socket() const { return socket_; }
  std::string log() const { return read_text(err_); }

 private:
  std::string socket_;
  fs::path err_;
  pid_t pid_ = -1;
};

Outcome ctl(const Scratch& dir, const Node& node, std::vector<std::string> args) {
  args.insert(args.begin(), {"--socket", node.socket()});
  const pid_t pid = spawn(LDMCTL_EXE, args, dir / "ctl.out", dir / "ctl.err");
  Outcome r;
  r.status = wait_for(pid);
  r.out = read_text(dir / "ctl.out");
  r.err = read_text(dir / "ctl.err");
  return r;
}
std::string show(const Outcome& r) {
  return "status " + std::to_string(r.status) + "\nstdout: " + r.out + "\nstderr: " + r.err;
}

struct Csv {
  std::string header;
  std::vector<double> t_s, duty, current_a;
};
Csv read_csv(const fs::path& p) {
  Csv c;
  std::istringstream in(read_text(p));
  std::getline(in, c.header);
  for (std::string line; std::getline(in, line);) {
    double t = 0, d = 0, i = 0;
    char comma1 = 0, comma2 = 0;
    std::istringstream fields(line);
    fields >> t >> comma1 >> d >> comma2 >> i;
    if (!fields || comma1 != ',' || comma2 != ',') throw std::runtime_error("not a CSV line: " + line);
    c.t_s.push_back(t);
    c.duty.push_back(d);
    c.current_a.push_back(i);
  }
  return c;
}

// The plant ldm-node runs by default (the full model, as ldm-sim builds it), at rest at 0.
std::unique_ptr<ldm::host::Plant> default_plant() {
  ldm::sim::RunConfig config;
  config.plant = ldm::host::default_plant();
  auto plant = ldm::host::make_full_plant(config.plant, ldm::sim::full_model_options(config));
  plant->reset({});
  return plant;
}

// The CSV's current against the plant replayed with its duty column: line k + 1's duty over the
// tick from t_k to t_k+1; line 0 at rest (the held duty 0 from the safe state). Residuals in A.
std::vector<double> residuals(const Csv& c) {
  auto plant = default_plant();
  std::vector<double> r;
  for (std::size_t k = 0; k < c.t_s.size(); ++k) {
    if (k > 0) plant->advance(c.t_s[k] - c.t_s[k - 1], c.duty[k]);
    r.push_back(c.current_a[k] - plant->state().current_a);
  }
  return r;
}

constexpr double kLsbA = 8.192 / 4096;  // ldm-node's default current sense: 12 bits over 8.192 A

TEST(LdmctlCalibrate, TheCsvIsTheRecordingInLdmSimsConventionAndMatchesThePlant) {
  Scratch dir;
  Node node{dir, "quiet", {}};
  ASSERT_TRUE(node.up()) << "ldm-node did not start: " << node.log();
  const fs::path csv = dir / "rec.csv";
  const Outcome r = ctl(dir, node, {"--timeout-s", "20", "calibrate", "--no-save", "--csv", csv.string()});
  ASSERT_EQ(r.status, 0) << show(r);
  EXPECT_NE(r.out.find("not identified (give --supply V)"), std::string::npos) << show(r);
  EXPECT_NE(r.err.find("fetched 4000 of 4000 samples"), std::string::npos) << show(r);
  const Csv c = read_csv(csv);
  EXPECT_EQ(c.header, "t_s,duty,current_a");
  // The defaults: 40 % (under the 57.97 % limit), 20 ms each way, 400 ms: 200 and 4000 ticks of 100 us.
  ASSERT_EQ(c.t_s.size(), 4000u);
  int wrong_duty = 0, wrong_time = 0;
  for (std::size_t k = 0; k < c.t_s.size(); ++k) {
    // Line 0: the duty held before (0, from the safe state); line k + 1: duty[k].
    const double want = k == 0 ? 0.0 : k <= 200 ? 0.4 : k <= 400 ? -0.4 : 0.0;
    if (std::fabs(c.duty[k] - want) > 1e-12) ++wrong_duty;
    if (std::fabs(c.t_s[k] - static_cast<double>(k) * 100e-6) > 1e-12) ++wrong_time;
  }
  EXPECT_EQ(wrong_duty, 0);
  EXPECT_EQ(wrong_time, 0);
  EXPECT_EQ(c.current_a[0], 0.0) << "at rest before the doublet";
  const std::vector<double> res = residuals(c);
  double worst = 0.0;
  for (double e : res) worst = std::max(worst, std::fabs(e));
  // The current moves by up to 0.24 A (120 codes) a tick on the doublet's edges: a sample a tick
  // early or late would be far outside this.
  double peak = 0.0;
  for (double i : c.current_a) peak = std::max(peak, std::fabs(i));
  std::printf("figure calibrate_socket_current_peak %.3f A (limit >= 1)\n", peak);
  std::printf("figure calibrate_socket_current_error %.3f codes (limit 0.6)\n", worst / kLsbA);
  EXPECT_GE(peak, 1.0);
  EXPECT_LE(worst / kLsbA, 0.6) << "the recorded current is not the plant's to the code grid";
  // The same replay with line k's duty one tick late (the CSV read as if the duty of a line
  // started at its t_s) is far off: the check above tells the two conventions apart.
  Csv shifted = c;
  for (std::size_t k = 0; k + 1 < c.duty.size(); ++k) shifted.duty[k + 1] = c.duty[k];
  double shifted_worst = 0.0;
  for (double e : residuals(shifted)) shifted_worst = std::max(shifted_worst, std::fabs(e));
  std::printf("figure calibrate_socket_current_error_one_tick_off %.1f codes (limit >= 20)\n",
              shifted_worst / kLsbA);
  EXPECT_GE(shifted_worst / kLsbA, 20.0);
}

TEST(LdmctlCalibrate, WithNoiseTheResidualIsTheSensorsNoise) {
  Scratch dir;
  Node node{dir, "noisy", {"--current-noise-ma", "5", "--adc-seed", "7", "--adc-bits", "14"}};
  ASSERT_TRUE(node.up()) << "ldm-node did not start: " << node.log();
  const fs::path csv = dir / "rec.csv";
  const Outcome r = ctl(dir, node,
                        {"--json", "--timeout-s", "20", "calibrate", "--duty-pct", "30", "--doublet-ms", "10",
                         "--record-ms", "300", "--csv", csv.string()});
  ASSERT_EQ(r.status, 0) << show(r);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("adc_bits"), 14);
  EXPECT_EQ(j.at("samples"), 3000);
  EXPECT_EQ(j.at("doublet_ticks"), 100);
  const Csv c = read_csv(csv);
  ASSERT_EQ(c.t_s.size(), 3000u);
  const std::vector<double> res = residuals(c);
  double sum = 0.0, sum2 = 0.0;
  for (double e : res) {
    sum += e;
    sum2 += e * e;
  }
  const double n = static_cast<double>(res.size());
  const double rms_ma = std::sqrt(sum2 / n) * 1e3;
  const double mean_ma = sum / n * 1e3;
  // 5 mA of noise and the 0.5 mA codes' rounding (0.144 mA rms): 5.002 mA.
  std::printf("figure calibrate_socket_noise_rms %.3f mA (limit 4.7..5.3)\n", rms_ma);
  std::printf("figure calibrate_socket_noise_mean %.3f mA (limit -0.4..0.4)\n", mean_ma);
  EXPECT_GE(rms_ma, 4.7);
  EXPECT_LE(rms_ma, 5.3);
  EXPECT_LE(std::fabs(mean_ma), 0.4);
}

// A node that is moving answers busy; what cannot fit the node's recorder, and a calibrate with
// nothing to do, are bad input (exit 2); then the identification from the coil current, with its
// upload (the node's parameters read back) but not saved.
TEST(LdmctlCalibrate, RefusalsThenTheIdentificationAndItsUpload) {
  Scratch dir;
  Node node{dir, "fit", {}};
  ASSERT_TRUE(node.up()) << "ldm-node did not start: " << node.log();
  Outcome r = ctl(dir, node, {"stages", "10:3000", "7.5"});  // 3 s at 10 % before its hold: moving
  ASSERT_EQ(r.status, 0) << show(r);
  r = ctl(dir, node, {"calibrate", "--csv", (dir / "busy.csv").string()});
  EXPECT_EQ(r.status, 1) << show(r);
  EXPECT_NE(r.err.find("refused Calibrate: busy"), std::string::npos) << show(r);
  EXPECT_FALSE(fs::exists(dir / "busy.csv"));
  r = ctl(dir, node, {"calibrate", "--record-ms", "2000", "--csv", (dir / "long.csv").string()});
  EXPECT_EQ(r.status, 2) << show(r);
  EXPECT_NE(r.err.find("beyond the node's recorder (16384 samples"), std::string::npos) << show(r);
  r = ctl(dir, node, {"calibrate"});
  EXPECT_EQ(r.status, 2) << show(r);
  EXPECT_NE(r.err.find("give --supply V"), std::string::npos) << show(r);
  r = ctl(dir, node, {"move", "5", "--wait"});
  ASSERT_EQ(r.status, 0) << show(r);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the coil itself at rest, not only its hold
  r = ctl(dir, node,
          {"--json", "--timeout-s", "30", "calibrate", "--supply", "12", "--record-ms", "1000", "--no-save"});
  ASSERT_EQ(r.status, 0) << show(r);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_NEAR(j.at("held_pct").get<double>(), 7.5, 0.01) << "the hold of 5 mm";
  const double omega = j.at("omega_rad_s").at("value").get<double>();
  const double zeta = j.at("zeta").at("value").get<double>();
  const ldm::host::PlantParams p = ldm::host::default_plant();
  const double zeta_drive = p.damping_ratio() + p.force_constant_n_per_a * p.back_emf_v_s_per_m /
                                                    p.resistance_ohm /
                                                    (2.0 * std::sqrt(p.stiffness_n_per_m * p.mass_kg));
  std::printf("figure calibrate_socket_omega_error %.2f %% (limit 2)\n",
              100.0 * (omega / p.natural_frequency_rad_s() - 1.0));
  std::printf("figure calibrate_socket_zeta_error %.4f (limit 0.05)\n", zeta - zeta_drive);
  EXPECT_NEAR(omega, p.natural_frequency_rad_s(), 0.02 * p.natural_frequency_rad_s());
  EXPECT_NEAR(zeta, zeta_drive, 0.05);
  EXPECT_EQ(j.at("saved"), false);
  r = ctl(dir, node, {"--json", "get", "omega_urad_s"});
  ASSERT_EQ(r.status, 0) << show(r);
  EXPECT_EQ(nlohmann::json::parse(r.out).at("value"), j.at("omega_urad_s"));
  r = ctl(dir, node, {"--json", "get", "zeta_ppm"});
  ASSERT_EQ(r.status, 0) << show(r);
  EXPECT_EQ(nlohmann::json::parse(r.out).at("value"), j.at("zeta_ppm"));
}

}  // namespace
