// The robust planner (formulation in staged.hpp): a dense LP per block length over the block
// duties, GLPK's dual simplex warm-started across the candidate settling ticks.
#include "ldm/robust/staged.hpp"

#include <glpk.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>

#include "discrete.hpp"
#include "glpk_verdict.hpp"

namespace ldm::robust {
namespace {

using detail::Discrete;
using detail::Vec2;

// The band and overshoot are tightened by this fraction of the move in the LP: room for the
// plants between the design samples (checked by the tests on plants off the samples) and for the
// Q16 rounding of the duties the firmware plays.
constexpr double kGuard = 0.002;
constexpr std::size_t kOmegaPoints = 9;
// A free response is followed at most this many ticks before the for-ever verdict gives up.
constexpr std::size_t kMaxCheckTicks = 50'000'000;
// Two block duties closer than this (duty fraction) play as one stage; far below a Q16 step.
constexpr double kSameDuty = 1e-7;

std::string fmt(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

struct GlpProbDeleter {
  void operator()(glp_prob* p) const { glp_delete_prob(p); }
};

// One block length B: the LP over the S block duties u_0 .. u_{S-1} (absolute, in [-L, L]).
// Every design plant's normalised position e = (x - start) / (target - start) at ticks 1 .. N
// is affine in the duties by superposition of the step response s(k) (e per unit duty from a
// step at tick 0):
//   e(k) = sum_i u_i [s(k - iB) - s(k - (i + 1)B)] + hold s(k - SB) - u0 s(k)
// (the start's duty u0 was on before tick 0, the hold from SB on; s(k <= 0) = 0).
// Rows by constraint generation: a row per plant every kStride ticks to begin with; after each
// solve the duties are replayed on every tick and the ticks where a plant leaves its (guarded)
// bounds get their rows, until none does. With 17 columns at most 17 rows are active, so the LP
// stays a small fraction of the N rows per plant the full one would have.
class BlockLp {
 public:
  BlockLp(const std::vector<Discrete>& plants, std::size_t blocks, std::size_t block_ticks,
          std::size_t horizon, double u0, double hold, const RobustRequest& rq)
      : plants_(plants), s_(blocks), b_(block_ticks), n_(horizon), u0_(u0), hold_(hold), rq_(rq) {
    build();
  }

  std::size_t horizon() const { return n_; }
  std::size_t solves() const { return solves_; }
  const std::string& error() const { return error_; }

  // The LP at K: every plant inside the (guarded) band from tick K on, below the (guarded)
  // overshoot before, on every tick 1 .. N. With polish, the objective sum |u_i - hold| over the
  // blocks from K on. True with the block duties in *u, false when infeasible, nullopt on a
  // solver failure.
  std::optional<bool> solve(std::size_t k_settle, std::vector<double>* u, bool polish) {
    glp_prob* lp = lp_.get();
    k_ = k_settle;
    for (std::size_t r = 0; r < rows_.size(); ++r) set_bounds(r);
    for (std::size_t i = 0; i < s_; ++i)
      glp_set_obj_coef(lp, tcol(i), polish && i * b_ >= k_settle ? 1.0 : 0.0);
    for (;;) {
      const std::optional<bool> f = simplex();
      if (!f || !*f) return f;
      u->assign(s_, 0.0);
      for (std::size_t i = 0; i < s_; ++i)
        (*u)[i] = std::clamp(glp_get_col_prim(lp, ucol(i)), -rq_.duty_limit, rq_.duty_limit);
      if (add_violated(*u) == 0) return true;
    }
  }

 private:
  static constexpr std::size_t kStride = 32;
  static constexpr double kTol = 1e-7;  // a replayed tick this far beyond its bound gets a row

  struct Row {
    std::size_t plant, tick;
    double offset;  // c_j(k)
  };

  int ucol(std::size_t i) const { return static_cast<int>(i) + 1; }
  int tcol(std::size_t i) const { return static_cast<int>(s_ + i) + 1; }

  double lo() const { return 1.0 - rq_.band + kGuard; }
  double hi(std::size_t k) const {
    return 1.0 + (k >= k_ ? std::min(rq_.band, rq_.overshoot) : rq_.overshoot) - kGuard;
  }

  void set_bounds(std::size_t r) {
    const Row& row = rows_[r];
    const int n = static_cast<int>(first_plant_row_ + r);
    if (row.tick >= k_)
      glp_set_row_bnds(lp_.get(), n, GLP_DB, lo() - row.offset, hi(row.tick) - row.offset);
    else
      glp_set_row_bnds(lp_.get(), n, GLP_UP, 0.0, hi(row.tick) - row.offset);
  }

  double s_at(std::size_t j, std::size_t k, std::size_t back) const {
    return k <= back ? 0.0 : step_[j][k - back];
  }

  void add_row(std::size_t j, std::size_t k) {
    std::array<int, 64> ind{};
    std::array<double, 64> val{};
    int len = 0;
    for (std::size_t i = 0; i < s_ && i * b_ < k; ++i) {
      ++len;
      ind[static_cast<std::size_t>(len)] = ucol(i);
      val[static_cast<std::size_t>(len)] = s_at(j, k, i * b_) - s_at(j, k, (i + 1) * b_);
    }
    const int n = glp_add_rows(lp_.get(), 1);
    glp_set_mat_row(lp_.get(), n, len, ind.data(), val.data());
    rows_.push_back({j, k, hold_ * s_at(j, k, s_ * b_) - u0_ * step_[j][k]});
    set_bounds(rows_.size() - 1);
  }

  // Replays u on every plant over ticks 1 .. N; adds a row at the worst tick of every run of
  // ticks outside the bounds. Returns the number of rows added.
  std::size_t add_violated(const std::vector<double>& u) {
    std::size_t added = 0;
    for (std::size_t j = 0; j < plants_.size(); ++j) {
      const Discrete& d = plants_[j];
      Vec2 e{0.0, 0.0};
      std::size_t worst_k = 0;
      double worst = 0.0;
      for (std::size_t k = 1; k <= n_ + 1; ++k) {
        double excess = 0.0;
        if (k <= n_) {
          const double w = (k - 1 < s_ * b_ ? u[(k - 1) / b_] : hold_) - u0_;
          const Vec2 f = d.ad * e;
          e = Vec2{f[0] + d.bd[0] * w, f[1] + d.bd[1] * w};
          excess = std::max(e[0] - hi(k), k >= k_ ? lo() - e[0] : 0.0);
        }
        if (excess > kTol) {
          if (excess > worst) worst = excess, worst_k = k;
        } else if (worst_k != 0) {
          add_row(j, worst_k);
          ++added;
          worst_k = 0;
          worst = 0.0;
        }
      }
    }
    return added;
  }

  std::optional<bool> simplex() {
    glp_prob* lp = lp_.get();
    glp_smcp parm;
    glp_init_smcp(&parm);
    // The zero objective makes every basis dual feasible: after a change of bounds or new rows
    // the dual simplex restarts from the last basis (GLPK falls back to the primal when the
    // polish's objective makes it dual infeasible).
    parm.presolve = GLP_OFF;
    parm.meth = GLP_DUALP;
    parm.msg_lev = GLP_MSG_OFF;
    parm.tol_bnd = 1e-9;
    ++solves_;
    glp_scale_prob(lp, GLP_SF_AUTO);  // the rows added since the last solve scaled too
    int ret = glp_simplex(lp, &parm);
    if (ret != 0) {
      // A basis gone ill-conditioned (rows of neighbouring ticks are nearly parallel): once more
      // from scratch, GLPK's presolver and the primal simplex.
      glp_std_basis(lp);
      parm.presolve = GLP_ON;
      parm.meth = GLP_PRIMAL;
      ++solves_;
      ret = glp_simplex(lp, &parm);
    }
    return detail::simplex_verdict(lp, ret, &error_);
  }

  void build() {
    lp_.reset(glp_create_prob());
    glp_prob* lp = lp_.get();
    glp_set_obj_dir(lp, GLP_MIN);
    glp_add_cols(lp, static_cast<int>(2 * s_));
    for (std::size_t i = 0; i < s_; ++i) {
      glp_set_col_bnds(lp, ucol(i), GLP_DB, -rq_.duty_limit, rq_.duty_limit);
      glp_set_col_bnds(lp, tcol(i), GLP_LO, 0.0, 0.0);
    }
    // t_i >= |u_i - hold|: t_i - u_i >= -hold, t_i + u_i >= hold (only the polish prices t_i).
    for (std::size_t i = 0; i < s_; ++i)
      for (const double sgn : {-1.0, 1.0}) {
        const int n = glp_add_rows(lp, 1);
        glp_set_row_bnds(lp, n, GLP_LO, sgn * hold_, 0.0);
        const std::array<int, 3> ind{0, tcol(i), ucol(i)};
        const std::array<double, 3> val{0.0, 1.0, sgn};
        glp_set_mat_row(lp, n, 2, ind.data(), val.data());
      }
    first_plant_row_ = 2 * s_ + 1;
    step_.assign(plants_.size(), std::vector<double>(n_ + 1, 0.0));
    for (std::size_t j = 0; j < plants_.size(); ++j) {
      const Discrete& d = plants_[j];
      Vec2 e{0.0, 0.0};
      for (std::size_t k = 1; k <= n_; ++k) {
        const Vec2 f = d.ad * e;
        e = Vec2{f[0] + d.bd[0], f[1] + d.bd[1]};
        step_[j][k] = e[0];
      }
    }
    k_ = n_;
    for (std::size_t j = 0; j < plants_.size(); ++j)
      for (std::size_t k = kStride; k <= n_; k += kStride) add_row(j, k);
  }

  const std::vector<Discrete>& plants_;
  std::size_t s_, b_, n_;
  double u0_, hold_;
  const RobustRequest& rq_;
  std::unique_ptr<glp_prob, GlpProbDeleter> lp_;
  std::vector<std::vector<double>> step_;  // per plant: s(0 .. N)
  std::vector<Row> rows_;                  // the plant rows, GLPK rows first_plant_row_ + index
  std::size_t first_plant_row_ = 0;
  std::size_t k_ = 0;  // the K the bounds are set for
  std::size_t solves_ = 0;
  std::string error_;
};

// Replays the block duties on every design plant (the same exact discrete model, per tick,
// then the hold's free response about the target until its energy norm sqrt(e^2 + (v / w)^2)
// is inside the settled radius, after which it never grows) against the stated band and
// overshoot. 0: settled by K for ever and never beyond the overshoot; else the first tick
// (from 1) of a violation; nullopt when a free response does not reach the radius in time.
std::optional<std::size_t> replay(const std::vector<Discrete>& plants, const std::vector<double>& u,
                                  std::size_t block_ticks, double u0, double hold, std::size_t k_settle,
                                  const RobustRequest& rq) {
  const double upper_settled = 1.0 + std::min(rq.band, rq.overshoot);
  const double upper_always = 1.0 + rq.overshoot;
  const double lower_settled = 1.0 - rq.band;
  const double radius = std::min(rq.band, rq.overshoot);
  const std::size_t free = u.size() * block_ticks;
  std::size_t first = 0;
  for (const Discrete& d : plants) {
    Vec2 e{0.0, 0.0};
    for (std::size_t k = 1;; ++k) {
      const double w = (k - 1 < free ? u[(k - 1) / block_ticks] : hold) - u0;
      const Vec2 f = d.ad * e;
      e = Vec2{f[0] + d.bd[0] * w, f[1] + d.bd[1] * w};
      const bool settled = k >= k_settle;
      if (e[0] > (settled ? upper_settled : upper_always) || (settled && e[0] < lower_settled)) {
        first = first == 0 ? k : std::min(first, k);
        break;
      }
      if (k >= std::max(free, k_settle) && std::hypot(e[0] - 1.0, e[1]) <= radius) break;
      if (k > kMaxCheckTicks) return std::nullopt;
    }
  }
  return first;
}

std::string validate(const RobustRequest& r) {
  const auto finite_pos = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (std::string bad = check_uncertainty(r.omega_pct, r.zeta_pct); !bad.empty()) return bad;
  if (!finite_pos(r.omega_rad_s)) return "the model's natural frequency is not positive";
  if (!finite_pos(r.zeta))
    return "the model's damping ratio is not positive: an undamped set never settles for ever";
  if (!finite_pos(r.gain_m_per_duty)) return "the model's gain is not positive";
  if (!(std::isfinite(r.duty_limit) && r.duty_limit > 0.0 && r.duty_limit <= 1.0))
    return "the duty limit is outside (0, 100] %";
  if (!finite_pos(r.tick_s)) return "the tick is not positive";
  if (r.max_stages < 2 || r.max_stages > 64) return "max_stages is outside 2..64";
  if (!(std::isfinite(r.band) && r.band > 4.0 * kGuard && r.band < 1.0))
    return "the band is outside (0.8, 100) %";
  if (!(std::isfinite(r.overshoot) && r.overshoot > 4.0 * kGuard))
    return "the overshoot allowance is below 0.8 %";
  if (!std::isfinite(r.start_m) || !std::isfinite(r.target_m)) return "the start or target is not finite";
  const double limit_m = r.duty_limit * r.gain_m_per_duty;
  if (std::abs(r.target_m) > limit_m)
    return "target " + fmt(r.target_m * 1e3) + " mm needs a hold duty of " +
           fmt(r.target_m / r.gain_m_per_duty * 100.0) + " %, beyond the duty limit of " +
           fmt(r.duty_limit * 100.0) + " %";
  if (std::abs(r.start_m) > limit_m) return "the start is beyond what the duty limit can hold";
  return {};
}

}  // namespace

std::string check_uncertainty(double omega_pct, double zeta_pct) {
  const auto in_range = [](double v) { return std::isfinite(v) && v >= 0.0 && v <= kMaxUncertaintyPct; };
  if (!in_range(omega_pct))
    return "the omega uncertainty " + fmt(omega_pct) + " % is outside 0.." + fmt(kMaxUncertaintyPct) + " %";
  if (!in_range(zeta_pct))
    return "the zeta uncertainty " + fmt(zeta_pct) + " % is outside 0.." + fmt(kMaxUncertaintyPct) + " %";
  return {};
}

std::vector<PlantSample> design_set(const RobustRequest& r) {
  std::vector<double> wf{1.0}, zf{1.0};
  if (r.omega_pct > 0.0) {
    wf.clear();
    for (std::size_t i = 0; i < kOmegaPoints; ++i)
      wf.push_back(1.0 + r.omega_pct / 100.0 * (-1.0 + 2.0 * static_cast<double>(i) / (kOmegaPoints - 1)));
  }
  if (r.zeta_pct > 0.0) zf = {1.0 - r.zeta_pct / 100.0, 1.0, 1.0 + r.zeta_pct / 100.0};
  std::vector<PlantSample> set;
  for (const double w : wf)
    for (const double z : zf) set.push_back({r.omega_rad_s * w, r.zeta * z, r.gain_m_per_duty});
  return set;
}

RobustPlan plan_robust(const RobustRequest& rq) {
  RobustPlan plan;
  plan.error = validate(rq);
  if (!plan.error.empty()) {
    plan.bad_input = true;
    return plan;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const auto finish = [&] {
    plan.solve_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return plan;
  };
  const double u0 = rq.start_m / rq.gain_m_per_duty;
  const double hold = rq.target_m / rq.gain_m_per_duty;
  plan.design = design_set(rq);
  if (rq.target_m == rq.start_m) {  // no move: hold where it is
    plan.ok = true;
    plan.stages = {{hold, 0}};
    return finish();
  }
  glp_term_out(GLP_OFF);
  std::vector<Discrete> plants;
  double period_s = 0.0;
  for (const PlantSample& p : plan.design) {
    plants.push_back(detail::discretise(p, rq.tick_s, rq.target_m - rq.start_m));
    const double wd = p.omega_rad_s * std::sqrt(std::max(1.0 - p.zeta * p.zeta, 0.0));
    period_s = std::max(period_s, wd > 0.0 ? 2.0 * std::numbers::pi / wd : 1.0 / (p.zeta * p.omega_rad_s));
  }
  const std::size_t blocks = rq.max_stages - 1;
  // The tail: rows for one damped period of the slowest plant after the free part (the replay
  // lengthens it if a later tick leaves the band).
  const auto period_ticks = static_cast<std::size_t>(std::ceil(period_s / rq.tick_s));
  // Block lengths up to a free part of two periods of the slowest plant.
  const std::size_t b_max = std::max<std::size_t>(1, (2 * period_ticks + blocks - 1) / blocks);

  std::size_t best_k = 0, best_b = 0, best_tail = 0;
  std::vector<double> best_u, u;
  // Feasibility at K for block length b: the LP, then the replay; a violation after the rows
  // lengthens the tail and solves again; one inside them (the solver's tolerance against the
  // guard: not expected) counts as infeasible.
  const auto feasible_at = [&](std::unique_ptr<BlockLp>& lp, std::size_t b, std::size_t& tail, std::size_t k,
                               std::vector<double>* out, bool polish) -> std::optional<bool> {
    for (;;) {
      const std::optional<bool> f = lp->solve(k, out, polish);
      plan.lp_solves += 1;
      if (!f) {
        plan.error = lp->error();
        return std::nullopt;
      }
      if (!*f) return false;
      const std::optional<std::size_t> v = replay(plants, *out, b, u0, hold, k, rq);
      if (!v) {
        plan.error = "a design plant's free response did not settle within " +
                     std::to_string(kMaxCheckTicks) + " ticks";
        return std::nullopt;
      }
      if (*v == 0) return true;
      if (*v <= lp->horizon()) return false;
      tail = std::max(2 * tail, *v - blocks * b + 1);
      lp = std::make_unique<BlockLp>(plants, blocks, b, blocks * b + tail, u0, hold, rq);
    }
  };
  // One block length: the best K it reaches if that beats the best so far (then the best is
  // it), else nothing. False on a solver failure.
  const auto try_block = [&](std::size_t b) -> bool {
    std::size_t tail = period_ticks;
    auto lp = std::make_unique<BlockLp>(plants, blocks, b, blocks * b + tail, u0, hold, rq);
    // Only a block length that beats the best K so far is bisected.
    const std::size_t k_try = best_k == 0 ? lp->horizon() : std::min(best_k - 1, lp->horizon());
    if (k_try == 0) return true;
    std::optional<bool> f = feasible_at(lp, b, tail, k_try, &u, false);
    if (!f) return false;
    if (!*f) return true;
    std::size_t lo = 0, hi = k_try;
    std::vector<double> hi_u = u;
    while (hi - lo > 1) {
      const std::size_t mid = lo + (hi - lo) / 2;
      f = feasible_at(lp, b, tail, mid, &u, false);
      if (!f) return false;
      if (*f) {
        hi = mid;
        hi_u = u;
      } else {
        lo = mid;
      }
    }
    best_k = hi;
    best_b = b;
    best_tail = tail;
    best_u = hi_u;
    return true;
  };
  // The scan: every B up to 16, then steps of B / 16 (coarse), stopping where a block is longer
  // than a third of the best settling so far (fewer than three blocks would make the move);
  // then every B within a step of the best coarse one (fine). K(B) is irregular (it drops where
  // the settling tick meets a block boundary), so the fine pass matters.
  std::size_t step_at_best = 1;
  for (std::size_t b = 1; b <= b_max; b += std::max<std::size_t>(1, b / 16)) {
    if (best_k != 0 && 3 * b > best_k) break;
    const std::size_t before = best_k;
    if (!try_block(b)) return finish();
    if (best_k != before) step_at_best = std::max<std::size_t>(1, b / 16);
  }
  if (best_k != 0 && step_at_best > 1) {
    const std::size_t centre = best_b;
    for (std::size_t b = centre - (step_at_best - 1); b <= centre + (step_at_best - 1); ++b)
      if (b != centre && b <= b_max && !try_block(b)) return finish();
  }
  if (best_k == 0) {
    plan.bad_input = true;
    plan.error = "no profile of " + std::to_string(rq.max_stages) + " stages within the duty limit of " +
                 fmt(rq.duty_limit * 100.0) + " % settles every plant of the set (omega +-" +
                 fmt(rq.omega_pct) + " %, zeta +-" + fmt(rq.zeta_pct) + " %)";
    return finish();
  }
  {
    // The polish at the best K: the profile that stops working soonest after it.
    std::size_t tail = best_tail;
    auto lp = std::make_unique<BlockLp>(plants, blocks, best_b, blocks * best_b + tail, u0, hold, rq);
    const std::optional<bool> f = feasible_at(lp, best_b, tail, best_k, &u, true);
    if (!f) return finish();
    if (*f) best_u = u;  // else keep the bisection's (the polish's vertex failed the replay)
  }
  // The stages: equal neighbours merged, the blocks at the hold folded into the hold stage.
  for (const double d : best_u) {
    if (!plan.stages.empty() && std::abs(plan.stages.back().duty - d) < kSameDuty)
      plan.stages.back().ticks += static_cast<std::uint32_t>(best_b);
    else
      plan.stages.push_back({d, static_cast<std::uint32_t>(best_b)});
  }
  while (!plan.stages.empty() && std::abs(plan.stages.back().duty - hold) < kSameDuty) plan.stages.pop_back();
  plan.stages.push_back({hold, 0});
  plan.ok = true;
  plan.settle_ticks = best_k;
  plan.settle_s = static_cast<double>(best_k) * rq.tick_s;
  plan.block_ticks = best_b;
  return finish();
}

void release_thread_solver() { glp_free_env(); }

}  // namespace ldm::robust
