// `ldm-sim robustness`: the sweep of the true omega over -20..+20 % on the default and the lightly
// damped plant.
// - its worst cases are those of single ldm-sim runs of the same configuration (recomputed here
//   from the mass factors the JSON lists, one spot check per plant: ZVD over +-10 %);
// - on the light plant ZVD's worst settling over +-10 % is far below the optimal move's;
// - the files exist and parse; a bad --out or bad input fails cleanly, and without matplotlib
//   the command says to install it after writing the CSVs.
// Runs with --points 5 (-20, -10, 0, 10, 20 %) to keep the suite quick.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "sim_cli.hpp"

namespace ldm::sim::test {
namespace {

void figure(const std::string& name, double value, const char* unit, double limit) {
  std::printf("figure %s %.6g %s (limit %.6g)\n", name.c_str(), value, unit, limit);
}
// A figure reported for comparison, with no limit of its own.
void figure(const std::string& name, double value, const char* unit) {
  std::printf("figure %s %.6g %s (limit NONE)\n", name.c_str(), value, unit);
}

std::string system_python() { return access("/usr/bin/python3", X_OK) == 0 ? "/usr/bin/python3" : "python3"; }

bool python_has_matplotlib() {
  const std::string command = system_python() + " -c 'import matplotlib' >/dev/null 2>&1";
  return std::system(command.c_str()) == 0;
}

// The flags of the sweep's plants as a single run takes them (README, "ldm-sim robustness").
std::vector<std::string> plant_flags(const std::string& plant) {
  if (plant == "default") return {"--target-mm", "10", "--duration-ms", "500"};
  return {"--mass",       "0.01", "--stiffness", "100", "--damping",     "0.1", "--force-constant", "0.3",
          "--resistance", "3.6",  "--supply",    "12",  "--inductance",  "0",   "--back-emf",       "0",
          "--friction",   "0",    "--target-mm", "5",   "--duration-ms", "1000"};
}

// A single run's settling time: +inf when it never settles (null in the JSON).
double single_run_settling(const std::string& plant, const std::string& profile, double mass) {
  char factor[64];
  std::snprintf(factor, sizeof factor, "mass=%.17g", mass);
  std::vector<std::string> args = plant_flags(plant);
  args.insert(args.end(), {"--profile", profile, "--true-scale", factor, "--json"});
  const CliResult r = run_sim(args);
  EXPECT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out, nullptr, false);
  if (j.is_discarded() || !j.contains("settling_time_s")) {
    ADD_FAILURE() << "not the JSON report: " << r.out;
    return std::nan("");
  }
  return j["settling_time_s"].is_number() ? j["settling_time_s"].get<double>()
                                          : std::numeric_limits<double>::infinity();
}

const nlohmann::json* find_by(const nlohmann::json& list, const char* key, const std::string& value) {
  for (const auto& item : list)
    if (item[key] == value) return &item;
  return nullptr;
}

// The worst settling over +-range from the report: +inf when a run never settled.
double worst_settling(const nlohmann::json& profile, double range_pct) {
  for (const auto& r : profile["ranges"]) {
    if (r["range_pct"].get<double>() != range_pct) continue;
    return r["settled"].get<bool>() ? r["worst_settling_s"].get<double>()
                                    : std::numeric_limits<double>::infinity();
  }
  ADD_FAILURE() << "no range " << range_pct;
  return std::nan("");
}

class Robustness : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    result_ = new CliResult(
        run_sim({"robustness", "--points", "5", "--no-bound", "--out", (*dir_ / "out").string()}));
  }
  static void TearDownTestSuite() {
    delete result_;
    delete dir_;
  }
  static std::filesystem::path out() { return *dir_ / "out"; }
  static std::optional<nlohmann::json> report() {
    const auto j = nlohmann::json::parse(read_text(out() / "robustness.json"), nullptr, false);
    if (j.is_discarded()) return std::nullopt;
    return j;
  }
  static TempDir* dir_;
  static CliResult* result_;
};
TempDir* Robustness::dir_ = nullptr;
CliResult* Robustness::result_ = nullptr;

TEST_F(Robustness, RunsAndWritesEveryFile) {
  ASSERT_TRUE(python_has_matplotlib())
      << system_python() << " cannot import matplotlib: install python3-matplotlib";
  ASSERT_EQ(result_->status, 0) << result_->err << result_->out;
  // Progress: a line per plant on stderr.
  EXPECT_EQ(line_count(result_->err), 2) << result_->err;
  for (const char* text :
       {"default plant", "lightly damped plant", "| zvd", "| quadruple", "| robust_10",
        "n/a (zeta 0.83 beyond EI's 0.4)", "n/a (the paper's timings are for the default plant)",
        "worst settling +-10 %", "worst overshoot +-20 %"})
    EXPECT_NE(result_->out.find(text), std::string::npos) << "output lacks '" << text << "'\n"
                                                          << result_->out;
  const std::string md = read_text(out() / "robustness.md");
  EXPECT_NE(md.find("| optimal"), std::string::npos) << md;
  EXPECT_NE(md.find("|---"), std::string::npos) << md;
  ASSERT_TRUE(report());
  EXPECT_EQ((*report())["points"], 5);
  for (const char* plant : {"default", "light"}) {
    const std::string csv = read_text(out() / ("settling_" + std::string(plant) + ".csv"));
    EXPECT_EQ(line_count(csv), 6) << csv;  // header and 5 points
    EXPECT_EQ(csv.rfind("omega_error_pct,optimal_settling_ms,robust_5_settling_ms,robust_10_settling_ms,"
                        "robust_20_settling_ms,zv_settling_ms,zvd_settling_ms",
                        0),
              0u)
        << csv;
    const auto png = out() / ("robustness_" + std::string(plant) + ".png");
    const std::string bytes = read_text(png);
    EXPECT_GT(bytes.size(), 1000u) << png;
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << png << " is not a PNG";
  }
}

// The table's worst case over +-10 % for ZVD is the largest of the single runs at those points.
TEST_F(Robustness, WorstCaseIsTheMaxOfSingleRuns) {
  ASSERT_EQ(result_->status, 0) << result_->err;
  const auto j = report();
  ASSERT_TRUE(j);
  for (const char* name : {"default", "light"}) {
    SCOPED_TRACE(name);
    const nlohmann::json* plant = find_by((*j)["plants"], "plant", name);
    ASSERT_NE(plant, nullptr);
    const nlohmann::json* zvd = find_by((*plant)["profiles"], "profile", "zvd");
    ASSERT_NE(zvd, nullptr);
    const auto errors = (*plant)["omega_error_pct"].get<std::vector<double>>();
    const auto masses = (*plant)["mass_scale"].get<std::vector<double>>();
    ASSERT_EQ(errors.size(), 5u);
    double worst = 0.0;
    int runs = 0;
    for (std::size_t i = 0; i < errors.size(); ++i) {
      if (std::fabs(errors[i]) > 10.0 + 1e-9) continue;
      // omega_true = (1 + e) omega through the mass alone.
      EXPECT_NEAR(masses[i], 1.0 / std::pow(1.0 + errors[i] / 100.0, 2), 1e-15);
      const double s = single_run_settling(name, "zvd", masses[i]);
      const auto& listed = (*zvd)["settling_s"][i];
      EXPECT_EQ(listed.is_number() ? listed.get<double>() : std::numeric_limits<double>::infinity(), s)
          << "point " << errors[i] << " %";
      worst = std::max(worst, s);
      ++runs;
    }
    EXPECT_EQ(runs, 3);
    const double table = worst_settling(*zvd, 10.0);
    figure(std::string("robustness_") + name + "_zvd_worst_settling_10pct_minus_single_runs",
           (table - worst) * 1e3, "ms", 0.0);
    EXPECT_EQ(table, worst);
  }
}

TEST_F(Robustness, ZvdFarMoreRobustThanTheOptimalMoveOnTheLightPlant) {
  ASSERT_EQ(result_->status, 0) << result_->err;
  const auto j = report();
  ASSERT_TRUE(j);
  const nlohmann::json* light = find_by((*j)["plants"], "plant", "light");
  ASSERT_NE(light, nullptr);
  const double zvd = worst_settling(*find_by((*light)["profiles"], "profile", "zvd"), 10.0);
  const double opt = worst_settling(*find_by((*light)["profiles"], "profile", "optimal"), 10.0);
  figure("robustness_light_optimal_worst_settling_10pct", opt * 1e3, "ms");
  figure("robustness_light_zvd_worst_settling_10pct", zvd * 1e3, "ms", 0.25 * opt * 1e3);
  EXPECT_LT(zvd, 0.25 * opt);
}

// The minimax bound (host/robust's LP, tested there) wired into the table: on the lightly damped
// plant a bound per range, never shorter for a wider range, and a ratio column in the table; on
// the default plant (the full model, not the LP's) none.
TEST(RobustnessBound, EachRangeHasABoundAndEveryRowItsRatio) {
  TempDir dir;
  const CliResult r = run_sim({"robustness", "--points", "3", "--out", (dir / "out").string()});
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(read_text(dir / "out" / "robustness.json"));
  double previous = 0.0;
  for (const auto& plant : j["plants"]) {
    for (const auto& b : plant["minimax_bound"]) {
      if (plant["plant"] == "default") {
        EXPECT_TRUE(b["minimax_bound_s"].is_null());
        continue;
      }
      ASSERT_TRUE(b["minimax_bound_s"].is_number()) << b.dump();
      const double s = b["minimax_bound_s"].get<double>();
      figure("robustness_light_minimax_bound_" +
                 std::to_string(static_cast<int>(b["range_pct"].get<double>())) + "pct",
             s * 1e3, "ms");
      EXPECT_GE(s, previous) << "a wider set has a shorter bound";
      EXPECT_GT(s, 0.0);
      previous = s;
    }
  }
  EXPECT_NE(r.out.find("ratio to the minimax bound +-10 %"), std::string::npos) << r.out;
}

TEST(RobustnessErrors, AFileInPlaceOfTheDirectoryExitsOneWithOneLine) {
  TempDir dir;
  write_text(dir / "a-file", "x");
  for (const auto& out : {dir / "a-file", dir / "a-file" / "sub", dir / "no" / "such"}) {
    const CliResult r = run_sim({"robustness", "--points", "3", "--no-bound", "--out", out.string()});
    EXPECT_EQ(r.status, 1) << r.err;
    EXPECT_EQ(line_count(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("ldm-sim: robustness: ", 0), 0u) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
  }
}

TEST(RobustnessErrors, BadInputExitsTwo) {
  const std::vector<std::vector<std::string>> bad{
      {"robustness", "--bogus"},       {"robustness", "--points", "4"}, {"robustness", "--points", "1"},
      {"robustness", "--points", "x"}, {"robustness", "--out", ""},     {"--target-mm", "5", "robustness"}};
  for (const auto& args : bad) {
    const CliResult r = run_sim(args);
    EXPECT_EQ(r.status, 2) << args.back() << ": " << r.err;
    EXPECT_EQ(line_count(r.err), 1) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
  }
}

TEST(RobustnessErrors, HelpNamesTheOptions) {
  const CliResult r = run_sim({"robustness", "--help"});
  EXPECT_EQ(r.status, 0) << r.err;
  for (const char* text : {"--points", "--out", "python3-matplotlib", "settling_<plant>.csv"})
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
}

// Without matplotlib: exit 1 saying to install it, with the tables, JSON and CSVs written.
TEST(RobustnessErrors, WithoutMatplotlibSaysToInstallItAfterTheCsvs) {
  TempDir dir;
  // The child inherits the environment; each test runs in its own process (gtest_discover_tests).
  ASSERT_EQ(setenv("LDM_PYTHON", "/nonexistent/python3", 1), 0);
  const CliResult r = run_sim({"robustness", "--points", "3", "--no-bound", "--out", (dir / "out").string()});
  unsetenv("LDM_PYTHON");
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find("install python3-matplotlib"), std::string::npos) << r.err;
  for (const char* file : {"robustness.md", "robustness.json", "settling_default.csv", "settling_light.csv"})
    EXPECT_TRUE(std::filesystem::exists(dir / "out" / file)) << file;
  EXPECT_FALSE(std::filesystem::exists(dir / "out" / "robustness_light.png"));
}

// --profile robust takes its uncertainty set from the --plant file's [identified] table (as
// `ldm-sim identify --out` writes it) when no flag gives it: the ~95 % interval, t quantile x
// standard error, relative to the identified value; a flag wins; a set beyond 50 % is refused
// with the table named.
TEST(RobustFromIdentified, TheIntervalsOfThePlantFileAreTheSet) {
  TempDir dir;
  const auto plant = [&](double omega_stderr) {
    const auto path = dir / ("plant_" + std::to_string(static_cast<int>(omega_stderr * 10)) + ".toml");
    write_text(
        path,
        "[plant]\nmass_kg = 0.01\nstiffness_n_per_m = 100.0\ndamping_ns_per_m = 0.1\n"
        "force_constant_n_per_a = 0.3\nresistance_ohm = 3.6\nsupply_v = 12.0\ninductance_h = 0.0\n"
        "back_emf_v_s_per_m = 0.0\nfriction_n = 0.0\n\n[identified]\nomega_rad_s = 100.0\n"
        "omega_rad_s_stderr = " +
            std::to_string(omega_stderr) +
            "\nzeta = 0.05\nzeta_stderr = 0.0\ngain_m_per_duty = 0.01\n"
            "gain_m_per_duty_stderr = 1e-5\noffset_m = 0.0\noffset_m_stderr = 0.0\nt_quantile = 2.0\n");
    return path.string();
  };
  const std::string p5 = plant(2.5);  // 2 x 2.5 / 100: omega +-5 %
  CliResult r = run_sim({"--plant", p5, "--profile", "robust", "--target-mm", "5", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  auto j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_NEAR(j["robust"]["omega_pct"].get<double>(), 5.0, 1e-9);
  EXPECT_EQ(j["robust"]["zeta_pct"].get<double>(), 0.0);
  EXPECT_EQ(j["robust"]["uncertainty_from"], p5);
  std::printf("figure robust_from_identified_omega_pct %.6g %% (limit 5)\n",
              j["robust"]["omega_pct"].get<double>());

  r = run_sim(
      {"--plant", p5, "--profile", "robust", "--target-mm", "5", "--robust-omega-pct", "7", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  j = nlohmann::json::parse(r.out, nullptr, false);
  EXPECT_EQ(j["robust"]["omega_pct"].get<double>(), 7.0);
  EXPECT_EQ(j["robust"]["zeta_pct"].get<double>(), 0.0);  // still the table's

  r = run_sim({"--plant", plant(30.0), "--profile", "robust", "--target-mm", "5"});
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(line_count(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("the omega uncertainty 60 % is outside 0..50 % (from the [identified] table of"),
            std::string::npos)
      << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
}

}  // namespace
}  // namespace ldm::sim::test
