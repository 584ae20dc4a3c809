// The simulator's closed loop: firmware controller -> fake bridge -> host plant, tick by tick.
#include "ldm/sim/runner.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string_view>
#include <utility>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/hal/lock.hpp"
#include "ldm/host/text.hpp"
#include "ldm/planner.hpp"
#include "ldm/robust/staged.hpp"

namespace ldm::sim {
namespace {

Duty to_duty(double fraction) {
  return Duty::from_q16(static_cast<std::int32_t>(std::lround(fraction * Duty::kOne)));
}

double to_fraction(Duty d) { return static_cast<double>(d.q16()) / Duty::kOne; }

Ticks to_ticks(double seconds, double tick_s) {
  return Ticks{static_cast<std::uint32_t>(std::lround(seconds / tick_s))};
}

std::string fmt(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

// The command a move of the run sends to the application, by profile kind.
Command command_for(const RunConfig& c, double target_m) {
  Command cmd;
  cmd.kind = CommandKind::move;
  cmd.target = PositionNm{static_cast<std::int32_t>(std::lround(target_m * 1e9))};
  cmd.t1 = to_ticks(c.t1_s, c.tick_s);
  cmd.t2 = to_ticks(c.t2_s, c.tick_s);
  cmd.t3 = to_ticks(c.t3_s, c.tick_s);
  switch (c.kind) {
    case ProfileKind::single: cmd.profile = MoveProfile::single; break;
    case ProfileKind::dual: cmd.profile = MoveProfile::dual; break;
    case ProfileKind::triple: cmd.profile = MoveProfile::triple; break;
    case ProfileKind::quadruple: cmd.profile = MoveProfile::quadruple; break;
    case ProfileKind::optimal:
    case ProfileKind::stages:
    case ProfileKind::shaped:
    case ProfileKind::robust: cmd.profile = MoveProfile::optimal; break;
  }
  return cmd;
}

PositionNm to_position(double metres) {
  return PositionNm{static_cast<std::int32_t>(std::lround(metres * 1e9))};
}

// The duty that holds target_m by the firmware's calibration (the curve's, or the model's gain),
// as a fraction, unrounded by the limit (for messages).
double hold_fraction(const RunConfig& c, const Curve* curve, double target_m) {
  if (curve == nullptr) return target_m / calibration_of(c).gain_m_per_duty();
  return static_cast<double>(curve->hold_q16(to_position(target_m).nm())) / Duty::kOne;
}

// One line naming why the application refused a move of the run.
std::string refusal_text(const RunConfig& c, const Curve* curve, const Refusal& r, double target_m) {
  if (r.reason != Reject::plan_failed) return std::string{"move refused: "} + to_string(r.reason);
  if (r.plan_error == PlanError::target_not_holdable) {
    const double hold = hold_fraction(c, curve, target_m);
    return "target " + fmt(target_m * 1e3) + " mm needs a hold duty of " + fmt(hold * 100) +
           " %, beyond the duty limit of " + fmt(c.duty_max * 100) + " %";
  }
  const char* kind = c.kind == ProfileKind::optimal ? "optimal profile: " : "profile: ";
  return std::string{kind} + to_string(r.plan_error);
}

// The shaped profile of a move from rest at `start` to `target_m`: the optimal move the firmware
// plans for its model (plan_optimal, the generator the App runs: from rest the App's predicted
// start is this state), convolved with the shaper tuned to the model's w and zeta on the tick
// grid. Its stages are a convex combination of the plan's (the amplitudes are positive and sum
// to 1), so every duty stays within the limit; the Q16 rounding to nearest cannot cross the
// limit either (an integer in Q16). Empty string, or the reason it cannot be played.
std::string shaped_profile(const RunConfig& c, const Model& model, const Curve* curve, State start,
                           Duty hold_before, double target_m, Profile& out, RunResult& r) {
  const ModelSpec& spec = model.spec();
  // With a curve, the move the App would plan (its chord gain and the curve's hold).
  const auto plan =
      curve != nullptr
          ? plan_on_curve(model, *curve, start, to_position(target_m), to_duty(c.duty_max))
          : plan_optimal(model, start, PositionNm{static_cast<std::int32_t>(std::lround(target_m * 1e9))},
                         to_duty(c.duty_max));
  if (!plan.ok()) return std::string{"optimal profile to shape: "} + to_string(plan.error());
  r.shaper_omega_rad_s = spec.omega_urad_s * 1e-6;
  r.shaper_zeta = spec.zeta_ppm * 1e-6;
  if (!(r.shaper_zeta <= shaping::max_damping_ratio(c.shaper)))
    return std::string{"--profile "} + shaping::name(c.shaper) +
           ": the shaper is defined for damping ratios up to " + fmt(shaping::max_damping_ratio(c.shaper)) +
           ", the model's is " + fmt(r.shaper_zeta);
  const auto impulses =
      shaping::on_tick_grid(shaping::shaper(c.shaper, r.shaper_omega_rad_s, r.shaper_zeta), c.tick_s);
  r.impulses.clear();
  for (const shaping::TickImpulse& i : impulses) r.impulses.push_back({i.tick * c.tick_s, i.a});
  const Profile& base = plan.value().profile;
  std::vector<shaping::TickStage> stages;
  for (std::size_t i = 0; i < base.size(); ++i)
    stages.push_back({to_fraction(base[i].duty), base[i].length.count()});
  const auto shaped = shaping::shape(stages, to_fraction(hold_before), impulses);
  // Neighbours whose duties round to the same Q16 step play as one stage.
  std::vector<Stage> q16;
  for (const shaping::TickStage& st : shaped) {
    const Duty d = to_duty(st.duty);
    if (!q16.empty() && q16.back().duty == d) {
      q16.back().length = Ticks{q16.back().length.count() + st.ticks};
    } else {
      q16.push_back(Stage{d, Ticks{st.ticks}});
    }
  }
  if (q16.size() > Profile::kCapacity)
    return "the shaped profile needs " + std::to_string(q16.size()) + " stages, the firmware holds " +
           std::to_string(Profile::kCapacity);
  out = Profile{};
  for (const Stage& st : q16) {
    if (!out.push(st.duty, st.length)) return "shaped profile: a duty beyond +-100 %";
  }
  return {};
}

// The robust profile of a move from rest at `start_m` (held by hold_before) to `target_m`: host/robust's
// planner for the firmware's model (w, zeta and gain as the firmware holds them) and the run's
// uncertainty set. The planner is deterministic, so one plan serves every run with the same
// request (ldm-sim robustness replays one calibration on many true plants): plans are kept per
// request. Empty string, or the reason; bad_input tells the two exits apart. With a curve, the
// request is the move mapped as plan_on_curve maps it: onto the line of the model's gain through
// the curve's duties of the start and the target (the planner's linear model is invariant under
// that scaling), so the profile ends on the curve's hold with the chord's gain.
std::string robust_profile(const RunConfig& c, const Model& model, const Curve* curve, double start_m,
                           double target_m, Profile& out, RunResult& r, bool& bad_input) {
  const ModelSpec& spec = model.spec();
  robust::RobustRequest rq;
  rq.omega_rad_s = spec.omega_urad_s * 1e-6;
  rq.zeta = spec.zeta_ppm * 1e-6;
  rq.gain_m_per_duty = spec.gain_nm_per_duty * 1e-9;
  rq.omega_pct = c.robust_omega_pct;
  rq.zeta_pct = c.robust_zeta_pct;
  rq.duty_limit = c.duty_max;
  rq.tick_s = c.tick_s;
  rq.start_m = start_m;
  rq.target_m = target_m;
  if (curve != nullptr) {
    const double hold = hold_fraction(c, curve, target_m);
    if (!(std::fabs(hold) < c.duty_max)) {
      bad_input = true;
      return "--profile robust: target " + fmt(target_m * 1e3) + " mm needs a hold duty of " +
             fmt(hold * 100) + " %, beyond the duty limit of " + fmt(c.duty_max * 100) + " %";
    }
    const double u0 = static_cast<double>(curve->duty_q30(to_position(start_m).nm())) / (1ll << 30);
    rq.start_m = rq.gain_m_per_duty * u0;
    rq.target_m = rq.gain_m_per_duty * hold;
  }
  rq.max_stages = Profile::kCapacity;
  static std::mutex mutex;
  static std::vector<std::pair<robust::RobustRequest, robust::RobustPlan>> plans;
  const auto same = [&](const robust::RobustRequest& a) {
    return a.omega_rad_s == rq.omega_rad_s && a.zeta == rq.zeta && a.gain_m_per_duty == rq.gain_m_per_duty &&
           a.omega_pct == rq.omega_pct && a.zeta_pct == rq.zeta_pct && a.duty_limit == rq.duty_limit &&
           a.tick_s == rq.tick_s && a.start_m == rq.start_m && a.target_m == rq.target_m &&
           a.max_stages == rq.max_stages && a.band == rq.band && a.overshoot == rq.overshoot;
  };
  robust::RobustPlan plan;
  {
    const std::lock_guard<std::mutex> lock(mutex);
    const auto it = std::find_if(plans.begin(), plans.end(), [&](const auto& p) { return same(p.first); });
    if (it != plans.end()) plan = it->second;
  }
  if (!plan.ok && plan.error.empty()) {
    plan = robust::plan_robust(rq);
    const std::lock_guard<std::mutex> lock(mutex);
    if (plans.size() >= 64) plans.erase(plans.begin());
    plans.emplace_back(rq, plan);
  }
  if (!plan.ok) {
    bad_input = plan.bad_input;
    return "--profile robust: " + plan.error;
  }
  r.robust = {plan.settle_s, static_cast<double>(plan.block_ticks) * c.tick_s, plan.design.size(),
              plan.lp_solves, plan.solve_time_s};
  out = Profile{};
  for (const robust::StagedStage& st : plan.stages) {
    if (!out.push(to_duty(st.duty), Ticks{st.ticks}))
      return "robust profile: more stages than the firmware holds";
  }
  return {};
}

struct NullWatchdog {
  void start() noexcept {}
  void feed() noexcept {}
};

}  // namespace

const host::PlantParams& calibration_of(const RunConfig& c) {
  return c.calibration ? *c.calibration : c.plant;
}

std::string firmware_model_spec(const RunConfig& c, ModelSpec& out) {
  return model_spec_for(calibration_of(c), c.tick_s, out);
}

host::PlantParams scaled_plant(const host::PlantParams& plant, const TrueScale& scale) {
  host::PlantParams p = plant;
  p.mass_kg *= scale.mass;
  p.damping_ns_per_m *= scale.damping;
  p.stiffness_n_per_m *= scale.stiffness;
  p.force_constant_n_per_a *= scale.force_constant;
  return p;
}

bool needs_full_model(const RunConfig& c) {
  return c.plant.inductance_h != 0.0 || c.plant.back_emf_v_s_per_m != 0.0 || c.plant.friction_n != 0.0 ||
         c.pwm_model == host::PwmModel::switching || !c.plant.linear_in_x();
}

std::string curve_for(const std::vector<CurvePointSpec>& points, Curve& out) {
  const auto where = [&](std::size_t i) {
    return "curve table: point " + std::to_string(i + 1) + " (" + fmt(points[i].duty * 100) + " %, " +
           fmt(points[i].rest_m * 1e3) + " mm): ";
  };
  if (points.size() < 2 || points.size() > Curve::kMaxPoints)
    return "curve table: " + std::to_string(points.size()) + (points.size() == 1 ? " point: " : " points: ") +
           to_string(points.size() < 2 ? CurveError::too_few_points : CurveError::too_many_points);
  std::vector<CurvePoint> q;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const CurvePointSpec& p = points[i];
    if (!(std::isfinite(p.duty) && std::fabs(p.duty) <= 1.0))
      return where(i) + to_string(CurveError::duty_out_of_range);
    if (!(std::isfinite(p.rest_m) && std::fabs(p.rest_m * 1e9) < 1073741823.5))
      return where(i) + to_string(CurveError::position_out_of_range);
    q.push_back(CurvePoint{to_duty(p.duty), to_position(p.rest_m)});
  }
  // make_curve checks point by point: the first prefix it refuses ends at the point to blame
  // (the reach of the extended ends is the whole table's).
  for (std::size_t n = 2; n <= q.size(); ++n) {
    const auto made = make_curve(std::span<const CurvePoint>{q.data(), n});
    if (made.ok()) {
      if (n == q.size()) out = made.value();
      continue;
    }
    if (made.error() == CurveError::reach_out_of_range && n == q.size())
      return "curve table: " + std::string{to_string(made.error())};
    if (made.error() != CurveError::reach_out_of_range) return where(n - 1) + to_string(made.error());
  }
  return {};
}

std::string parse_curve(const std::string& text, const std::string& name, std::vector<CurvePointSpec>& out) {
  using host::text::parse_number;
  using host::text::trim;
  if (trim(text).empty()) return name + ": empty (expected \"D1:MM1,D2:MM2,...\": duty in %, rest in mm)";
  std::vector<CurvePointSpec> points;
  std::size_t begin = 0, index = 0;
  for (;;) {
    const std::size_t comma = text.find(',', begin);
    const std::string_view item = trim(
        std::string_view{text}.substr(begin, comma == std::string::npos ? std::string::npos : comma - begin));
    const std::string where = name + ": point " + std::to_string(++index);
    const std::size_t colon = item.find(':');
    if (item.empty() || colon == std::string_view::npos)
      return where + " '" + std::string(item) + "' is not DUTY_PCT:MM";
    const auto duty_pct = parse_number(item.substr(0, colon));
    const auto mm = parse_number(item.substr(colon + 1));
    if (!duty_pct) return where + ": the duty is not a number (percent)";
    if (!mm) return where + ": the rest is not a number (mm)";
    points.push_back(CurvePointSpec{*duty_pct / 100.0, *mm * 1e-3});
    if (comma == std::string::npos) break;
    begin = comma + 1;
  }
  Curve table;
  if (std::string bad = curve_for(points, table); !bad.empty()) return name + ": " + bad;
  out = std::move(points);
  return {};
}

std::vector<CurvePointSpec> measure_curve(const RunConfig& c, std::size_t points, double duty_lo,
                                          double duty_hi) {
  std::vector<double> duties;
  for (std::size_t i = 0; i < points; ++i)
    duties.push_back(points == 1 ? duty_lo
                                 : duty_lo + (duty_hi - duty_lo) * static_cast<double>(i) /
                                                 static_cast<double>(points - 1));
  host::StaticCurveOptions opt;
  opt.tick_s = c.tick_s;
  std::vector<CurvePointSpec> out;
  for (const host::StaticCurvePoint& p :
       host::measure_static_curve(c.plant, full_model_options(c), duties, opt))
    out.push_back(CurvePointSpec{p.duty, p.rest_m});
  return out;
}

std::vector<CurvePointSpec> measure_curve(const RunConfig& c, std::size_t points) {
  // On each side, the largest duty within the limit whose rest stays 95 % of the way to the stop
  // (the rest grows with the duty: bisection).
  const auto edge = [&](double sign, double stop_m) {
    if (std::fabs(host::static_rest_m(c.plant, sign * c.duty_max)) <= 0.95 * std::fabs(stop_m))
      return c.duty_max;
    double lo = 0.0, hi = c.duty_max;
    for (int i = 0; i < 60; ++i) {
      const double mid = 0.5 * (lo + hi);
      (std::fabs(host::static_rest_m(c.plant, sign * mid)) <= 0.95 * std::fabs(stop_m) ? lo : hi) = mid;
    }
    return lo;
  };
  return measure_curve(c, points, -edge(-1.0, c.plant.stop_low_m), edge(1.0, c.plant.stop_high_m));
}

host::FullModelOptions full_model_options(const RunConfig& c) {
  host::FullModelOptions opt;
  opt.pwm_model = c.pwm_model;
  opt.pwm_alignment = c.pwm_alignment;
  opt.pwm_hz = c.pwm_hz;
  return opt;
}

std::string model_spec_for(const host::PlantParams& plant, double tick_s, ModelSpec& out) {
  const double w = plant.natural_frequency_rad_s();
  // Calibrated as a step-response measurement would see the drive: with voltage PWM, the
  // back-EMF current adds Kf Ke / R to the mechanical damping.
  const double c_eff =
      plant.damping_ns_per_m + plant.force_constant_n_per_a * plant.back_emf_v_s_per_m / plant.resistance_ohm;
  const double zeta = c_eff / (2.0 * std::sqrt(plant.stiffness_n_per_m * plant.mass_kg));
  const double gain_nm = plant.gain_m_per_duty() * 1e9;
  const double tick_us = tick_s * 1e6;
  if (!(w >= 5.0 && w <= 500.0)) return "natural frequency " + fmt(w) + " rad/s is outside 5..500 rad/s";
  if (!(zeta >= 0.0 && zeta <= 1.5)) return "damping ratio " + fmt(zeta) + " is outside 0..1.5";
  if (!(gain_nm >= 1e3 && gain_nm <= 536870912.0))
    return "position gain " + fmt(gain_nm * 1e-6) + " mm per full duty is outside 0.001..536 mm";
  if (!(tick_us >= 20.0 && tick_us <= 1000.0) || std::fabs(tick_us - std::round(tick_us)) > 1e-9)
    return "tick " + fmt(tick_us) + " us must be a whole number of microseconds in 20..1000";
  out = ModelSpec{
      static_cast<std::uint32_t>(std::lround(w * 1e6)), static_cast<std::uint32_t>(std::lround(zeta * 1e6)),
      static_cast<std::int32_t>(std::lround(gain_nm)), static_cast<std::uint32_t>(std::lround(tick_us))};
  const auto model = make_model(out);
  if (!model.ok()) return to_string(model.error());
  return {};
}

static RunResult run_checked(const RunConfig& c);

RunResult run(const RunConfig& c) {
  // The host plant reports bad arguments (a start outside the end stops, say) as
  // std::invalid_argument, and a breakdown of its integration (or of memory) otherwise; the
  // simulator turns both into its one-line error, telling the two apart.
  try {
    return run_checked(c);
  } catch (const std::invalid_argument& e) {
    RunResult r;
    r.error = e.what();
    return r;
  } catch (const std::exception& e) {
    RunResult r;
    r.error = e.what();
    r.runtime_failure = true;
    return r;
  }
}

static RunResult run_checked(const RunConfig& c) {
  RunResult r;
  if (auto bad = c.plant.validate()) {
    r.error = *bad;
    return r;
  }
  if (c.calibration) {
    if (auto bad = c.calibration->validate()) {
      r.error = "the calibration: " + *bad;
      return r;
    }
  }
  if (!(c.duty_max > 0.0 && c.duty_max <= 1.0)) {
    r.error = "duty limit " + fmt(c.duty_max * 100) + " % must be in (0, 100]";
    return r;
  }
  if (c.moves.empty()) {
    r.error = "no target: give --target-mm or --moves";
    return r;
  }
  ModelSpec spec;
  if (std::string bad = firmware_model_spec(c, spec); !bad.empty()) {
    r.error = c.calibration ? "the calibration: " + bad : bad;
    return r;
  }
  const auto model = make_model(spec);
  const double gain = calibration_of(c).gain_m_per_duty();  // the firmware's
  Curve curve_table;
  const Curve* curve = nullptr;
  if (!c.curve.empty()) {
    if (std::string bad = curve_for(c.curve, curve_table); !bad.empty()) {
      r.error = bad;
      return r;
    }
    curve = &curve_table;
  }
  // The start's hold: the firmware's (the curve's duty, or from / gain).
  const double hold0 = curve != nullptr
                           ? static_cast<double>(curve->hold_q16(to_position(c.from_m).nm())) / Duty::kOne
                           : c.from_m / gain;
  if (std::fabs(hold0) >= c.duty_max) {
    r.error = "start " + fmt(c.from_m * 1e3) + " mm is beyond what the duty limit can hold";
    return r;
  }

  hal::FakeClock clock;
  hal::FakeBridge bridge{clock, c.pwm_counts};
  hal::SpinLock lock;
  NullWatchdog dog;
  const State initial{static_cast<std::int32_t>(std::lround(c.from_m * 1e9)), 0};
  // The application the boards run, with the lead of a board at this tick; the fake bridge
  // needs no wake time. Planning runs between ticks, as the main loop would.
  const AppConfig config{to_duty(c.duty_max), ticks_covering(kPlanDeadlineUs, spec.tick_us), Ticks{0}, curve};
  App<hal::FakeBridge, NullWatchdog, hal::SpinLock> app{bridge, dog, lock, model.value(), config, initial};
  app.start();
  // The plant simulated is the true one (with the model error of --true-scale); the firmware's
  // model above is the calibration (calibration_of: c.calibration, or c.plant unscaled). Factors
  // of 1 leave every parameter bit for bit.
  const host::PlantParams truth = scaled_plant(c.plant, c.true_scale);
  if (auto bad = truth.validate()) {
    r.error = "--true-scale: the simulated plant: " + *bad;
    return r;
  }
  std::unique_ptr<host::Plant> plant;
  if (needs_full_model(c)) {
    plant = host::make_full_plant(truth, full_model_options(c));
  } else {
    plant = host::make_ideal_plant(truth);
  }
  // At rest where the hold duty holds the true plant (the firmware believes it at from_m: with
  // a scaled stiffness or force constant the two differ, as they would on a real drive; with a
  // curve or a plant bent by its stroke-dependent terms, by as much as the curve misses).
  const double x0 = curve != nullptr || !truth.linear_in_x() ? host::static_rest_m(truth, hold0)
                    : truth.gain_m_per_duty() == gain        ? c.from_m
                                                             : hold0 * truth.gain_m_per_duty();
  plant->reset(host::PlantState{x0, 0.0, hold0 * truth.supply_v / truth.resistance_ohm});
  Profile shaped;  // the shaped or robust profile
  if (c.kind == ProfileKind::robust) {
    if (c.moves.size() != 1 || c.moves.front().t_s != 0.0) {
      r.error = "--profile robust: plans one move from rest at t = 0";
      return r;
    }
    bool bad_input = false;
    if (std::string bad =
            robust_profile(c, model.value(), curve, c.from_m, c.moves.front().target_m, shaped, r, bad_input);
        !bad.empty()) {
      r.error = bad;
      r.runtime_failure = !bad_input;
      return r;
    }
  }
  if (c.kind == ProfileKind::shaped) {
    if (c.moves.size() != 1 || c.moves.front().t_s != 0.0) {
      r.error = std::string{"--profile "} + shaping::name(c.shaper) + ": shapes one move from rest at t = 0";
      return r;
    }
    if (std::string bad = shaped_profile(c, model.value(), curve, initial, to_duty(hold0),
                                         c.moves.front().target_m, shaped, r);
        !bad.empty()) {
      r.error = bad;
      return r;
    }
  }
  // At rest at the start: its hold duty was on before t = 0.
  app.hold_from_start(to_duty(hold0));

  // The current sense (RunConfig::current_sense): one conversion at each tick boundary, of the
  // coil current there; the constructor refuses bad options (std::invalid_argument: bad input).
  std::optional<hal::FakeCurrentSense> sense;
  if (c.current_sense) {
    sense.emplace(*c.current_sense);
    if (sense->start() != hal::Status::ok) {
      r.error = "the current sense did not start";
      r.runtime_failure = true;
      return r;
    }
  }
  // The conversion at this tick boundary, in amps (NaN without a current sense).
  const auto sensed_now = [&]() {
    if (!sense) return std::numeric_limits<double>::quiet_NaN();
    sense->feed(plant->state().current_a);
    const hal::CurrentScale scale = sense->scale();
    return (static_cast<double>(sense->latest()) - scale.zero_code) * (scale.span_ma * 1e-3) /
           std::ldexp(1.0, scale.bits);
  };

  const auto n_ticks = static_cast<std::uint64_t>(std::ceil(c.duration_s / c.tick_s - 1e-9));
  r.samples.reserve(n_ticks + 1);
  r.samples.push_back(Sample{0.0, plant->state().x_m, 0.0, hold0, plant->state().current_a, sensed_now()});
  std::size_t next_move = 0;
  std::uint32_t plans_seen = 0;
  for (std::uint64_t k = 0; k < n_ticks; ++k) {
    const double t = static_cast<double>(k) * c.tick_s;
    while (next_move < c.moves.size() && c.moves[next_move].t_s <= t + 1e-12) {
      const MoveCommand& mv = c.moves[next_move++];
      Reject sent = Reject::none;
      if (c.kind == ProfileKind::stages) {
        Profile stages;
        for (const StageSpec& st : c.stages) {
          if (!stages.push(to_duty(st.duty), to_ticks(st.duration_s, c.tick_s))) {
            r.error = "--stages: at most " + std::to_string(Profile::kCapacity) +
                      " stages with duties within +-100 %";
            return r;
          }
        }
        sent = app.submit_play(stages);
      } else if (c.kind == ProfileKind::shaped || c.kind == ProfileKind::robust) {
        sent = app.submit_play(shaped);  // played as given, like --stages
      } else {
        sent = app.submit(command_for(c, mv.target_m));
      }
      if (sent != Reject::none) {
        r.error = std::string{"move refused: "} + to_string(sent);
        return r;
      }
      r.profiles.push_back(PlayedProfile{
          .t_s = t, .play_s = 0.0, .target_m = mv.target_m, .start_m = plant->state().x_m, .stages = {}});
    }
    app.on_tick();
    app.poll();
    Refusal refused;
    if (app.next_refusal(refused)) {
      r.error = refusal_text(c, curve, refused, r.profiles.empty() ? 0.0 : r.profiles.back().target_m);
      return r;
    }
    if (app.status().plans != plans_seen) {  // the stages the application planned, for the report
      plans_seen = app.status().plans;
      const Profile& p = app.last_plan();
      r.profiles.back().play_s = app.last_plan_start().raw() * c.tick_s;
      std::vector<StageSpec>& stages = r.profiles.back().stages;
      stages.clear();
      for (std::size_t i = 0; i < p.size(); ++i) {
        const bool last = i + 1 == p.size();
        stages.push_back(StageSpec{to_fraction(p[i].duty), last ? 0.0 : p[i].length.count() * c.tick_s});
      }
    }
    plant->advance(c.tick_s, bridge.applied_duty());
    clock.advance();
    const host::PlantState s = plant->state();
    r.samples.push_back(Sample{static_cast<double>(k + 1) * c.tick_s, s.x_m, s.v_mps, bridge.applied_duty(),
                               s.current_a, sensed_now()});
  }
  r.events = bridge.events();
  r.work = plant->work();
  return r;
}

}  // namespace ldm::sim
