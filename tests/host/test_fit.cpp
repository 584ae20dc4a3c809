// Tests of the Table 1 fit: the table as stated, the fit's quality bounds, and that the committed
// default plant is the fit's result (so the documented numbers cannot drift from it).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "ldm/host/fit.hpp"
#include "ldm/host/plant.hpp"

namespace ldm::host {
namespace {

TEST(PaperTable1, RowsAndTimingsAsStated) {
  const auto& rows = paper_table1();
  EXPECT_EQ(rows[0].name, "single");
  EXPECT_EQ(rows[3].name, "quadruple");
  EXPECT_DOUBLE_EQ(rows[1].t1_ms, 20.0);
  EXPECT_DOUBLE_EQ(rows[2].t2_ms, 8.0);
  EXPECT_DOUBLE_EQ(rows[3].t3_ms, 2.0);
  EXPECT_DOUBLE_EQ(rows[0].rise_ms, 50.0);
  EXPECT_DOUBLE_EQ(rows[0].settle_ms, 70.0);
  EXPECT_DOUBLE_EQ(rows[1].overshoot_pct, 80.0);
  EXPECT_DOUBLE_EQ(rows[2].reverse_pct, 8.0);
  EXPECT_DOUBLE_EQ(rows[3].settle_ms, 32.0);
  EXPECT_TRUE(std::isnan(rows[1].reverse_pct));  // not stated by the paper
}

// One row of Table 1 on the given plant at the fit's 100 us grid for 0.25 s.
StepMetrics row_metrics(const PlantParams& params, const PaperRow& row, double duty_high) {
  const auto plant = make_ideal_plant(params);
  plant->reset({});
  std::vector<double> t_s{0.0};
  std::vector<double> x_m{0.0};
  const int end1 = static_cast<int>(std::lround(row.t1_ms * 10.0));
  const int end2 = end1 + static_cast<int>(std::lround(row.t2_ms * 10.0));
  const int end3 = end2 + static_cast<int>(std::lround(row.t3_ms * 10.0));
  for (int k = 0; k < 2500; ++k) {
    const double duty = k < end1 ? duty_high : k < end2 ? -duty_high : k < end3 ? duty_high : 0.15;
    plant->advance(1e-4, duty);
    t_s.push_back((k + 1) * 1e-4);
    x_m.push_back(plant->state().x_m);
  }
  return step_metrics(t_s, x_m, 0.0, 0.0, 0.010);
}

// One test, because the fit takes a few seconds under the sanitizers and ctest runs every test
// case in its own process.
TEST(FitTable1, HonestFitThatIsTheDefaultPlant) {
  const FitResult r = fit_table1();
  // Bounds a little above what the fit reaches (plain cost 0.7171, worst nearby 0.7692); they
  // catch a broken search or metric. The needle minimum of the plain cost is 0.6231.
  EXPECT_LT(r.cost, 0.73);
  EXPECT_LT(r.worst_nearby_cost, 0.78);
  EXPECT_GE(r.worst_nearby_cost, r.cost);
  EXPECT_GT(r.cost, 0.3);  // an implausibly good fit would mean the cost lost a term
  EXPECT_GT(r.duty_high, 0.15);
  EXPECT_LE(r.duty_high, 1.0);
  EXPECT_GE(r.zeta, 0.0);
  EXPECT_LE(r.zeta, 1.5);
  EXPECT_GE(r.omega_rad_s, 5.0);
  EXPECT_LE(r.omega_rad_s, 500.0);
  EXPECT_DOUBLE_EQ(r.gain_m_per_duty, 0.010 / 0.15);
  EXPECT_GT(r.evaluations, 0);

  // Report the residuals: the point of this fit is to be honest about them.
  std::printf(
      "fit: omega %.10g rad/s, zeta %.10g, duty_high %.10g, cost %.6g (worst nearby %.6g),"
      " %d evaluations\n",
      r.omega_rad_s, r.zeta, r.duty_high, r.cost, r.worst_nearby_cost, r.evaluations);
  std::printf("%-10s %16s %18s %14s %14s\n", "row", "rise ms", "settle ms", "OS %", "reverse %");
  for (std::size_t i = 0; i < 4; ++i) {
    const PaperRow& row = paper_table1()[i];
    const StepMetrics& m = r.model_metrics[i];
    std::printf("%-10s %6.1f vs %6.2f %7.1f vs %7.2f %5.1f vs %5.2f %5.1f vs %5.2f\n", row.name.c_str(),
                row.rise_ms, m.rise_time_s * 1e3, row.settle_ms, m.settling_time_s * 1e3, row.overshoot_pct,
                m.overshoot_pct, row.reverse_pct, m.reverse_pct);
  }

  {
    SCOPED_TRACE("the default plant is the fit");
    const PlantParams p = default_plant();
    // The committed constants are the fit's result printed to 10 significant digits.
    EXPECT_NEAR(p.natural_frequency_rad_s(), r.omega_rad_s, 1e-8 * r.omega_rad_s);
    EXPECT_NEAR(p.damping_ratio(), r.zeta, 1e-8);
    EXPECT_NEAR(p.gain_m_per_duty(), r.gain_m_per_duty, 1e-12 * r.gain_m_per_duty);
    EXPECT_NEAR(default_duty_max(), r.duty_high, 1e-8);
  }
  {
    // Re-simulate the rows on the default plant (the ideal plant ignores its inductance,
    // back-EMF, friction and stops) and compare with the figures the fit reports.
    SCOPED_TRACE("the reported figures are the default plant's");
    for (std::size_t i = 0; i < 4; ++i) {
      const PaperRow& row = paper_table1()[i];
      const StepMetrics m = row_metrics(default_plant(), row, default_duty_max());
      const StepMetrics& f = r.model_metrics[i];
      EXPECT_NEAR(m.rise_time_s, f.rise_time_s, 1e-6) << row.name;
      EXPECT_NEAR(m.settling_time_s, f.settling_time_s, 1e-5) << row.name;
      EXPECT_NEAR(m.overshoot_pct, f.overshoot_pct, 1e-3) << row.name;
      EXPECT_NEAR(m.reverse_pct, f.reverse_pct, 1e-3) << row.name;
    }
  }
  {
    // Why the fit minimises the worst nearby cost: the figures must not hinge on an excursion
    // just touching the 2 % band. A 0.5 % change of the spring moves no settling time by more
    // than a few milliseconds (at the plain cost's needle the quadruple's jumps 33 -> 70 ms).
    SCOPED_TRACE("the default plant's figures are robust");
    for (const double scale : {0.995, 1.005}) {
      PlantParams p = default_plant();
      p.stiffness_n_per_m *= scale;
      p.force_constant_n_per_a *= scale;  // keep the gain: 15 % still holds 10 mm
      for (std::size_t i = 0; i < 4; ++i) {
        const PaperRow& row = paper_table1()[i];
        const StepMetrics m = row_metrics(p, row, default_duty_max());
        EXPECT_NEAR(m.settling_time_s, r.model_metrics[i].settling_time_s, 0.004)
            << row.name << " stiffness x" << scale;
      }
    }
  }
  {
    // Pin the qualitative outcome: the single and quadruple rows come close, while at the
    // compromise the dual row's overshoot and the triple row's settling stay far off.
    SCOPED_TRACE("the residuals");
    const auto& m = r.model_metrics;
    EXPECT_NEAR(m[0].rise_time_s, 0.050, 0.010);
    EXPECT_NEAR(m[3].settling_time_s, 0.032, 0.005);
    EXPECT_LT(m[1].overshoot_pct, 70.0);     // the paper: 80 %
    EXPECT_GT(m[2].settling_time_s, 0.100);  // the paper: 75 ms
  }
}

}  // namespace
}  // namespace ldm::host
