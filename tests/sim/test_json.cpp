// ldm-sim --json: one parseable object with the metrics and stages; the optimal profile on the
// default plant beats the paper's quadruple stage, up, down and when retargeted mid-move.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "ldm/host/plant.hpp"
#include "sim_cli.hpp"

namespace ldm::sim::test {
namespace {

// The paper's best (quadruple stage) settles in 32 ms; the optimal profile must beat it by 20 %.
constexpr double kPaperQuadrupleSettleS = 0.032;
const std::vector<std::string> kIdeal{"--inductance", "0", "--back-emf", "0", "--friction", "0"};

std::vector<std::string> operator+(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Runs ldm-sim --json; the parsed object, or nothing (with the failure recorded).
std::optional<nlohmann::json> run_json(const std::vector<std::string>& args) {
  const CliResult r = run_sim(args + std::vector<std::string>{"--json"});
  EXPECT_EQ(r.status, 0) << r.err;
  if (r.status != 0) return std::nullopt;
  EXPECT_EQ(line_count(r.out), 1) << "--json prints one object on one line";
  EXPECT_EQ(r.err, "");
  try {
    return nlohmann::json::parse(r.out);
  } catch (const nlohmann::json::exception& e) {
    ADD_FAILURE() << "not JSON: " << e.what() << "\n" << r.out;
    return std::nullopt;
  }
}

// A figure that must be defined: NaN (JSON null) fails every comparison below.
double figure(const nlohmann::json& j, const char* key) {
  return j.at(key).is_number() ? j.at(key).get<double>() : std::nan("");
}

// The figures and the stages, for failure messages.
std::string brief(const nlohmann::json& j) {
  nlohmann::json b;
  for (const char* key : {"model", "rise_time_s", "settling_time_s", "overshoot_pct", "reverse_pct",
                          "steady_state_error_pct", "start_m", "target_m", "final_x_m", "stages"})
    b[key] = j.value(key, nlohmann::json());
  return b.dump();
}

void expect_beats_paper(const nlohmann::json& j) {
  EXPECT_LT(figure(j, "settling_time_s"), 0.8 * kPaperQuadrupleSettleS) << brief(j);
  EXPECT_LE(figure(j, "overshoot_pct"), 1.0) << brief(j);
  EXPECT_LE(figure(j, "reverse_pct"), 0.5) << brief(j);
  EXPECT_LE(figure(j, "steady_state_error_pct"), 0.5) << brief(j);
}

TEST(JsonReport, HasTheMetricsAndTheStagesPlayed) {
  const auto j = run_json({"--target-mm", "10"});
  ASSERT_TRUE(j);
  for (const char* key : {"rise_time_s", "settling_time_s", "overshoot_pct", "reverse_pct",
                          "steady_state_error_pct", "target_m", "start_m", "final_x_m"}) {
    ASSERT_TRUE(j->contains(key)) << key;
    EXPECT_TRUE((*j)[key].is_number()) << key << ": " << (*j)[key];
  }
  EXPECT_EQ((*j)["model"], "full");  // the default plant has inductance, back-EMF and friction
  EXPECT_EQ((*j)["profile"], "optimal");
  EXPECT_DOUBLE_EQ((*j)["target_m"].get<double>(), 0.010);
  const auto& stages = (*j)["stages"];
  ASSERT_TRUE(stages.is_array());
  ASSERT_GE(stages.size(), 3u);  // drive, reverse, hold at least
  for (const auto& s : stages) {
    ASSERT_TRUE(s.contains("duty_pct") && s.contains("duration_s")) << s;
    EXPECT_LE(std::fabs(s["duty_pct"].get<double>()), (*j)["duty_max_pct"].get<double>() + 1e-9) << s;
  }
  EXPECT_GT(stages[0]["duty_pct"].get<double>(), 0.0);  // toward the target first
  EXPECT_GT(stages[0]["duration_s"].get<double>(), 0.0);
  EXPECT_EQ(stages.back()["duration_s"].get<double>(), 0.0);         // the hold
  EXPECT_NEAR(stages.back()["duty_pct"].get<double>(), 15.0, 0.01);  // 15 % holds 10 mm
  ASSERT_EQ((*j)["moves"].size(), 1u);
  EXPECT_EQ((*j)["moves"][0]["stages"], stages);
}

TEST(JsonReport, PaperKindReportsItsStages) {
  const auto j = run_json(kIdeal + std::vector<std::string>{"--target-mm", "10", "--profile", "quadruple",
                                                            "--t1-ms", "20", "--t2-ms", "8", "--t3-ms", "2"});
  ASSERT_TRUE(j);
  const auto& st = (*j)["stages"];
  ASSERT_EQ(st.size(), 4u);
  const double limit = (*j)["duty_max_pct"].get<double>();
  const double expected[][2] = {{limit, 0.020}, {-limit, 0.008}, {limit, 0.002}, {15.0, 0.0}};
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_NEAR(st[i]["duty_pct"].get<double>(), expected[i][0], 0.01) << i;
    EXPECT_NEAR(st[i]["duration_s"].get<double>(), expected[i][1], 1e-9) << i;
  }
  EXPECT_EQ((*j)["model"], "ideal");
}

// The full model (L, back-EMF, friction, the default plant as given) is not what the plan
// assumes: the issue asks for overshoot under 5 %; friction alone may hold the coil up to
// friction / k from its rest point, so the steady-state bound widens by that much.
void expect_full_model_bounds(const nlohmann::json& j) {
  const ldm::host::PlantParams p = ldm::host::default_plant();
  const double move_m = std::fabs(j.at("target_m").get<double>() - j.at("start_m").get<double>());
  const double friction_band_pct = 100.0 * p.friction_n / p.stiffness_n_per_m / move_m;
  EXPECT_EQ(j.at("model"), "full");
  EXPECT_LT(figure(j, "settling_time_s"), 0.8 * kPaperQuadrupleSettleS) << brief(j);
  EXPECT_LT(figure(j, "overshoot_pct"), 5.0) << brief(j);
  EXPECT_LE(figure(j, "steady_state_error_pct"), 0.5 + friction_band_pct) << brief(j);
}

TEST(OptimalProfile, BeatsThePaperOnTheDefaultPlant) {
  const auto j = run_json({"--profile", "optimal", "--target-mm", "10"});
  ASSERT_TRUE(j);
  expect_full_model_bounds(*j);
}

TEST(OptimalProfile, BeatsThePaperOnTheIdealDefaultPlant) {
  const auto j = run_json(kIdeal + std::vector<std::string>{"--profile", "optimal", "--target-mm", "10"});
  ASSERT_TRUE(j);
  expect_beats_paper(*j);
}

TEST(OptimalProfile, DownwardMoveOnTheDefaultPlant) {
  const auto j = run_json({"--from-mm", "10", "--target-mm", "2"});
  ASSERT_TRUE(j);
  EXPECT_LT((*j)["stages"][0]["duty_pct"].get<double>(), 0.0);  // toward the target first
  expect_full_model_bounds(*j);
}

TEST(OptimalProfile, SwitchingPwmOnTheDefaultPlantStaysUnderFivePercentOvershoot) {
  const auto j = run_json({"--target-mm", "10", "--pwm-model", "switching", "--pwm-hz", "20000"});
  ASSERT_TRUE(j);
  EXPECT_EQ((*j)["pwm_model"], "switching");
  expect_full_model_bounds(*j);
}

TEST(OptimalProfile, DownwardMoveOnTheIdealDefaultPlant) {
  const auto j = run_json(kIdeal + std::vector<std::string>{"--from-mm", "10", "--target-mm", "2"});
  ASSERT_TRUE(j);
  expect_beats_paper(*j);
}

// Velocity in the CSV at t_s (the sample on that tick).
double velocity_at(const std::string& csv_text, double t_s) {
  std::istringstream in(csv_text);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    double t = 0, x = 0, v = 0;
    if (std::sscanf(line.c_str(), "%lf,%lf,%lf", &t, &x, &v) == 3 && std::fabs(t - t_s) < 1e-9) return v;
  }
  return std::nan("");
}

// "0:10,15:4": the retarget at 15 ms lands while the coil is still moving up toward 10 mm.
void check_retarget(const std::vector<std::string>& plant_flags, bool ideal) {
  TempDir dir;
  const auto csv = dir / "moves.csv";
  const auto j =
      run_json(plant_flags + std::vector<std::string>{"--moves", "0:10,15:4", "--csv", csv.string()});
  ASSERT_TRUE(j);
  const auto& moves = (*j)["moves"];
  ASSERT_EQ(moves.size(), 2u);
  EXPECT_NEAR(moves[1]["t_s"].get<double>(), 0.015, 1e-12);
  EXPECT_DOUBLE_EQ(moves[1]["target_m"].get<double>(), 0.004);
  const double start_m = moves[1]["start_m"].get<double>();
  EXPECT_GT(start_m, 0.001);
  EXPECT_LT(start_m, 0.009);
  EXPECT_GT(velocity_at(read_text(csv), 0.015), 0.1) << "the retarget should land mid-move";
  EXPECT_DOUBLE_EQ((*j)["target_m"].get<double>(), 0.004);
  EXPECT_DOUBLE_EQ((*j)["start_m"].get<double>(), start_m);

  // At rest at the end, on the final target.
  std::istringstream in(read_text(csv));
  std::string line, last;
  while (std::getline(in, line)) last = line;
  double t = 0, x = 0, v = 0;
  ASSERT_EQ(std::sscanf(last.c_str(), "%lf,%lf,%lf", &t, &x, &v), 3) << last;
  EXPECT_LT(std::fabs(v), 1e-4) << "still moving at the end";
  const double move_m = std::fabs(0.004 - start_m);
  if (ideal) {
    EXPECT_LE(figure(*j, "steady_state_error_pct"), 0.5) << brief(*j);
    EXPECT_LT(figure(*j, "settling_time_s"), 0.8 * kPaperQuadrupleSettleS) << brief(*j);
  } else {
    // Coulomb friction holds the coil anywhere within friction / stiffness of the rest point.
    const double deadband_m =
        (*j)["plant"]["friction_n"].get<double>() / (*j)["plant"]["stiffness_n_per_m"].get<double>();
    EXPECT_LE(std::fabs(x - 0.004), deadband_m + 0.005 * move_m) << brief(*j);
  }
}

TEST(OptimalProfile, RetargetMidMoveEndsAtRestOnTheFinalTargetIdeal) { check_retarget(kIdeal, true); }
TEST(OptimalProfile, RetargetMidMoveEndsAtRestOnTheFinalTargetDefaultPlant) { check_retarget({}, false); }

}  // namespace
}  // namespace ldm::sim::test
