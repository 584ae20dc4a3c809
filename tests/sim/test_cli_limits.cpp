// ldm-sim's bounded work: a coil far faster than everything else runs as the quasi-static limit
// (not with work growing as 1 / L), and switching PWM is refused beyond its edge bound with the
// reason and the flags to change. The work figures themselves are checked on the plant's step
// counts in tests/host/test_plant_full.cpp.
#include <gtest/gtest.h>

#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "sim_cli.hpp"

namespace ldm::sim::test {
namespace {

void print_figure(const char* name, double value, const char* unit, double limit) {
  std::printf("figure %s %.6g %s (limit %.6g)\n", name, value, unit, limit);
}

nlohmann::json run_json(const std::vector<std::string>& args) {
  std::vector<std::string> all = args;
  all.push_back("--json");
  const CliResult r = run_sim(all);
  EXPECT_EQ(r.status, 0) << r.err;
  if (r.status != 0) return {};
  return nlohmann::json::parse(r.out);
}

TEST(CliBoundedWork, TinyInductanceRunsAsTheQuasiStaticLimit) {
  // The issue's case: before, --inductance 1e-12 ran for minutes and 1e-14 failed with "step
  // size underflow" (exit 2). Now L / R (2.8e-13 s) is far below the tick and the mechanics, so
  // the current is quasi-static: exactly the inductance-0 run, said so in the output.
  const nlohmann::json zero = run_json({"--inductance", "0", "--target-mm", "10"});
  ASSERT_FALSE(zero.is_null());
  EXPECT_EQ(zero["current_model"], "instant");
  for (const char* inductance : {"1e-14", "1e-12"}) {
    const CliResult r = run_sim({"--inductance", inductance, "--target-mm", "10", "--json"});
    ASSERT_EQ(r.status, 0) << inductance << ": " << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["current_model"], "quasi-static") << inductance;
    EXPECT_EQ(j["model"], "full");
    for (const char* key : {"final_x_m", "settling_time_s", "rise_time_s", "overshoot_pct", "stages"})
      EXPECT_EQ(j[key], zero[key]) << inductance << " " << key;
    // What ignoring the coil's lag may have moved it: L / R x the top speed, far below a nm.
    const double bound_m = j["quasi_static_bound_m"].get<double>();
    print_figure((std::string("quasi_static_bound_L") + inductance).c_str(), bound_m, "m", 1e-9);
    EXPECT_GT(bound_m, 0.0);
    EXPECT_LT(bound_m, 1e-9);
    // The work itself, in integrator steps: no more than the inductance-0 run's.
    const auto steps = j["plant_steps"].get<std::uint64_t>();
    print_figure((std::string("plant_steps_L") + inductance).c_str(), static_cast<double>(steps), "steps",
                 static_cast<double>(zero["plant_steps"].get<std::uint64_t>()));
    EXPECT_LE(steps, zero["plant_steps"].get<std::uint64_t>());
    EXPECT_GT(steps, 0u);
  }
  const CliResult summary = run_sim({"--inductance", "1e-12", "--target-mm", "10"});
  ASSERT_EQ(summary.status, 0) << summary.err;
  EXPECT_NE(summary.out.find("coil current quasi-static: L/R = 2.78e-13 s"), std::string::npos)
      << summary.out;
  // The default coil (L / R = 0.56 ms) is integrated, as before.
  const nlohmann::json integrated = run_json({"--target-mm", "10", "--duration-ms", "30"});
  ASSERT_FALSE(integrated.is_null());
  EXPECT_EQ(integrated["current_model"], "integrated");
  EXPECT_TRUE(integrated["quasi_static_bound_m"].is_null());
}

TEST(CliBoundedWork, SwitchingPwmIsRefusedBeyondTheEdgeBound) {
  // 1.2e6 edges first: the unbounded code ran it (a second or two) instead of refusing it.
  const CliResult over =
      run_sim({"--pwm-model", "switching", "--pwm-hz", "1e6", "--duration-ms", "600", "--target-mm", "10"});
  std::printf("refused as expected: 1.2e6 PWM edges, beyond the bound of 1e6\n");
  ASSERT_EQ(over.status, 2) << over.err;
  // The case: 4e9 edges, about ten minutes before.
  const CliResult r = run_sim({"--pwm-model", "switching", "--pwm-hz", "1e6", "--tick-us", "1000",
                               "--duration-ms", "2000000", "--target-mm", "10"});
  std::printf("refused as expected: 4e9 PWM edges, beyond the bound of 1e6\n");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(line_count(r.err), 1) << r.err;
  EXPECT_EQ(r.out, "");
  for (const char* text : {"--pwm-model switching: 4000000000 PWM edges", "beyond the bound of 1000000 edges",
                           "--pwm-hz", "--duration-ms", "--pwm-model averaged"})
    EXPECT_NE(r.err.find(text), std::string::npos) << "message lacks '" << text << "': " << r.err;
}

}  // namespace
}  // namespace ldm::sim::test
