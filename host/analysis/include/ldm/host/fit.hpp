// Fits the second-order model to the paper's Table 1 and reports the residuals honestly.
#pragma once

#include <array>
#include <string>

#include "ldm/host/metrics.hpp"

namespace ldm::host {

// One row of the paper's Table 1 (10 mm move), with the stated stage timings.
struct PaperRow {
  std::string name;            // "single", "dual", "triple", "quadruple"
  double t1_ms, t2_ms, t3_ms;  // stage timings as stated in the paper (unused ones 0)
  double rise_ms, settle_ms, overshoot_pct, reverse_pct;  // the paper's figures
};
const std::array<PaperRow, 4>& paper_table1();

struct FitResult {
  double omega_rad_s = 0.0;
  double zeta = 0.0;
  double duty_high = 0.0;                      // the paper's "highest possible" first-stage duty
  double gain_m_per_duty = 0.0;                // fixed by the paper: 15 % holds 10 mm
  std::array<StepMetrics, 4> model_metrics{};  // the fitted model's figures per row
  double cost = 0.0;                           // weighted sum of squared relative residuals
  double worst_nearby_cost = 0.0;              // the criterion minimised: the worst cost within +-1 % omega,
                                               // +-0.01 zeta, +-0.01 duty_high (see fit.cpp for why)
  int evaluations = 0;                         // parameter sets simulated (4 rows each)
};

// Deterministic Nelder-Mead fit over (omega, zeta, duty_high); rows simulated with the ideal plant.
// Residuals: rise and settling relative to the paper's, overshoot and reverse in percentage
// points / 100; an undefined figure (never settles within the 0.25 s run) counts as 0.25 s.
FitResult fit_table1();

}  // namespace ldm::host
