// The randomized planner sweep shared by the suite (test_sweep.cpp, a bounded count) and the long
// run (bench/sweep.cpp, ldm-sweep): random plants over the documented ranges and their edges,
// rest-to-rest moves, retargets from moving states and moves from coasting states (a move cut,
// then the bridge off for a while: an e-stop), each plan replayed on the host's exact plant, one
// advance() per stage (duty = q16 / 65536 exactly). A plan fails the sweep when it refuses a
// valid move, ends off the goal beyond the stated bound, or plays a duty over the limit.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>

#include "ldm/host/plant.hpp"
#include "ldm/host/reference.hpp"
#include "ldm/planner.hpp"

namespace ldm::sweep {

// The planner's stated end-state bound (planner.hpp): gain * (2^-20 + w * tick * 2^-17), in nm,
// on |(x - goal, v / w)|.
inline double end_error_bound_nm(const ModelSpec& s) {
  const double theta = s.omega_urad_s * 1e-6 * s.tick_us * 1e-6;
  return s.gain_nm_per_duty * (std::ldexp(1.0, -20) + theta * std::ldexp(1.0, -17));
}

enum class Kind { rest, retarget, coast };

inline const char* to_string(Kind k) {
  return k == Kind::rest ? "from rest" : k == Kind::retarget ? "retarget" : "coasting";
}

struct Case {
  ModelSpec spec{};
  Duty limit{};
  State start{};
  PositionNm target{};
  Kind kind = Kind::rest;
};

inline std::string describe(const Case& c) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "ModelSpec{%u, %u, %d, %u}, limit q16 %d, start (%d, %d) nm, target %d nm (%s)",
                c.spec.omega_urad_s, c.spec.zeta_ppm, c.spec.gain_nm_per_duty, c.spec.tick_us, c.limit.q16(),
                c.start.x_nm, c.start.y_nm, c.target.nm(), to_string(c.kind));
  return buf;
}

class Generator {
 public:
  explicit Generator(std::uint64_t seed) : main_{seed}, coast_{seed ^ 0x9E37'79B9'7F4A'7C15u} {}

  // The next valid case: a plant in range, a holdable target, a start at rest in the holdable
  // range or a state cut from a move between holdable rests (the exact continuous optimum, so
  // the planner under test does not choose its own starts), half each; every fifth case instead
  // a coasting state, mostly on a lightly damped plant: that state after the bridge went off for
  // a random time (up to two periods).
  // The coasting cases come from an engine of their own, so the others are the same cases, in
  // the same order, as before the kind existed.
  Case next() {
    const bool coast = ++count_ % 5 == 0;
    g_ = coast ? &coast_ : &main_;
    for (;;) {
      Case c;
      if (make(c, coast)) return c;
    }
  }

 private:
  double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(*g_); }
  double log_uni(double a, double b) { return std::exp(uni(std::log(a), std::log(b))); }
  bool chance(double p) { return uni(0, 1) < p; }

  bool make(Case& c, bool coast) {
    // Plant: every range log-uniform (zeta uniform), with its edges 5 % of the time.
    const double w = chance(0.05) ? (chance(0.5) ? 5.0 : 500.0) : log_uni(5, 500);
    // Coasting keeps its energy only on a lightly damped coil: zeta 0 .. 0.05 there (log-uniform
    // from 1e-4), 0 half the time; a quarter of the coasting cases over the whole range all the same
    // (no refusal anywhere).
    const double zeta = coast         ? (chance(0.25)  ? uni(0, 1.5)
                                         : chance(0.5) ? 0.0
                                                       : log_uni(1e-4, 0.05))
                        : chance(0.1) ? (chance(0.34)  ? 0.0
                                         : chance(0.5) ? 1.0
                                                       : 1.5)
                                      : uni(0, 1.5);
    const double gain = chance(0.05) ? (chance(0.5) ? 1e3 : 536870912.0) : log_uni(1e3, 536870912.0);
    double tick = chance(0.05) ? (chance(0.5) ? 20.0 : 1000.0) : log_uni(20, 1000);
    if (w * tick * 1e-6 > 0.5) tick = 0.5 / w * 1e6;
    c.spec = ModelSpec{static_cast<std::uint32_t>(std::lround(w * 1e6)),
                       static_cast<std::uint32_t>(std::lround(zeta * 1e6)),
                       static_cast<std::int32_t>(std::lround(gain)), static_cast<std::uint32_t>(tick)};
    if (!make_model(c.spec).ok()) return false;
    // Limit: 1 .. 100 %, log-uniform, full duty 5 % of the time.
    const double lim = chance(0.05) ? 1.0 : log_uni(0.01, 1.0);
    c.limit = Duty::from_q16(static_cast<std::int32_t>(std::lround(lim * Duty::kOne)));
    const double g = c.spec.gain_nm_per_duty;
    const double reach = g * c.limit.q16() / Duty::kOne;
    // Moves: across the holdable range, or tiny (1 nm .. 1 % of the reach) a fifth of the time.
    const double x0 = uni(-reach, reach);
    double xt = chance(0.2) ? x0 + (chance(0.5) ? 1 : -1) * log_uni(1, std::fmax(2.0, 0.01 * reach))
                            : uni(-reach, reach);
    // Coasting: half the time a target in the outer fifth of the range, where a coasting coil
    // overshoots most.
    if (coast && chance(0.5)) xt = (chance(0.5) ? 1 : -1) * uni(0.8 * reach, reach);
    c.start = State{static_cast<std::int32_t>(std::lround(x0)), 0};
    c.target = PositionNm{static_cast<std::int32_t>(std::lround(xt))};
    if (!holdable(c, c.start.x_nm) || !holdable(c, c.target.nm())) return false;
    c.kind = chance(0.5) ? Kind::retarget : Kind::rest;
    if (coast) c.kind = Kind::coast;
    if (c.kind == Kind::rest) return true;
    // Retarget: cut the continuous optimum from the start to another holdable rest at a random
    // instant; the state there, rounded to nm, is the start.
    const double wr = c.spec.omega_urad_s * 1e-6;
    const double lim_d = c.limit.q16() / double{Duty::kOne};
    // Coasting: cut from a long stroke (to the other half of the range), where the coil has the
    // most energy.
    const double via = coast ? (x0 < 0 ? 1 : -1) * uni(0.5 * reach, reach) : uni(-reach, reach);
    const host::ModelParams mp{wr, c.spec.zeta_ppm * 1e-6, g * 1e-9};
    const auto ref = host::solve_bang_bang(mp, lim_d, c.start.x_nm * 1e-9, 0.0, via * 1e-9);
    if (!ref.solution) return false;
    const host::BangBang& bb = *ref.solution;
    const double cut = uni(0, bb.total_s());
    auto plant = host::make_ideal_plant(host::plant_from_dynamics(wr, mp.zeta, mp.gain_m_per_duty));
    plant->reset({c.start.x_nm * 1e-9, 0, 0});
    plant->advance(std::fmin(cut, bb.t1_s), bb.first_sign * lim_d);
    if (cut > bb.t1_s) plant->advance(cut - bb.t1_s, -bb.first_sign * lim_d);
    // Coasting: the bridge off (duty 0) for up to two periods; light damping keeps the energy.
    if (c.kind == Kind::coast) plant->advance(uni(0, 4 * std::numbers::pi / wr), 0.0);
    const host::PlantState st = plant->state();
    c.start = State{static_cast<std::int32_t>(std::lround(st.x_m * 1e9)),
                    static_cast<std::int32_t>(std::lround(st.v_mps / wr * 1e9))};
    return true;
  }

  static bool holdable(const Case& c, std::int32_t x_nm) {
    const std::int64_t h = fx::div_round(std::int64_t{x_nm} * Duty::kOne, c.spec.gain_nm_per_duty);
    return (h < 0 ? -h : h) < c.limit.q16();
  }

  std::mt19937_64 main_;
  std::mt19937_64 coast_;
  std::mt19937_64* g_ = &main_;
  long count_ = 0;
};

struct Outcome {
  bool planned = false;
  PlanError error{};
  bool valid_refusal = false;  // refused with the continuous optimum confirming it (see run)
  double end_error_nm = 0;
  double bound_nm = 0;
  double worst_duty_excess = 0;  // max(|duty| - limit) over the stages, Q16 LSB (<= 0: within)
  std::uint32_t end_tick = 0;
  int braking_arcs = 0;  // the fallback's braking arcs before the one-reversal move
  bool failed() const { return planned ? end_error_nm > bound_nm || worst_duty_excess > 0 : !valid_refusal; }
};

// Counts the fallback's braking arcs in a plan.
struct BrakingCount {
  int arcs = 0;
  void enter(planner::PlanStage s) { arcs += s == planner::PlanStage::braking ? 1 : 0; }
  void leave(planner::PlanStage) {}
};

// Plans the case and judges it. A refusal is valid only for move_too_long, and only when the exact
// continuous optimum to the planner's own goal (the Q16 hold's rest) agrees: an arc within 64
// ticks of 65535 or beyond it, or no one-switch solution at all. no_trim_solution is never valid:
// from every start the generator makes (within three reaches of 0, see planner.hpp) the planner
// brakes first when no one-reversal move exists.
inline Outcome run(const Case& c) {
  Outcome out;
  const Model m = make_model(c.spec).value();
  const double w = c.spec.omega_urad_s * 1e-6;
  const double g_nm = c.spec.gain_nm_per_duty;
  out.bound_nm = end_error_bound_nm(c.spec);
  BrakingCount braking;
  const auto plan = plan_optimal(m, c.start, c.target, c.limit, braking);
  out.braking_arcs = braking.arcs;
  const host::PlantParams pp = host::plant_from_dynamics(w, c.spec.zeta_ppm * 1e-6, g_nm * 1e-9);
  if (!plan.ok()) {
    out.error = plan.error();
    const std::int64_t h = fx::div_round(std::int64_t{c.target.nm()} * Duty::kOne, c.spec.gain_nm_per_duty);
    const double goal_m = g_nm * 1e-9 * static_cast<double>(h) / Duty::kOne;
    const auto ref =
        host::solve_bang_bang({w, c.spec.zeta_ppm * 1e-6, g_nm * 1e-9}, c.limit.q16() / double{Duty::kOne},
                              c.start.x_nm * 1e-9, c.start.y_nm * 1e-9 * w, goal_m);
    const double tick_s = c.spec.tick_us * 1e-6;
    if (plan.error() == PlanError::move_too_long)
      out.valid_refusal =
          !ref.solution || std::fmax(ref.solution->t1_s, ref.solution->t2_s) / tick_s > 65535.0 - 64;
    return out;
  }
  out.planned = true;
  const OptimalPlan& p = plan.value();
  out.end_tick = p.end_tick;
  auto plant = host::make_ideal_plant(pp);
  plant->reset({c.start.x_nm * 1e-9, c.start.y_nm * 1e-9 * w, 0});
  out.worst_duty_excess = -1e9;
  for (std::size_t i = 0; i < p.profile.size(); ++i) {
    const Stage& s = p.profile[i];
    const double excess = std::abs(static_cast<double>(s.duty.q16())) - c.limit.q16();
    out.worst_duty_excess = std::fmax(out.worst_duty_excess, excess);
    if (i + 1 < p.profile.size())
      plant->advance(s.length.count() * c.spec.tick_us * 1e-6, s.duty.q16() / double{Duty::kOne});
  }
  const host::PlantState end = plant->state();
  const double goal_nm = g_nm * p.hold.q16() / Duty::kOne;
  out.end_error_nm = std::hypot(end.x_m * 1e9 - goal_nm, end.v_mps / w * 1e9);
  return out;
}

struct Summary {
  long plans = 0;
  long rest = 0, retarget = 0, coast = 0;
  long braked_coast = 0;  // coasting starts planned with braking arcs first
  long braked_other = 0;  // starts at rest or between two holdable rests braked first
  int most_braking_arcs = 0;
  long refused_valid = 0;        // refusals the continuous optimum confirms (arcs beyond the powers)
  long refused_invalid = 0;      // refusals of valid moves: must be 0
  long over_bound = 0;           // ends off the goal beyond the stated bound: must be 0
  long over_limit = 0;           // duties over the limit: must be 0
  double worst_error_ratio = 0;  // worst end error / bound
  double worst_duty_excess = -1e9;
  Case worst_case{};
  bool ok() const { return refused_invalid == 0 && over_bound == 0 && over_limit == 0; }
};

// Runs `count` cases from `seed`; `on_failure` sees every failing case.
template <class OnFailure>
Summary run_sweep(std::uint64_t seed, long count, OnFailure&& on_failure) {
  Summary sum;
  Generator gen{seed};
  for (long i = 0; i < count; ++i) {
    const Case c = gen.next();
    const Outcome o = run(c);
    ++sum.plans;
    ++(c.kind == Kind::rest ? sum.rest : c.kind == Kind::retarget ? sum.retarget : sum.coast);
    if (o.braking_arcs > 0) ++(c.kind == Kind::coast ? sum.braked_coast : sum.braked_other);
    if (o.braking_arcs > sum.most_braking_arcs) sum.most_braking_arcs = o.braking_arcs;
    if (!o.planned) {
      ++(o.valid_refusal ? sum.refused_valid : sum.refused_invalid);
    } else {
      if (o.end_error_nm > o.bound_nm) ++sum.over_bound;
      if (o.worst_duty_excess > 0) ++sum.over_limit;
      const double ratio = o.end_error_nm / o.bound_nm;
      if (ratio > sum.worst_error_ratio) {
        sum.worst_error_ratio = ratio;
        sum.worst_case = c;
      }
      sum.worst_duty_excess = std::fmax(sum.worst_duty_excess, o.worst_duty_excess);
    }
    if (o.failed()) on_failure(c, o);
  }
  return sum;
}

}  // namespace ldm::sweep
