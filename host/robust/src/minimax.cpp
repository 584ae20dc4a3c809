// The minimax settling bound as feasibility LPs (formulation in minimax.hpp). GLPK is called
// here and in staged.cpp (the robust planner), nowhere else in the project.
#include "ldm/robust/minimax.hpp"

#include <glpk.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <numbers>
#include <optional>
#include <utility>

#include "discrete.hpp"
#include "glpk_verdict.hpp"

namespace ldm::robust {
namespace {

using detail::Discrete;
using detail::discretise;
using detail::Mat2;
using detail::Vec2;

// GLPK meets each row to its feasibility tolerance (tol_bnd, 1e-7 by default, set to 1e-9
// here), and the dynamics rows chain those errors along the horizon: the LP's band and overshoot
// are tightened by a margin (of the move) so that the replayed profile meets the stated ones
// exactly. The margin starts at 1e-6 and grows tenfold, up to 1e-3, while a replay still
// leaves the band inside the constrained range.
constexpr double kLpMargin = 1e-6;
constexpr double kMaxLpMargin = 1e-3;
// The for-ever check follows a free response at most this many ticks (an error beyond it).
constexpr std::size_t kMaxCheckTicks = 50'000'000;

struct GlpProbDeleter {
  void operator()(glp_prob* p) const { glp_delete_prob(p); }
};

class Search {
 public:
  Search(const MinimaxProblem& pr, double sign) : pr_(pr), sign_(sign) {
    n_ = pr.horizon_ticks;
    m_ = pr.ticks_per_step;
    nu_ = (n_ + m_ - 1) / m_;
    hold_ = std::abs(pr.target_m) / pr.plants.front().gain_m_per_duty;  // normalised: target > 0
    q_ = pr.samples_per_tick;
    for (const PlantSample& p : pr.plants) {
      plants_.push_back(discretise(p, pr.tick_s, std::abs(pr.target_m)));
      sub_.emplace_back();
      for (std::size_t i = 1; i < q_; ++i)
        sub_.back().push_back(discretise(p, pr.tick_s * static_cast<double>(i) / static_cast<double>(q_),
                                         std::abs(pr.target_m)));
    }
    upper_always_ = 1.0 + pr.overshoot;
    upper_settled_ = 1.0 + std::min(pr.overshoot, pr.band);
    lower_settled_ = 1.0 - pr.band;
  }

  std::size_t tail() const { return tail_; }
  double margin() const { return margin_; }
  // The LP's band and overshoot are tightened by this fraction of the move: the caller's guard
  // plus the margin for GLPK's tolerance.
  double tight() const { return pr_.guard + margin_; }
  std::size_t solves() const { return solves_; }
  void set_tail(std::size_t t) { tail_ = t; }

  // Feasibility at K; on success the profile (normalised duty, no hold) in *duty. nullopt with
  // error_ set on a solver failure.
  // With polish, the LP at K minimises instead the duty's L1 distance from the hold over the
  // steps from K on (sum |u_i - hold|): among the profiles that settle by K, one that stops
  // working soon after it, rather than an arbitrary vertex that keeps cancelling each sampled
  // plant's ringing (which the plants between the samples do not follow).
  std::optional<bool> feasible(std::size_t k, std::vector<double>* duty, bool polish = false) {
    if (k == 0) return false;  // tick 0 is the rest at 0, outside any band below 1
    for (;;) {
      const std::optional<bool> lp = solve(k, duty, polish);
      if (!lp || !*lp) return lp;
      // Replay on the samples and follow the free responses until the band holds for ever.
      std::size_t violation = 0;
      if (!check(k, *duty, &violation)) {
        error_ = "a free response after the horizon did not settle within " + std::to_string(kMaxCheckTicks) +
                 " ticks";
        return std::nullopt;
      }
      if (violation == 0) return true;
      if (violation <= n_ + tail_) {
        if (margin_ * 10.0 > kMaxLpMargin * 1.0001) {
          error_ = "the replayed LP profile leaves the band at tick " + std::to_string(violation) +
                   " inside the constrained range (solver tolerance beyond the largest margin)";
          return std::nullopt;
        }
        margin_ *= 10.0;  // the same K again with a safer margin
        lp_.reset();
        continue;
      }
      tail_ = std::max(2 * tail_, violation - n_ + 1);  // longer tail, then the same K again
      lp_.reset();
    }
  }

  const std::string& error() const { return error_; }

 private:
  // Column numbers (GLPK's are 1-based): the duty steps, then x and y of each plant at ticks
  // 1 .. N (the state at tick 0 is the rest at 0, no column).
  int ucol(std::size_t tick) const { return static_cast<int>(tick / m_) + 1; }
  int xcol(std::size_t j, std::size_t k) const { return static_cast<int>(nu_ + 2 * (j * n_ + (k - 1))) + 1; }
  int ycol(std::size_t j, std::size_t k) const { return xcol(j, k) + 1; }
  int tcol(std::size_t step) const { return static_cast<int>(nu_ + 2 * plants_.size() * n_ + step) + 1; }

  // Position row (first row) of the product p q.
  static Mat2 mul2(const Mat2& p, const Mat2& q) {
    return Mat2{p.a11 * q.a11 + p.a12 * q.a21, p.a11 * q.a12 + p.a12 * q.a22, p.a21 * q.a11 + p.a22 * q.a21,
                p.a21 * q.a12 + p.a22 * q.a22};
  }

  void build() {
    lp_.reset(glp_create_prob());
    glp_prob* lp = lp_.get();
    glp_set_obj_dir(lp, GLP_MIN);  // zero objective: feasibility only
    const std::size_t np = plants_.size();
    const std::size_t nsub = q_ - 1;
    glp_add_cols(lp, static_cast<int>(2 * nu_ + 2 * np * n_));
    const double lim = pr_.duty_limit;
    for (std::size_t i = 0; i < nu_; ++i) {
      glp_set_col_bnds(lp, static_cast<int>(i) + 1, GLP_DB, -lim, lim);
      glp_set_col_bnds(lp, tcol(i), GLP_LO, 0.0, 0.0);
    }
    std::vector<int> ia{0}, ja{0};
    std::vector<double> ar{0.0};
    int row = 0;
    const auto add = [&](int col, double v) {
      ia.push_back(row);
      ja.push_back(col);
      ar.push_back(v);
    };
    glp_add_rows(lp, static_cast<int>((2 + nsub) * np * n_ + (1 + nsub) * np * tail_ + 2 * nu_));
    // t_i >= |u_i - hold|: t_i - u_i >= -hold, t_i + u_i >= hold (only the polish prices t_i).
    for (std::size_t i = 0; i < nu_; ++i)
      for (const double sgn : {-1.0, 1.0}) {
        ++row;
        glp_set_row_bnds(lp, row, GLP_LO, sgn * hold_, 0.0);
        add(tcol(i), 1.0);
        add(static_cast<int>(i) + 1, sgn);
      }
    sub_rows_.clear();
    for (std::size_t j = 0; j < np; ++j) {
      const Discrete& d = plants_[j];
      for (std::size_t k = 1; k <= n_; ++k) {
        glp_set_col_bnds(lp, ycol(j, k), GLP_FR, 0.0, 0.0);
        // x_k - a11 x_{k-1} - a12 y_{k-1} - b1 u_{k-1} = 0, and likewise y_k.
        for (int c = 0; c < 2; ++c) {
          ++row;
          glp_set_row_bnds(lp, row, GLP_FX, 0.0, 0.0);
          add(c == 0 ? xcol(j, k) : ycol(j, k), 1.0);
          if (k > 1) {
            add(xcol(j, k - 1), -(c == 0 ? d.ad.a11 : d.ad.a21));
            add(ycol(j, k - 1), -(c == 0 ? d.ad.a12 : d.ad.a22));
          }
          add(ucol(k - 1), -d.bd[c]);
        }
        // Points inside the tick (samples_per_tick > 1): x(k - 1 + i / q), bounds set per K.
        for (const Discrete& s : sub_[j]) {
          ++row;
          sub_rows_.push_back({row, k});
          if (k > 1) {
            add(xcol(j, k - 1), s.ad.a11);
            add(ycol(j, k - 1), s.ad.a12);
          }
          add(ucol(k - 1), s.bd[0]);
        }
      }
      // The tail: r (x_N - 1, y_N) in [-band, upper - 1], r the first row of Ad^m (the tick
      // N + m) or of Ad_s Ad^(m - 1) (a point inside the tick before it).
      Mat2 p{1.0, 0.0, 0.0, 1.0};  // Ad^(m - 1)
      for (std::size_t m = 1; m <= tail_; ++m) {
        const auto tail_row = [&](const Mat2& r) {
          ++row;
          glp_set_row_bnds(lp, row, GLP_DB, r.a11 + lower_settled_ + tight() - 1.0,
                           r.a11 + upper_settled_ - tight() - 1.0);
          add(xcol(j, n_), r.a11);
          add(ycol(j, n_), r.a12);
        };
        for (const Discrete& s : sub_[j]) tail_row(mul2(s.ad, p));
        p = mul2(d.ad, p);
        tail_row(p);
      }
    }
    glp_load_matrix(lp, static_cast<int>(ia.size()) - 1, ia.data(), ja.data(), ar.data());
    if (pr_.warm_start) glp_scale_prob(lp, GLP_SF_AUTO);  // the presolver scales in the cold case
  }

  std::optional<bool> solve(std::size_t k_settle, std::vector<double>* duty, bool polish) {
    if (!lp_) build();
    glp_prob* lp = lp_.get();
    for (std::size_t i = 0; i < nu_; ++i)
      glp_set_obj_coef(lp, tcol(i), polish && i * m_ >= k_settle ? 1.0 : 0.0);
    // The candidate K only moves column bounds: the band from K on, the overshoot everywhere.
    for (std::size_t j = 0; j < plants_.size(); ++j)
      for (std::size_t k = 1; k <= n_; ++k) {
        if (k >= k_settle)
          glp_set_col_bnds(lp, xcol(j, k), GLP_DB, lower_settled_ + tight(), upper_settled_ - tight());
        else
          glp_set_col_bnds(lp, xcol(j, k), GLP_UP, 0.0, upper_always_ - tight());
      }
    // A point inside tick k (between k - 1 and k) is settled when k - 1 >= K.
    for (const auto& [r, k] : sub_rows_) {
      if (k - 1 >= k_settle)
        glp_set_row_bnds(lp, r, GLP_DB, lower_settled_ + tight(), upper_settled_ - tight());
      else
        glp_set_row_bnds(lp, r, GLP_UP, 0.0, upper_always_ - tight());
    }
    glp_smcp parm;
    glp_init_smcp(&parm);
    // Cold: GLPK's presolver, then primal simplex, every solve from scratch. Warm: the zero
    // objective makes every basis dual feasible, so after a change of bounds the dual simplex
    // restarts from the previous solve's basis (the presolver would discard it); the polish's
    // objective starts it from the last feasible basis (GLPK turns to the primal simplex when
    // that basis is not dual feasible).
    parm.presolve = pr_.warm_start ? GLP_OFF : GLP_ON;
    parm.meth = pr_.warm_start ? GLP_DUALP : GLP_PRIMAL;
    parm.msg_lev = GLP_MSG_OFF;
    parm.tol_bnd = 1e-9;
    ++solves_;
    int ret = glp_simplex(lp, &parm);
    if (ret != 0 && ret != GLP_ENOPFS) {
      // The warm basis gone ill-conditioned (GLP_EFAIL after many bound changes): once more from
      // scratch, the presolver and the primal simplex, as the cold start does.
      glp_std_basis(lp);
      parm.presolve = GLP_ON;
      parm.meth = GLP_PRIMAL;
      ++solves_;
      ret = glp_simplex(lp, &parm);
    }
    const std::optional<bool> verdict = detail::simplex_verdict(lp, ret, &error_);
    if (!verdict || !*verdict) return verdict;
    duty->assign(n_, 0.0);
    for (std::size_t k = 0; k < n_; ++k)
      (*duty)[k] = std::clamp(glp_get_col_prim(lp, ucol(k)), -pr_.duty_limit, pr_.duty_limit);
    return true;
  }

  // Replays the duty on every plant (double, the same discrete model, the points inside each
  // tick too) with the exact band and overshoot; *violation is the first tick (1-based) at or
  // inside which a point is outside them, 0 when none is for ever. False when a free response
  // does not reach its for-ever radius within kMaxCheckTicks.
  bool check(std::size_t k_settle, const std::vector<double>& duty, std::size_t* violation) const {
    *violation = 0;
    const double settled_radius = std::min(pr_.band, pr_.overshoot);
    const auto outside = [&](double x, bool settled) {
      if (x > (settled ? upper_settled_ : upper_always_)) return true;
      return settled && x < lower_settled_;
    };
    for (std::size_t j = 0; j < plants_.size(); ++j) {
      const Discrete& d = plants_[j];
      std::size_t first = 0;
      Vec2 e{0.0, 0.0};
      for (std::size_t k = 1; k <= n_ && first == 0; ++k) {
        const double u = duty[k - 1];
        for (const Discrete& s : sub_[j])
          if (outside((s.ad * e)[0] + s.bd[0] * u, k - 1 >= k_settle)) first = k;
        const Vec2 f = d.ad * e;
        e = Vec2{f[0] + d.bd[0] * u, f[1] + d.bd[1] * u};
        if (outside(e[0], k >= k_settle)) first = k;
      }
      // Free response about the target (the hold rests on it): dev' = Ad dev, until its
      // energy norm is inside the band (it never grows again).
      Vec2 dev{e[0] - 1.0, e[1]};
      for (std::size_t m = 1; first == 0; ++m) {
        if (std::hypot(dev[0], dev[1]) <= settled_radius) break;
        if (m > kMaxCheckTicks) return false;
        for (const Discrete& s : sub_[j])
          if (outside((s.ad * dev)[0] + 1.0, true)) first = n_ + m;
        dev = d.ad * dev;
        if (outside(dev[0] + 1.0, true)) first = n_ + m;
      }
      if (first != 0) *violation = *violation == 0 ? first : std::min(*violation, first);
    }
    return true;
  }

  const MinimaxProblem& pr_;
  double sign_;
  std::size_t n_ = 0, m_ = 1, nu_ = 0, tail_ = 0, solves_ = 0;
  double hold_ = 0.0;
  double margin_ = kLpMargin;
  double upper_always_ = 0.0, upper_settled_ = 0.0, lower_settled_ = 0.0;
  std::vector<Discrete> plants_;
  std::size_t q_ = 1;
  std::vector<std::vector<Discrete>> sub_;  // per plant: the hold over i / q of a tick, i = 1 .. q - 1
  std::vector<std::pair<int, std::size_t>> sub_rows_;  // (row, tick k) of the points inside ticks
  std::unique_ptr<glp_prob, GlpProbDeleter> lp_;
  std::string error_;

 public:
  double hold() const { return sign_ * hold_; }
};

std::string validate(const MinimaxProblem& p) {
  const auto finite_pos = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (p.plants.empty()) return "the plant set is empty";
  for (const PlantSample& s : p.plants) {
    if (!finite_pos(s.omega_rad_s)) return "a plant's natural frequency is not positive";
    if (!finite_pos(s.zeta))
      return "a plant's damping ratio is not positive (the for-ever check needs decay)";
    if (!finite_pos(s.gain_m_per_duty)) return "a plant's gain is not positive";
    if (std::abs(s.gain_m_per_duty - p.plants.front().gain_m_per_duty) > 1e-12 * s.gain_m_per_duty)
      return "the plants' gains differ (sample omega and zeta only: the hold must rest every plant on "
             "target)";
  }
  if (!(std::isfinite(p.duty_limit) && p.duty_limit > 0.0 && p.duty_limit <= 1.0))
    return "the duty limit is outside (0, 1]";
  if (!finite_pos(p.tick_s)) return "the tick is not positive";
  if (!(std::isfinite(p.target_m) && p.target_m != 0.0)) return "the target is zero or not finite";
  // The band must stay open under the largest LP margin.
  if (!(std::isfinite(p.band) && p.band > 2.0 * kMaxLpMargin && p.band < 1.0))
    return "the band is outside (0.002, 1)";
  // A decaying oscillation about the target crosses it: no allowance, no settling for ever.
  if (!(std::isfinite(p.overshoot) && p.overshoot > 0.0)) return "the overshoot allowance is not positive";
  if (p.horizon_ticks == 0) return "the horizon is 0 ticks";
  if (p.ticks_per_step == 0) return "ticks_per_step is 0";
  if (p.samples_per_tick == 0) return "samples_per_tick is 0";
  if (!(std::isfinite(p.guard) && p.guard >= 0.0 && p.guard < 0.5 * std::min(p.band, p.overshoot)))
    return "the guard is outside [0, half the band and of the overshoot allowance)";
  if (std::abs(p.target_m) / p.plants.front().gain_m_per_duty > p.duty_limit)
    return "the hold duty target / gain is beyond the duty limit";
  return {};
}

}  // namespace

MinimaxResult minimax_settling(const MinimaxProblem& problem) {
  MinimaxResult r;
  r.error = validate(problem);
  if (!r.error.empty()) return r;
  const auto t0 = std::chrono::steady_clock::now();
  glp_term_out(GLP_OFF);
  const double sign = problem.target_m > 0.0 ? 1.0 : -1.0;
  Search s(problem, sign);
  std::size_t tail = problem.tail_ticks;
  if (tail == 0) {
    // One damped period of the slowest plant: the free response's extremes over it bind most;
    // the for-ever check extends the tail if a later one does not.
    double period = 0.0;
    for (const PlantSample& p : problem.plants) {
      const double wd = p.omega_rad_s * std::sqrt(std::max(1.0 - p.zeta * p.zeta, 0.0));
      period = std::max(period, wd > 0.0 ? 2.0 * std::numbers::pi / wd : 1.0 / (p.zeta * p.omega_rad_s));
    }
    tail = static_cast<std::size_t>(std::ceil(period / problem.tick_s));
  }
  s.set_tail(std::max<std::size_t>(tail, 1));

  std::vector<double> duty, best;
  const auto finish = [&] {
    r.tail_ticks = s.tail();
    r.lp_solves = s.solves();
    r.lp_margin = s.margin();
    r.solve_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  std::optional<bool> f = s.feasible(problem.horizon_ticks, &best);
  if (!f) {
    r.error = s.error();
    finish();
    return r;
  }
  if (!*f) {
    r.error = "no profile within the limit settles every plant by the horizon";
    finish();
    return r;
  }
  // Bisection: lo infeasible (K = 0 starts at 0, outside any band < 1), hi feasible.
  std::size_t lo = 0, hi = problem.horizon_ticks;
  while (hi - lo > 1) {
    const std::size_t mid = lo + (hi - lo) / 2;
    f = s.feasible(mid, &duty);
    if (!f) {
      r.error = s.error();
      finish();
      return r;
    }
    if (*f) {
      hi = mid;
      best = duty;
    } else {
      lo = mid;
    }
  }
  if (problem.polish) {
    // The bisection's last solve may have been an infeasible K: the polish starts from scratch
    // or from whatever basis GLPK holds; its profile settles by hi like any feasible one.
    f = s.feasible(hi, &duty, true);
    if (!f || !*f) {
      r.error = f ? "the polish LP at the bound was infeasible" : s.error();
      finish();
      return r;
    }
    best = duty;
  }
  r.feasible = true;
  r.settle_ticks = hi;
  r.settle_s = static_cast<double>(hi) * problem.tick_s;
  r.duty.reserve(best.size() + 1);
  for (const double u : best) r.duty.push_back(sign * u);
  r.duty.push_back(s.hold());
  finish();
  return r;
}

}  // namespace ldm::robust
