// ldm-sim's CSV on the ideal model against the paper's closed forms (eqs 7, 9, 11, 13): every
// sample within 0.1 % of the move, for plants across the firmware's range and all four kinds.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <numbers>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include "ldm/host/reference.hpp"
#include "sim_cli.hpp"

namespace ldm::sim::test {
namespace {

constexpr double kTickS = 100e-6;
constexpr double kMassKg = 0.01;
constexpr double kResistanceOhm = 3.6;
constexpr double kSupplyV = 12.0;
constexpr double kGainMPerDuty = 0.010 / 0.15;  // the paper's: 15 % holds 10 mm

struct PlantCase {
  double omega_rad_s;
  double zeta;
};

// Readable parameter in test listings (instead of the raw bytes).
void PrintTo(const PlantCase& c, std::ostream* os) {
  *os << "omega " << c.omega_rad_s << " rad/s, zeta " << c.zeta;
}

struct Row {
  double t_s, x_m, v_mps, duty, current_a;
};

std::vector<Row> parse_csv(const std::string& text, std::string& header) {
  std::istringstream in(text);
  std::getline(in, header);
  std::vector<Row> rows;
  std::string line;
  while (std::getline(in, line)) {
    Row r{};
    if (std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf", &r.t_s, &r.x_m, &r.v_mps, &r.duty, &r.current_a) !=
        5) {
      ADD_FAILURE() << "bad CSV line: " << line;
      break;
    }
    rows.push_back(r);
  }
  return rows;
}

std::string number(double v) {
  char text[40];
  std::snprintf(text, sizeof text, "%.17g", v);
  return text;
}

// A stage list shaped like the paper's kind, its timings scaled to the plant's period so every
// plant sees a comparable transient; durations are whole ticks (at least one).
struct Stage {
  double duty;
  double duration_s;  // ignored for the last (hold)
};

std::vector<Stage> shape(int stages, double period_s) {
  const auto ticks = [&](double fraction) {
    return std::max(1.0, std::round(fraction * period_s / kTickS)) * kTickS;
  };
  std::vector<Stage> list;
  if (stages >= 2) list.push_back({0.55, ticks(0.16)});
  if (stages >= 3) list.push_back({-0.55, ticks(0.07)});
  if (stages >= 4) list.push_back({0.55, ticks(0.02)});
  list.push_back({0.15, 0.0});
  return list;
}

class IdealCsvMatchesClosedForm : public testing::TestWithParam<PlantCase> {};

TEST_P(IdealCsvMatchesClosedForm, AllFourKinds) {
  const PlantCase& p = GetParam();
  const double stiffness = kMassKg * p.omega_rad_s * p.omega_rad_s;
  const double damping = 2.0 * p.zeta * p.omega_rad_s * kMassKg;
  const double force_constant = kGainMPerDuty * kResistanceOhm * stiffness / kSupplyV;
  const double period_s = 2.0 * std::numbers::pi / p.omega_rad_s;
  const host::ModelParams model{p.omega_rad_s, p.zeta, kGainMPerDuty};
  TempDir dir;

  for (int kind = 1; kind <= 4; ++kind) {
    SCOPED_TRACE("stages: " + std::to_string(kind));
    const std::vector<Stage> stages = shape(kind, period_s);
    std::string list;
    std::vector<host::DutyStep> steps;
    double t_s = 0.0;
    for (std::size_t i = 0; i < stages.size(); ++i) {
      const bool last = i + 1 == stages.size();
      // Appended piecewise: GCC 12 warns falsely (-Wrestrict) on "literal" + std::string&&.
      if (i != 0) list += ',';
      list += number(stages[i].duty * 100.0);
      if (!last) {
        list += ':';
        list += number(stages[i].duration_s * 1e3);
      }
      steps.push_back({t_s, stages[i].duty});
      t_s += stages[i].duration_s;
    }
    // Long enough to see the transient and part of the hold (after the lead); at least 50 ms.
    const double duration_s = std::max(0.05, std::round((t_s + 1.2 * period_s) / kTickS) * kTickS + 0.002);
    const auto csv = dir / ("run" + std::to_string(kind) + ".csv");
    const CliResult r = run_sim({"--mass",
                                 number(kMassKg),
                                 "--stiffness",
                                 number(stiffness),
                                 "--damping",
                                 number(damping),
                                 "--force-constant",
                                 number(force_constant),
                                 "--resistance",
                                 number(kResistanceOhm),
                                 "--supply",
                                 number(kSupplyV),
                                 "--inductance",
                                 "0",
                                 "--back-emf",
                                 "0",
                                 "--friction",
                                 "0",
                                 "--pwm-model",
                                 "averaged",
                                 "--duty-max",
                                 "100",
                                 "--stages=" + list,
                                 "--duration-ms",
                                 number(duration_s * 1e3),
                                 "--csv",
                                 csv.string(),
                                 "--json"});
    ASSERT_EQ(r.status, 0) << list << ": " << r.err;
    const nlohmann::json report = nlohmann::json::parse(r.out);
    EXPECT_EQ(report["model"], "ideal") << r.out;
    // The stages play from the application's start tick: the lead after the command (t = 0),
    // as on a board; the closed form is shifted to it.
    const double play_s = report["play_t_s"].get<double>();
    EXPECT_NEAR(play_s, std::round(play_s / kTickS) * kTickS, 1e-12) << "not on a tick";
    EXPECT_GT(play_s, 0.0);
    EXPECT_LT(play_s, 0.002) << "the lead should be a fraction of a millisecond";
    for (host::DutyStep& st : steps) st.start_s += play_s;

    std::string header;
    const std::vector<Row> rows = parse_csv(read_text(csv), header);
    EXPECT_EQ(header, "t_s,x_m,v_mps,duty,current_a");
    const auto n_ticks = static_cast<std::size_t>(std::lround(duration_s / kTickS));
    ASSERT_EQ(rows.size(), n_ticks + 1);

    const double move_m = kGainMPerDuty * stages.back().duty;  // from rest at 0 to the hold's rest
    double worst_m = 0.0;
    double worst_t_s = 0.0;
    for (std::size_t k = 0; k < rows.size(); ++k) {
      ASSERT_NEAR(rows[k].t_s, static_cast<double>(k) * kTickS, 1e-9);
      const double ref_m = host::staged_response_m(model, steps, rows[k].t_s);
      const double err_m = std::fabs(rows[k].x_m - ref_m);
      if (err_m > worst_m) {
        worst_m = err_m;
        worst_t_s = rows[k].t_s;
      }
      // Row k holds the duty applied during the tick before it (bridge quantised to 1/65535).
      if (k > 0) {
        double nominal = 0.0;
        for (const host::DutyStep& s : steps) {
          if (s.start_s <= rows[k - 1].t_s + 1e-9) nominal = s.duty;
        }
        ASSERT_NEAR(rows[k].duty, nominal, 2.0 / 65535.0) << "at t = " << rows[k].t_s;
        // Ideal model: the current follows the duty, i = u V / R.
        ASSERT_NEAR(rows[k].current_a, rows[k].duty * kSupplyV / kResistanceOhm, 1e-9);
      }
    }
    EXPECT_LE(worst_m, 1e-3 * std::fabs(move_m))
        << "worst " << worst_m * 1e3 << " mm at t = " << worst_t_s * 1e3 << " ms of a " << move_m * 1e3
        << " mm move, stages " << list;
  }
}

// omega across 5..500 rad/s and zeta across 0..0.95 (the closed form is for zeta < 1).
const PlantCase kPlants[] = {
    {5.0, 0.0},   {5.0, 0.5},    {5.0, 0.95},  {40.0, 0.0},  {42.0, 0.78},
    {120.0, 0.2}, {120.0, 0.95}, {500.0, 0.0}, {500.0, 0.3}, {500.0, 0.95},
};

std::string plant_name(const testing::TestParamInfo<PlantCase>& info) {
  char text[64];
  std::snprintf(text, sizeof text, "omega%g_zeta%g", info.param.omega_rad_s, info.param.zeta * 100.0);
  return text;
}

INSTANTIATE_TEST_SUITE_P(Plants, IdealCsvMatchesClosedForm, testing::ValuesIn(kPlants), plant_name);

}  // namespace
}  // namespace ldm::sim::test
