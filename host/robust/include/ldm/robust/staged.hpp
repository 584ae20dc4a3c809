// The robust planner: the fastest staged duty profile (at most max_stages stages, the firmware's
// Profile::kCapacity, so any target plays it like an uploaded profile) that settles every plant
// of an uncertainty set (omega within +-P %, zeta within +-Z % of the model's) inside the band
// from its settling tick on, for ever, with the overshoot allowance never exceeded.
//
// Method (a minimax LP over a sampled set, as host/robust's bound, restricted to what the
// firmware plays): the duty is max_stages - 1 blocks of B ticks each, free in [-L, L], then the
// hold for ever. For one B the positions of every design plant at every tick are affine in the
// block duties (exact zero-order-hold discrete model), so "settled by K" is a small dense
// feasibility LP (GLPK, dual simplex warm-started across K; its rows by constraint generation: a
// row every 32 ticks, then the ticks a replay finds outside the bounds, until none is);
// bisection over K gives the best K for that B, and a scan over B the best staged profile: every
// B up to 16 ticks, then steps of B / 16, up to a free part of two periods of the slowest plant
// or a block of a third of the best K so far, then every B within a step of the best (K(B) is
// irregular: it drops where K meets a block boundary). A B is only bisected when it beats the
// best K so far. One last LP at the best K minimises sum |u_i - hold| over the blocks from K on,
// so the profile stops working soon after it settles. The design set is denser than the sweep a
// user reads (9 omega points over +-P %, times 3 zeta points over +-Z % when Z > 0) and the band
// and overshoot are tightened by a guard of 0.2 % of the move, so the plants between the samples
// stay inside them too (the tests check plants the planner was not designed on). Every verdict
// is checked by replaying the profile on the design plants for ever (the free response's energy
// norm, as for host/robust's bound).
// The blocks are uniform; at omega +-10 % that costs 1.11 x the minimax bound on the lightly
// damped plant and 1.03 x on the default plant's model (tests/sim/test_robust_moves.cpp).
// Where it runs: on the host (ldm-sim, ldm-node, ldmd, ldmctl), not in the firmware: the LP has
// thousands of rows, far beyond the generator's budget and a Cortex-M3's RAM.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "ldm/robust/minimax.hpp"

namespace ldm::robust {

// The uncertainty range a user may ask for, in percent (each of omega and zeta).
inline constexpr double kMaxUncertaintyPct = 50.0;

struct StagedStage {
  double duty = 0.0;        // signed, within the duty limit
  std::uint32_t ticks = 0;  // the last stage holds (its ticks are 0)
};

struct RobustRequest {
  // The model (the firmware's calibration): the nominal plant of the set.
  double omega_rad_s = 0.0;
  double zeta = 0.0;
  double gain_m_per_duty = 0.0;
  double omega_pct = 10.0;  // the set: omega within +-omega_pct % ...
  double zeta_pct = 0.0;    // ... and zeta within +-zeta_pct %, each in [0, kMaxUncertaintyPct]
  double duty_limit = 0.0;  // (0, 1]
  double tick_s = 100e-6;
  double start_m = 0.0;  // at rest here, held by start_m / gain
  double target_m = 0.0;
  std::size_t max_stages = 18;  // including the hold; >= 2
  double band = 0.02;           // of the move, as ldm-sim's settling
  double overshoot = 0.01;      // of the move
};

struct RobustPlan {
  bool ok = false;
  // Nonempty when !ok: one line. bad_input: the request itself (a range outside 0..50 %, a
  // target the limit cannot hold, no staged profile within the limit settles the set): exit 2
  // or an Error frame; otherwise a solver failure (exit 1).
  std::string error;
  bool bad_input = false;
  std::vector<StagedStage> stages;  // in play order; the last holds the target
  std::size_t settle_ticks = 0;     // the worst design plant's settling tick, from the first stage
  double settle_s = 0.0;
  std::size_t block_ticks = 0;      // B
  std::vector<PlantSample> design;  // the sampled set the LP was solved on
  std::size_t lp_solves = 0;
  double solve_time_s = 0.0;  // wall clock (for orientation only)
};

// Empty, or why the uncertainty is not one the planner takes (each in 0..50 %).
std::string check_uncertainty(double omega_pct, double zeta_pct);

// The design set of a request: 9 omega factors over [1 - P, 1 + P] (1 when P = 0) times the
// zeta factors 1 - Z, 1, 1 + Z (1 when Z = 0); the model's gain for all.
std::vector<PlantSample> design_set(const RobustRequest& request);

RobustPlan plan_robust(const RobustRequest& request);

// Frees the LP solver's state of the calling thread (GLPK keeps one environment per thread): a
// thread that planned calls it before it ends, or its environment leaks. Planning again
// afterwards is fine (a new environment is made).
void release_thread_solver();

}  // namespace ldm::robust
