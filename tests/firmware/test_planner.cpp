// The time-optimal generator over the whole documented range: its switch instants against the
// double-precision continuous solve, and the move it plays (replayed stage by stage on the exact
// host plant, duty = q16 / 65536) against the continuous optimum's settling time, the stated
// end-state bound and the duty limit. Also the reviewer's regressions: refusals at small gains,
// the end error at large gains, and the command-line reproduction.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <sstream>
#include <vector>

#include "ldm/host/metrics.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/host/reference.hpp"
#include "ldm/planner.hpp"
#include "test_sweep_cases.hpp"

namespace {

using namespace ldm;

constexpr double kGain = 0.010 / 0.15;  // m per unit duty (the paper's plant)

Model model_of(const ModelSpec& spec) {
  const auto m = make_model(spec);
  EXPECT_TRUE(m.ok());
  return m.value();
}

ModelSpec spec_for(double w, double zeta, double gain_m = kGain, std::uint32_t tick_us = 100) {
  return ModelSpec{static_cast<std::uint32_t>(std::lround(w * 1e6)),
                   static_cast<std::uint32_t>(std::lround(zeta * 1e6)),
                   static_cast<std::int32_t>(std::lround(gain_m * 1e9)), tick_us};
}

// The host plant with exactly the model's parameters.
host::PlantParams plant_of(const ModelSpec& s) {
  return host::plant_from_dynamics(s.omega_urad_s * 1e-6, s.zeta_ppm * 1e-6, s.gain_nm_per_duty * 1e-9);
}

double tick_s(const ModelSpec& s) { return s.tick_us * 1e-6; }

Duty duty_of(double fraction) {
  return Duty::from_q16(static_cast<std::int32_t>(std::lround(fraction * 65536)));
}

host::PlantState start_state(const ModelSpec& s, State st) {
  return host::PlantState{st.x_nm * 1e-9, st.y_nm * 1e-9 * s.omega_urad_s * 1e-6, 0.0};
}

// The end state of a profile's transient, one advance() per stage.
host::PlantState play_to_end(const ModelSpec& s, const Profile& p, host::PlantState start) {
  auto plant = host::make_ideal_plant(plant_of(s));
  plant->reset(start);
  for (std::size_t i = 0; i + 1 < p.size(); ++i)
    plant->advance(p[i].length.count() * tick_s(s), p[i].duty.q16() / 65536.0);
  return plant->state();
}

// The state after `ticks` ticks of the profile (the hold continuing past its end).
host::PlantState play_for(const ModelSpec& s, const Profile& p, host::PlantState start, std::uint64_t ticks) {
  auto plant = host::make_ideal_plant(plant_of(s));
  plant->reset(start);
  for (std::size_t i = 0; i < p.size() && ticks > 0; ++i) {
    const bool last = i + 1 == p.size();
    const std::uint64_t n = last ? ticks : std::min<std::uint64_t>(ticks, p[i].length.count());
    plant->advance(static_cast<double>(n) * tick_s(s), p[i].duty.q16() / 65536.0);
    ticks -= n;
  }
  return plant->state();
}

// The sampled trajectory, each tick, for the step metrics.
struct Played {
  std::vector<double> t, x;
};
Played sample(const ModelSpec& s, const Profile& p, host::PlantState start, std::uint64_t ticks) {
  auto plant = host::make_ideal_plant(plant_of(s));
  plant->reset(start);
  Played out;
  out.t.push_back(0.0);
  out.x.push_back(start.x_m);
  std::uint64_t k = 0;
  for (std::size_t i = 0; i < p.size() && k < ticks; ++i) {
    const bool last = i + 1 == p.size();
    const std::uint64_t n = last ? ticks - k : p[i].length.count();
    for (std::uint64_t j = 0; j < n && k < ticks; ++j, ++k) {
      plant->advance(tick_s(s), p[i].duty.q16() / 65536.0);
      out.t.push_back(static_cast<double>(k + 1) * tick_s(s));
      out.x.push_back(plant->state().x_m);
    }
  }
  return out;
}

// |(x - goal, v / w)| in nm at the end of the transient, against the planner's stated bound.
double end_error_nm(const ModelSpec& s, const OptimalPlan& p, host::PlantState start) {
  const host::PlantState e = play_to_end(s, p.profile, start);
  const double goal_nm = s.gain_nm_per_duty * static_cast<double>(p.hold.q16()) / 65536.0;
  return std::hypot(e.x_m * 1e9 - goal_nm, e.v_mps / (s.omega_urad_s * 1e-6) * 1e9);
}

bool within_limit(const Profile& p, Duty limit) {
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p[i].duty.magnitude() > limit) return false;
  return true;
}

// Settling time (2 % band of the move around the target) of the exact continuous bang-bang,
// sampled every tick / 16.
double reference_settling_s(const ModelSpec& s, const host::BangBang& bb, double duty_max,
                            host::PlantState x0, double target) {
  auto plant = host::make_ideal_plant(plant_of(s));
  plant->reset(x0);
  const double dt = tick_s(s) / 16;
  const double t_end = bb.total_s() + 0.05;
  std::vector<double> ts{0.0}, xs{x0.x_m};
  double t = 0;
  while (t < t_end) {
    double step = dt;
    const double edges[2] = {bb.t1_s, bb.total_s()};
    for (double e : edges)
      if (e > t + 1e-15 && e < t + step) step = e - t;
    const double u = t < bb.t1_s - 1e-15        ? bb.first_sign * duty_max
                     : t < bb.total_s() - 1e-15 ? -bb.first_sign * duty_max
                                                : bb.hold_duty;
    plant->advance(step, u);
    t += step;
    ts.push_back(t);
    xs.push_back(plant->state().x_m);
  }
  return host::step_metrics(ts, xs, 0.0, x0.x_m, target).settling_time_s;
}

TEST(Planner, RestToRestOverTheDocumentedRangeIsOptimalAndLandsOnTarget) {
  double worst_ratio = 0;
  double worst_excess_ticks = -1e9;  // (ours - 1.02 * reference) in ticks: must stay <= 1
  for (double w : {5.0, 12.0, 40.0, 150.0, 500.0}) {
    for (double zeta : {0.0, 0.05, 0.3, 0.7, 1.0, 1.25, 1.5}) {
      for (double limit : {0.35, 1.0}) {
        for (auto [from, to] : {std::pair{0.0, 0.5}, {0.0, -0.9}, {0.8, -0.8}, {-0.3, 0.2}, {0.6, 0.62}}) {
          const ModelSpec s = spec_for(w, zeta);
          SCOPED_TRACE(sweep::describe(sweep::Case{s, duty_of(limit), {}, {}, sweep::Kind::rest}) + " from " +
                       std::to_string(from) + " to " + std::to_string(to));
          const Model m = model_of(s);
          const Duty lim = duty_of(limit);
          const double lim_d = lim.q16() / 65536.0;
          const double x0 = from * kGain * lim_d, xf = to * kGain * lim_d;
          const State start{static_cast<std::int32_t>(std::lround(x0 * 1e9)), 0};
          const auto plan =
              plan_optimal(m, start, PositionNm{static_cast<std::int32_t>(std::lround(xf * 1e9))}, lim);
          ASSERT_TRUE(plan.ok()) << to_string(plan.error());
          const OptimalPlan& p = plan.value();
          const auto ref = host::solve_bang_bang({w, zeta, kGain}, lim_d, x0, 0.0, xf);
          ASSERT_TRUE(ref.solution.has_value()) << ref.error;
          const host::BangBang& bb = *ref.solution;
          // Switch instants within one tick of the double-precision solve.
          EXPECT_EQ(p.first_sign, bb.first_sign);
          EXPECT_NEAR(static_cast<double>(p.switch_q16) / 65536.0, bb.t1_s / tick_s(s), 1.0);
          EXPECT_NEAR(static_cast<double>(p.end_q16) / 65536.0, bb.total_s() / tick_s(s), 1.0);
          EXPECT_TRUE(within_limit(p.profile, lim));
          // Played on the exact plant: at rest on the goal within the stated bound, settling as
          // fast as the continuous optimum allows (2 % band, plus one tick).
          const host::PlantState h0 = start_state(s, start);
          EXPECT_LE(end_error_nm(s, p, h0), sweep::end_error_bound_nm(s));
          const Played run = sample(s, p.profile, h0, p.end_tick + 200);
          const auto metrics = host::step_metrics(run.t, run.x, 0.0, x0, xf);
          const double ref_settle = reference_settling_s(s, bb, lim_d, h0, xf);
          EXPECT_LE(metrics.settling_time_s, 1.02 * ref_settle + tick_s(s)) << "reference " << ref_settle;
          EXPECT_LE(metrics.overshoot_pct, 1.0);
          EXPECT_LE(metrics.reverse_pct, 0.5);
          worst_ratio = std::fmax(worst_ratio, metrics.settling_time_s / ref_settle);
          worst_excess_ticks =
              std::fmax(worst_excess_ticks, (metrics.settling_time_s - 1.02 * ref_settle) / tick_s(s));
        }
      }
    }
  }
  std::printf("figure planner_rest_to_rest_worst_settling_excess %.2f ticks (limit 1)\n", worst_excess_ticks);
  std::printf("  (settling over the 1.02 x continuous optimum; worst plain ratio %.4f)\n", worst_ratio);
}

// Retarget mid-move: the plan starts from the state the coil is in partway through another plan
// (played on the exact plant), agrees with the continuous solve from that state, and ends at rest
// on the new target.
TEST(Planner, RetargetFromAMovingStateEndsAtRestOnTheNewTarget) {
  for (double w : {5.0, 40.0, 500.0}) {
    for (double zeta : {0.0, 0.4, 1.0, 1.5}) {
      for (auto [to1, frac, to2] :
           {std::tuple{0.8, 0.3, -0.5}, {0.8, 0.6, 0.3}, {-0.7, 0.5, -0.9}, {0.5, 0.8, 0.55}}) {
        SCOPED_TRACE("w " + std::to_string(w) + " zeta " + std::to_string(zeta) + " to " +
                     std::to_string(to1) + " at " + std::to_string(frac) + " then " + std::to_string(to2));
        const ModelSpec s = spec_for(w, zeta);
        const Model m = model_of(s);
        const Duty lim = Duty::full();
        const auto first = plan_optimal(
            m, State{}, PositionNm{static_cast<std::int32_t>(std::lround(to1 * kGain * 1e9))}, lim);
        ASSERT_TRUE(first.ok());
        const auto cut = static_cast<std::uint64_t>(frac * first.value().end_tick);
        const host::PlantState truth = play_for(s, first.value().profile, {}, cut);
        const double wr = s.omega_urad_s * 1e-6;
        const State moving{static_cast<std::int32_t>(std::lround(truth.x_m * 1e9)),
                           static_cast<std::int32_t>(std::lround(truth.v_mps / wr * 1e9))};
        // The retarget must really start from a moving state, or this tests nothing new.
        EXPECT_GT(std::abs(moving.y_nm), 0.01 * kGain * 1e9) << "start is not moving";
        const double xf = to2 * kGain;
        const auto plan =
            plan_optimal(m, moving, PositionNm{static_cast<std::int32_t>(std::lround(xf * 1e9))}, lim);
        ASSERT_TRUE(plan.ok()) << to_string(plan.error());
        const host::PlantState h0 = start_state(s, moving);
        const auto ref = host::solve_bang_bang({wr, s.zeta_ppm * 1e-6, kGain}, 1.0, h0.x_m, h0.v_mps, xf);
        ASSERT_TRUE(ref.solution.has_value()) << ref.error;
        EXPECT_EQ(plan.value().first_sign, ref.solution->first_sign);
        EXPECT_NEAR(static_cast<double>(plan.value().switch_q16) / 65536.0, ref.solution->t1_s / tick_s(s),
                    1.0);
        EXPECT_NEAR(static_cast<double>(plan.value().end_q16) / 65536.0, ref.solution->total_s() / tick_s(s),
                    1.0);
        EXPECT_TRUE(within_limit(plan.value().profile, lim));
        EXPECT_LE(end_error_nm(s, plan.value(), h0), sweep::end_error_bound_nm(s));
      }
    }
  }
}

TEST(Planner, RejectsWhatItCannotDoWithTheReason) {
  const Model m = model_of(spec_for(50, 0.7));
  const State rest{};
  const PositionNm near_limit{static_cast<std::int32_t>(kGain * 0.5 * 1e9)};
  EXPECT_EQ(plan_optimal(m, rest, near_limit, Duty::from_centi_pct(5000)).error(),
            PlanError::target_not_holdable);
  EXPECT_EQ(plan_optimal(m, rest, PositionNm{1000}, Duty{}).error(), PlanError::duty_limit_invalid);
  EXPECT_EQ(plan_optimal(m, rest, PositionNm{1000}, Duty::from_q16(70000)).error(),
            PlanError::duty_limit_invalid);
  EXPECT_EQ(plan_optimal(m, State{1 << 30, 0}, PositionNm{1000}, Duty::full()).error(),
            PlanError::state_out_of_range);
  EXPECT_EQ(plan_optimal(m, State{0, -(1 << 30)}, PositionNm{1000}, Duty::full()).error(),
            PlanError::state_out_of_range);
  EXPECT_TRUE(plan_optimal(m, State{(1 << 30) - 1, 0}, PositionNm{1000}, Duty::full()).ok() ||
              plan_optimal(m, State{(1 << 30) - 1, 0}, PositionNm{1000}, Duty::full()).error() !=
                  PlanError::state_out_of_range);
  // Undamped, spinning at ten times the reach: neither one reversal nor three braking arcs before
  // it stop it on the goal (each arc takes about two reaches off).
  const Model undamped = model_of(spec_for(50, 0.0));
  const auto spin = plan_optimal(undamped, State{0, static_cast<std::int32_t>(10 * kGain * 1e9 * 0.2)},
                                 PositionNm{0}, Duty::from_centi_pct(2000));
  ASSERT_FALSE(spin.ok());
  EXPECT_EQ(spin.error(), PlanError::no_trim_solution);
  // A slow, heavily damped plant on short ticks with a hold near the limit: the arc would last
  // beyond the 65535 ticks the powers reach.
  const Model slow = model_of(spec_for(5, 1.5, kGain, 20));
  const auto creep = plan_optimal(slow, State{}, PositionNm{static_cast<std::int32_t>(0.0299 * kGain * 1e9)},
                                  Duty::from_centi_pct(300));
  ASSERT_FALSE(creep.ok());
  EXPECT_EQ(creep.error(), PlanError::move_too_long);
  // Already at rest on the goal: just hold.
  const auto hold = plan_optimal(m, State{m.rest_nm(Duty::from_centi_pct(1500)), 0},
                                 PositionNm{m.rest_nm(Duty::from_centi_pct(1500))}, Duty::full());
  ASSERT_TRUE(hold.ok());
  EXPECT_EQ(hold.value().profile.size(), 1u);
  EXPECT_LE(end_error_nm(m.spec(), hold.value(),
                         start_state(m.spec(), State{m.rest_nm(Duty::from_centi_pct(1500)), 0})),
            sweep::end_error_bound_nm(m.spec()));
}

// After an e-stop the bridge is off and an undamped or lightly damped coil coasts on with the energy
// it had: about 0, with an amplitude of up to three reaches (a full stroke at the limit). Where no
// one-reversal move reaches the target the plan brakes first (full drive against the motion until
// the velocity turns, one arc or two), then makes the one-reversal move: every such start gets a
// plan, which ends at rest on the goal within the stated bound with every duty within the limit,
// and whose tick fields count from the start.
TEST(Planner, CoastingStartsBrakeFirstWhenNeededAndLandOnTheGoal) {
  int plans = 0, braked = 0, two_arcs = 0, failed = 0;
  double worst = 0;  // end error / bound
  for (const auto& [w, zeta, tick] : {std::tuple{5.0, 0.0, 100u},
                                      {5.0, 0.01, 20u},
                                      {41.27, 0.0, 100u},
                                      {150.0, 0.03, 1000u},
                                      {500.0, 0.0, 1000u}}) {
    const ModelSpec s = spec_for(w, zeta, kGain, tick);
    const Model m = model_of(s);
    const Duty limit = Duty::from_q16(37'989);  // the default calibration's 57.97 %
    const double reach = m.rest_nm(limit);
    for (double amplitude : {0.5, 0.98, 1.3, 1.9, 2.5, 2.95}) {
      for (int k = 0; k < 24; ++k) {
        const double phase = 2 * std::numbers::pi * k / 24 + 0.1;
        const State start{static_cast<std::int32_t>(std::lround(amplitude * reach * std::cos(phase))),
                          static_cast<std::int32_t>(std::lround(amplitude * reach * std::sin(phase)))};
        for (double to : {-0.98, -0.6, 0.0, 0.6, 0.98}) {
          const sweep::Case c{s, limit, start, PositionNm{static_cast<std::int32_t>(std::lround(to * reach))},
                              sweep::Kind::coast};
          const sweep::Outcome o = sweep::run(c);
          ++plans;
          braked += o.braking_arcs > 0 ? 1 : 0;
          two_arcs += o.braking_arcs > 1 ? 1 : 0;
          if (!o.planned || o.failed()) {
            ++failed;
            if (failed <= 10)
              ADD_FAILURE() << (o.planned ? "end error " + std::to_string(o.end_error_nm) + " nm"
                                          : std::string{"refused: "} + to_string(o.error))
                            << ": " << sweep::describe(c);
            continue;
          }
          worst = std::fmax(worst, o.end_error_nm / o.bound_nm);
          // The tick fields count from the start: the hold starts after the whole transient.
          const auto plan = plan_optimal(m, start, c.target, limit);
          EXPECT_EQ(plan.value().end_tick, plan.value().profile.transient_ticks()) << sweep::describe(c);
          EXPECT_LT(plan.value().switch_tick, plan.value().end_tick) << sweep::describe(c);
        }
      }
    }
  }
  EXPECT_EQ(failed, 0);
  EXPECT_GT(braked, plans / 10);  // the grid must reach the fallback, or it tests nothing
  EXPECT_GT(two_arcs, 0);
  std::printf("figure planner_coasting_failures %d plans (limit 0)\n", failed);
  std::printf("figure planner_coasting_worst_end_error_of_bound %.1f percent (limit 100)\n", 100 * worst);
  std::printf("  (%d plans, %d braked first, %d of them with two arcs)\n", plans, braked, two_arcs);
}

// The goal is the Q16 hold's rest: within gain / 2^17 of the target (plus goal_nm's own rounding).
TEST(Planner, GoalIsWithinHalfAQ16StepOfTheTarget) {
  for (std::int32_t gain : {1000, 37'000, 66'666'667, 1 << 29}) {
    const Model m = model_of(ModelSpec{50'000'000, 700'000, gain, 100});
    for (int i = -50; i <= 50; ++i) {
      const auto target = static_cast<std::int32_t>(static_cast<std::int64_t>(gain) * i * 997 / 100'000);
      const auto plan = plan_optimal(m, State{}, PositionNm{target}, Duty::full());
      ASSERT_TRUE(plan.ok());
      EXPECT_LE(std::abs(plan.value().goal_nm - target), gain / 131072.0 + 0.5) << "gain " << gain;
    }
  }
}

// Issue item 1: no refusals at small gains (1..100 um per full duty), where the trim system was
// quantised away in nm. A grid over plants, ticks, limits and moves from rest; a refusal passes
// only when the continuous optimum confirms it (an arc beyond the 65535 ticks the powers reach).
TEST(Planner, SmallGainsNeverRefuseAndLandWithinTheBound) {
  int plans = 0, failed = 0, confirmed = 0;
  for (std::int32_t gain : {1000, 1733, 4100, 9999, 27'000, 99'000}) {
    for (std::uint32_t w : {5'000'000u, 42'511'209u, 311'011'558u}) {
      for (std::uint32_t zeta : {0u, 168'820u, 689'132u, 1'500'000u}) {
        for (std::uint32_t tick : {20u, 108u, 1000u}) {
          if (std::uint64_t{w} * tick > 500'000'000'000u) continue;
          const ModelSpec s{w, zeta, gain, tick};
          const Model m = model_of(s);
          for (std::int32_t lim : {655, 5963, 65'536}) {
            const Duty limit = Duty::from_q16(lim);
            const std::int64_t reach = m.rest_nm(limit);
            for (auto [a, b] : {std::pair{-5, 4}, {-65, 90}, {0, 1}, {90, -95}}) {
              const auto at = [&](int pct) { return static_cast<std::int32_t>(reach * pct / 100); };
              const sweep::Case c{s, limit, State{at(a), 0}, PositionNm{at(b)}, sweep::Kind::rest};
              const sweep::Outcome o = sweep::run(c);
              ++plans;
              if (!o.planned && o.valid_refusal) ++confirmed;
              if (o.failed()) {
                ++failed;
                ADD_FAILURE() << (o.planned ? "end error " + std::to_string(o.end_error_nm) + " nm"
                                            : std::string{to_string(o.error)})
                              << ": " << sweep::describe(c);
              }
            }
          }
        }
      }
    }
  }
  EXPECT_EQ(failed, 0);
  EXPECT_LT(confirmed, plans / 10);  // the grid must mostly plan, or it tests nothing
  std::printf("figure planner_small_gain_failures %d plans (limit 0)\n", failed);
  std::printf("  (%d plans, %d refusals confirmed by the continuous optimum)\n", plans, confirmed);
}

// Issue item 2: at the largest gain (2^29 nm per full duty, a Q16 step of hold duty is 8 um) the
// end state of tiny moves from moving states stays within the bound, so the trim duties' Q16
// rounding is chosen, not left to chance: on fast plants with long ticks one LSB of a free tick
// moves the end by up to half the goal's own quantization.
TEST(Planner, LargeGainTinyMovesFromMovingStatesEndWithinTheBound) {
  double worst = 0;  // end error / bound
  for (std::uint32_t w : {150'000'000u, 333'000'000u, 500'000'000u}) {
    for (std::uint32_t zeta : {0u, 50'000u, 500'000u, 1'000'000u}) {
      for (std::uint32_t tick : {300u, 1000u}) {
        if (std::uint64_t{w} * tick > 500'000'000'000u) continue;
        const ModelSpec s{w, zeta, 1 << 29, tick};
        const Model m = model_of(s);
        for (std::int32_t lim : {6553, 65'536}) {
          const Duty limit = Duty::from_q16(lim);
          for (int k = 0; k < 12; ++k) {
            // Moving: a few ticks into a move of a few percent of the reach, then a tiny retarget.
            const std::int32_t reach = m.rest_nm(limit);
            const auto first =
                plan_optimal(m, State{reach / 3, 0}, PositionNm{reach / 3 + reach / 40}, limit);
            ASSERT_TRUE(first.ok());
            const host::PlantState h = play_for(s, first.value().profile, start_state(s, State{reach / 3, 0}),
                                                static_cast<std::uint64_t>(1 + k % 3));
            const State moving{static_cast<std::int32_t>(std::lround(h.x_m * 1e9)),
                               static_cast<std::int32_t>(std::lround(h.v_mps / (w * 1e-6) * 1e9))};
            const PositionNm target{moving.x_nm + (k - 6) * 700};
            const auto plan = plan_optimal(m, moving, target, limit);
            ASSERT_TRUE(plan.ok()) << to_string(plan.error());
            const double e = end_error_nm(s, plan.value(), start_state(s, moving));
            EXPECT_LE(e, sweep::end_error_bound_nm(s))
                << sweep::describe({s, limit, moving, target, sweep::Kind::retarget});
            worst = std::fmax(worst, e / sweep::end_error_bound_nm(s));
          }
        }
      }
    }
  }
  std::printf("figure planner_large_gain_worst_end_error_of_bound %.1f percent (limit 100)\n", 100 * worst);
}

// The reviewer's command line: ldm-sim --mass 0.01 --resistance 3.6 --supply 12 --stiffness
// 0.44466958196185713 --damping 0.058595176291871588 --force-constant 0.00029336349876698517
// --tick-us 53 --duty-max 20.72 --from-mm 0.091 --target-mm 0.026 (ideal model) was refused with
// no_trim_solution; 0.027 worked. The calibration as ldm-sim computes it.
TEST(Planner, TheReviewersReproductionPlansAndLands) {
  const double mass = 0.01, k = 0.44466958196185713, c = 0.058595176291871588, kf = 0.00029336349876698517;
  const double w = std::sqrt(k / mass);
  const double zeta = c / (2.0 * std::sqrt(k * mass));
  const double gain_m = kf * 12.0 / (3.6 * k);
  const ModelSpec s{static_cast<std::uint32_t>(std::lround(w * 1e6)),
                    static_cast<std::uint32_t>(std::lround(zeta * 1e6)),
                    static_cast<std::int32_t>(std::lround(gain_m * 1e9)), 53};
  const Model m = model_of(s);
  const Duty limit = duty_of(0.2072);
  for (double target_mm : {0.026, 0.027}) {
    SCOPED_TRACE("target " + std::to_string(target_mm) + " mm");
    const State start{91'000, 0};
    const auto plan =
        plan_optimal(m, start, PositionNm{static_cast<std::int32_t>(std::lround(target_mm * 1e6))}, limit);
    ASSERT_TRUE(plan.ok()) << to_string(plan.error());
    EXPECT_TRUE(within_limit(plan.value().profile, limit));
    EXPECT_LE(end_error_nm(s, plan.value(), start_state(s, start)), sweep::end_error_bound_nm(s));
  }
}

}  // namespace
