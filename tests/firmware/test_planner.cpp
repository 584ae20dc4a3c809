// The time-optimal generator over the whole documented range: its switch instants against the
// double-precision continuous solve, and the move it plays (through scheduler, fake bridge and
// the exact host plant) against the continuous optimum's settling time and the bounds.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <sstream>
#include <vector>

#include "ldm/controller.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/host/metrics.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/host/reference.hpp"
#include "ldm/planner.hpp"

namespace {

using namespace ldm;

constexpr double kTick = 100e-6;
constexpr double kGain = 0.010 / 0.15;  // m per unit duty

host::PlantParams plant_for(double w, double zeta) { return host::plant_from_dynamics(w, zeta, kGain); }

Model model_for(double w, double zeta) {
  const auto m = make_model(ModelSpec{static_cast<std::uint32_t>(std::lround(w * 1e6)),
                                      static_cast<std::uint32_t>(std::lround(zeta * 1e6)),
                                      static_cast<std::int32_t>(std::lround(kGain * 1e9)), 100});
  EXPECT_TRUE(m.ok());
  return m.value();
}

Duty duty_of(double fraction) {
  return Duty::from_q16(static_cast<std::int32_t>(std::lround(fraction * 65536)));
}

// Settling time (2 % band of the move around the target) of the exact continuous bang-bang,
// sampled every tick / 16.
double reference_settling_s(const host::PlantParams& p, const host::BangBang& bb, double duty_max, double x0,
                            double target) {
  auto plant = host::make_ideal_plant(p);
  plant->reset(host::PlantState{x0, 0.0, 0.0});
  const double dt = kTick / 16;
  const double t_end = bb.total_s() + 0.05;
  std::vector<double> ts{0.0}, xs{x0};
  double t = 0;
  while (t < t_end) {
    // Advance exactly to each switch instant inside this sample.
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
  return host::step_metrics(ts, xs, 0.0, x0, target).settling_time_s;
}

struct Played {
  std::vector<double> t, x;
  host::PlantState end;
};

// Plays `profile` on the exact plant through the scheduler and fake bridge for n ticks.
Played play(const host::PlantParams& p, const Profile& profile, host::PlantState start, int n) {
  hal::FakeClock clock;
  hal::FakeBridge bridge{clock};
  Scheduler<hal::FakeBridge> sched{bridge, Duty::full()};
  sched.submit(profile, sched.next_tick());
  auto plant = host::make_ideal_plant(p);
  plant->reset(start);
  Played out;
  out.t.push_back(0.0);
  out.x.push_back(start.x_m);
  for (int k = 0; k < n; ++k) {
    sched.on_tick();
    plant->advance(kTick, bridge.applied_duty());
    clock.advance();
    out.t.push_back((k + 1) * kTick);
    out.x.push_back(plant->state().x_m);
  }
  out.end = plant->state();
  return out;
}

struct Case {
  double w, zeta, limit, from_frac, to_frac;
};

std::string describe(const Case& c) {
  std::ostringstream os;
  os << "w " << c.w << " zeta " << c.zeta << " limit " << c.limit << " from " << c.from_frac << " to "
     << c.to_frac << " (of the holdable range)";
  return os.str();
}

TEST(Planner, RestToRestOverTheDocumentedRangeIsOptimalAndLandsOnTarget) {
  int cases = 0;
  double worst_ratio = 0;
  double worst_excess_ticks = -1e9;  // (ours - 1.02 * reference) in ticks: must stay <= 1
  for (double w : {5.0, 12.0, 40.0, 150.0, 500.0}) {
    for (double zeta : {0.0, 0.05, 0.3, 0.7, 1.0, 1.25, 1.5}) {
      for (double limit : {0.35, 1.0}) {
        for (auto [from, to] : {std::pair{0.0, 0.5}, {0.0, -0.9}, {0.8, -0.8}, {-0.3, 0.2}, {0.6, 0.62}}) {
          const Case c{w, zeta, limit, from, to};
          SCOPED_TRACE(describe(c));
          const Model m = model_for(w, zeta);
          const host::PlantParams p = plant_for(w, zeta);
          const Duty lim = duty_of(limit);
          const double lim_d = lim.q16() / 65536.0;
          const double x0 = from * kGain * lim_d, xf = to * kGain * lim_d;
          const auto plan = plan_optimal(m, State{static_cast<std::int32_t>(std::lround(x0 * 1e9)), 0},
                                         PositionNm{static_cast<std::int32_t>(std::lround(xf * 1e9))}, lim);
          ASSERT_TRUE(plan.ok()) << to_string(plan.error());
          const auto ref = host::solve_bang_bang({w, zeta, kGain}, lim_d, x0, 0.0, xf);
          ASSERT_TRUE(ref.solution.has_value()) << ref.error;
          const host::BangBang& bb = *ref.solution;
          // Switch instants within one tick of the double-precision solve.
          EXPECT_EQ(plan.value().first_sign, bb.first_sign);
          EXPECT_NEAR(static_cast<double>(plan.value().switch_q16) / 65536.0, bb.t1_s / kTick, 1.0);
          EXPECT_NEAR(static_cast<double>(plan.value().end_q16) / 65536.0, bb.total_s() / kTick, 1.0);
          // Played on the exact plant: at rest on target, within the bounds.
          const int n = static_cast<int>(plan.value().end_tick) + 200;
          const Played run = play(p, plan.value().profile, host::PlantState{x0, 0, 0}, n);
          const auto metrics = host::step_metrics(run.t, run.x, 0.0, x0, xf);
          const double ref_settle = reference_settling_s(p, bb, lim_d, x0, xf);
          EXPECT_LE(metrics.settling_time_s, 1.02 * ref_settle + kTick) << "reference " << ref_settle;
          EXPECT_LE(metrics.overshoot_pct, 1.0);
          EXPECT_LE(metrics.reverse_pct, 0.5);
          EXPECT_LE(metrics.steady_state_error_pct, 0.5);
          EXPECT_LE(std::fabs(run.end.v_mps) / w, 0.005 * std::fabs(xf - x0)) << "still moving";
          worst_ratio = std::fmax(worst_ratio, metrics.settling_time_s / ref_settle);
          worst_excess_ticks =
              std::fmax(worst_excess_ticks, (metrics.settling_time_s - 1.02 * ref_settle) / kTick);
          ++cases;
        }
      }
    }
  }
  RecordProperty("cases", cases);
  RecordProperty("worst_settling_ratio", std::to_string(worst_ratio));
  std::printf(
      "rest-to-rest: %d cases, worst settling / continuous optimum = %.4f, "
      "worst (settling - 1.02 x optimum) = %.2f ticks\n",
      cases, worst_ratio, worst_excess_ticks);
}

// Retarget mid-move: the plan starts from the firmware's estimate of the moving state, still
// agrees with the continuous solve from that state, and ends at rest on the new target.
TEST(Planner, RetargetFromAMovingStateEndsAtRestOnTheNewTarget) {
  int cases = 0;
  for (double w : {5.0, 40.0, 500.0}) {
    for (double zeta : {0.0, 0.4, 1.0, 1.5}) {
      for (auto [to1, frac, to2] :
           {std::tuple{0.8, 0.3, -0.5}, {0.8, 0.6, 0.3}, {-0.7, 0.5, -0.9}, {0.5, 0.8, 0.55}}) {
        SCOPED_TRACE("w " + std::to_string(w) + " zeta " + std::to_string(zeta) + " to " +
                     std::to_string(to1) + " at " + std::to_string(frac) + " then " + std::to_string(to2));
        const Model m = model_for(w, zeta);
        const host::PlantParams p = plant_for(w, zeta);
        const Duty lim = Duty::full();
        hal::FakeClock clock;
        hal::FakeBridge bridge{clock};
        Controller<hal::FakeBridge> ctl{bridge, m, lim};
        auto plant = host::make_ideal_plant(p);
        plant->reset({});
        const auto first = ctl.move_to(PositionNm{static_cast<std::int32_t>(std::lround(to1 * kGain * 1e9))});
        ASSERT_TRUE(first.ok());
        const int switch_at = static_cast<int>(frac * first.value().end_tick);
        for (int k = 0; k < switch_at; ++k) {
          ctl.on_tick();
          plant->advance(kTick, bridge.applied_duty());
          clock.advance();
        }
        const State est = ctl.estimate();
        const host::PlantState truth = plant->state();
        EXPECT_NEAR(est.x_nm * 1e-9, truth.x_m, 2e-7);  // the estimate tracks the ideal plant
        const double xf = to2 * kGain;
        const auto plan = ctl.move_to(PositionNm{static_cast<std::int32_t>(std::lround(xf * 1e9))});
        ASSERT_TRUE(plan.ok()) << to_string(plan.error());
        const auto ref =
            host::solve_bang_bang({w, zeta, kGain}, 1.0, est.x_nm * 1e-9, est.y_nm * 1e-9 * w, xf);
        ASSERT_TRUE(ref.solution.has_value()) << ref.error;
        EXPECT_NEAR(static_cast<double>(plan.value().switch_q16) / 65536.0, ref.solution->t1_s / kTick, 1.0);
        EXPECT_NEAR(static_cast<double>(plan.value().end_q16) / 65536.0, ref.solution->total_s() / kTick,
                    1.0);
        const double move = std::fabs(xf - truth.x_m);
        for (std::uint32_t k = 0; k < plan.value().end_tick + 50; ++k) {
          ctl.on_tick();
          plant->advance(kTick, bridge.applied_duty());
          clock.advance();
        }
        EXPECT_LE(std::fabs(plant->state().x_m - xf), 0.005 * move + 1e-6);
        EXPECT_LE(std::fabs(plant->state().v_mps) / w, 0.005 * move + 1e-6);
        ++cases;
      }
    }
  }
  EXPECT_EQ(cases, 48);
}

TEST(Planner, RejectsWhatItCannotDoWithTheReason) {
  const Model m = model_for(50, 0.7);
  const State rest{};
  const PositionNm near_limit{static_cast<std::int32_t>(kGain * 0.5 * 1e9)};
  EXPECT_EQ(plan_optimal(m, rest, near_limit, Duty::from_centi_pct(5000)).error(),
            PlanError::target_not_holdable);
  EXPECT_EQ(plan_optimal(m, rest, PositionNm{1000}, Duty{}).error(), PlanError::duty_limit_invalid);
  EXPECT_EQ(plan_optimal(m, rest, PositionNm{1000}, Duty::from_q16(70000)).error(),
            PlanError::duty_limit_invalid);
  EXPECT_EQ(plan_optimal(m, State{1 << 30, 0}, PositionNm{1000}, Duty::full()).error(),
            PlanError::state_out_of_range);
  // Already at rest on target: just hold.
  const auto hold = plan_optimal(m, State{m.rest_nm(Duty::from_centi_pct(1500)), 0},
                                 PositionNm{m.rest_nm(Duty::from_centi_pct(1500))}, Duty::full());
  ASSERT_TRUE(hold.ok());
  EXPECT_EQ(hold.value().profile.size(), 1u);
}

}  // namespace
