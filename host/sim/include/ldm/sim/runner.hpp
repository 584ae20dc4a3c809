// The closed loop of the simulator: the firmware controller (the same generator, scheduler and
// estimator every target runs) drives the fake bridge, whose applied duty feeds the host plant.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "ldm/curve.hpp"
#include "ldm/hal/fake_bridge.hpp"
#include "ldm/hal/fake_current_sense.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/model.hpp"
#include "ldm/shaping/shapers.hpp"

namespace ldm::sim {

// shaped: the optimal move (as the firmware plans it from rest) convolved with an input shaper
// tuned to the firmware's model, played as explicit stages. robust: host/robust's planner for the
// firmware's model and an uncertainty set (RunConfig::robust_omega_pct, robust_zeta_pct), played
// as explicit stages.
enum class ProfileKind { single, dual, triple, quadruple, optimal, stages, shaped, robust };

// Model error: factors on the simulated plant's parameters. The firmware keeps its calibration
// (RunConfig::calibration, or the unscaled RunConfig::plant), as a drive calibrated once and then
// run with a heavier load, a softer spring or a weaker magnet would.
struct TrueScale {
  double mass = 1.0;
  double damping = 1.0;
  double stiffness = 1.0;
  double force_constant = 1.0;
  friend bool operator==(const TrueScale&, const TrueScale&) = default;
};

// The plant with the factors applied (every other parameter as given).
host::PlantParams scaled_plant(const host::PlantParams& plant, const TrueScale& scale);

// One stage of an explicit profile: signed duty in [-1, 1] for duration_s (the last holds).
struct StageSpec {
  double duty = 0.0;
  double duration_s = 0.0;
};

// One point of the drive's static curve (the paper's Figure 7): a duty fraction in [-1, 1] and the
// rest position it holds, in metres.
struct CurvePointSpec {
  double duty = 0.0;
  double rest_m = 0.0;
  friend bool operator==(const CurvePointSpec&, const CurvePointSpec&) = default;
};

// A target commanded at t_s (seconds from the start of the run).
struct MoveCommand {
  double t_s = 0.0;
  double target_m = 0.0;
};

struct RunConfig {
  // The simulated plant (the drive itself), with true_scale applied. Unless `calibration` is set,
  // also what the firmware is calibrated to (calibration_of).
  host::PlantParams plant = host::default_plant();
  // The firmware's calibration when it is not `plant`'s: a model of the drive as identified or
  // measured (ldm-sim --calibration FILE, e.g. a plant file of `ldm-sim identify --out`). The
  // firmware's Model (model_spec_for of it), the hold duties (from it and to it), the start's
  // hold, the shaped and robust planners and their plan cache all use it; `plant` is then only
  // the simulated plant (true_scale still scales `plant`, never this). Empty: `plant`'s.
  std::optional<host::PlantParams> calibration;
  double duty_max = 1.0;  // the duty limit, (0, 1]
  double tick_s = 100e-6;
  host::PwmModel pwm_model = host::PwmModel::averaged;
  // Under switching: where each period's ON time sits (centre: split around the period's ends, so
  // every tick boundary is the middle of a pulse, where the current sense samples).
  host::PwmAlignment pwm_alignment = host::PwmAlignment::edge;
  double pwm_hz = 20000.0;
  std::uint32_t pwm_counts = 65535;  // compare value of 100 % duty in the fake bridge
  double from_m = 0.0;               // start at rest here (held by its hold duty before t = 0)
  ProfileKind kind = ProfileKind::optimal;
  double t1_s = 0.0, t2_s = 0.0, t3_s = 0.0;  // timings of the paper's kinds
  std::vector<StageSpec> stages;              // for ProfileKind::stages
  shaping::Kind shaper = shaping::Kind::zvd;  // for ProfileKind::shaped
  double robust_omega_pct = 10.0;             // for ProfileKind::robust: omega within +-P %
  double robust_zeta_pct = 0.0;               // and zeta within +-Z % of the model's
  TrueScale true_scale;                       // the simulated plant only, never the calibration
  std::vector<MoveCommand> moves;             // at least one
  double duration_s = 0.2;
  // The firmware's static curve (AppConfig::curve): 2..16 points, duties and rests strictly
  // increasing (curve_for has the rules). Empty: the model's linear gain, as without it. It is
  // calibration, like the model: of the drive as measured, not of the plant true_scale makes.
  std::vector<CurvePointSpec> curve;
  // The current sense in the loop (the HAL's hal::FakeCurrentSense with these options: its scale,
  // noise and seed), or none. When set, the runner starts one and feeds it once per tick with the
  // simulated plant's coil current at the tick boundary, and every Sample carries the code it
  // returns, converted back to amps (Sample::sensed_current_a). Alignment: the conversion of
  // tick k is the current at t_k = k tick_s, the instant the duty of tick k starts (the duty of
  // sample k + 1, which the CSV writes on the row ending that tick): under centre-aligned PWM
  // the middle of the on-pulse (the counter's underflow), where the current is its period mean
  // to within the ripple's curvature (hal/current_sense.hpp). Sample k's sensed current is that
  // conversion, sample k's current_a with the sensor's noise, rounded to the code grid and
  // clipped at the codes' ends; the last sample's is the conversion at the end of the run.
  // Invalid options (bits outside 8..16, ...) are bad input (RunResult::error).
  std::optional<hal::FakeCurrentSenseOptions> current_sense;
};

// The plant the firmware is calibrated to: config.calibration when set, else config.plant.
const host::PlantParams& calibration_of(const RunConfig& config);

// The firmware's table of SI points: duties rounded to Q16 (to nearest), rests to whole nm. Empty
// string, or one line naming the point and the rule it breaks ("curve table: point 3 (20 %,
// 5.1 mm): ...").
std::string curve_for(const std::vector<CurvePointSpec>& points, Curve& out);

// A static curve as text, "D1:MM1,D2:MM2,...": duties in %, rests in mm, checked by curve_for
// (ldm-sim's and ldm-node's --curve). Empty string with the points in `out`, or one line that
// starts with `name` (the flag): "--curve: point 2: the rest is not a number (mm)".
std::string parse_curve(const std::string& text, const std::string& name, std::vector<CurvePointSpec>& out);

// The static curve of the run's plant (config.plant, the drive itself, without true_scale;
// config's PWM model) as a user measures it, host::measure_static_curve: `points` duties evenly spaced over
// [duty_lo, duty_hi], each held from rest at 0 until the coil stops moving. Throws as that does.
std::vector<CurvePointSpec> measure_curve(const RunConfig& config, std::size_t points, double duty_lo,
                                          double duty_hi);
// The same over the duty range a table of the drive covers by default: +-duty_max, narrowed on
// each side to the duty whose rest (host::static_rest_m) is 95 % of the way to that side's stop.
std::vector<CurvePointSpec> measure_curve(const RunConfig& config, std::size_t points);

// True when the run needs the full model (any non-ideal physics or switching PWM).
// The stroke-dependent terms (host::PlantParams::linear_in_x) count as non-ideal.
bool needs_full_model(const RunConfig& config);
// The options the run gives the full model (the reports that describe it use the same).
host::FullModelOptions full_model_options(const RunConfig& config);

struct Sample {
  double t_s, x_m, v_mps, duty, current_a;
  // With RunConfig::current_sense: the current sense's code at t_s in amps ((code - zero code)
  // x span / 2^bits; see RunConfig::current_sense for its alignment). NaN without one.
  double sensed_current_a = std::numeric_limits<double>::quiet_NaN();
};

// The stages the firmware played for one command, in SI units (last holds: duration 0).
struct PlayedProfile {
  double t_s = 0.0;     // when the command was sent
  double play_s = 0.0;  // when its profile's first stage was planned to start (lead ticks later)
  double target_m = 0.0;
  double start_m = 0.0;  // plant position when the command arrived
  std::vector<StageSpec> stages;
};

struct RunResult {
  std::vector<Sample> samples;  // t = 0 and the end of every tick
  std::vector<hal::BridgeEvent> events;
  std::vector<PlayedProfile> profiles;
  // ProfileKind::shaped: the shaper's impulses as played, their times rounded to whole ticks.
  std::vector<shaping::Impulse> impulses;
  double shaper_omega_rad_s = 0.0, shaper_zeta = 0.0;  // what the shaper was tuned to (the model)
  // ProfileKind::robust: the planner's figures (its design set's worst settling from the first
  // stage, the block length, its LPs and wall-clock time).
  struct Robust {
    double design_settle_s = 0.0;
    double block_s = 0.0;
    std::size_t design_plants = 0;
    std::size_t lp_solves = 0;
    double solve_time_s = 0.0;
  } robust;
  host::PlantWork work;  // what the plant model computed (integrator steps): bounded, see --help
  std::string error;     // empty on success; else one line naming the problem
  // With an error: true when the run broke down (a numerical failure of the plant model, out
  // of memory), false when the input asked for what cannot be done (exit status 1 vs 2).
  bool runtime_failure = false;
  bool ok() const { return error.empty(); }
};

// The firmware's calibration of a host plant for a tick: w, zeta and gain rounded to the
// fixed-point units; zeta includes the back-EMF damping Kf Ke / R, as a step-response
// calibration of the real drive would measure it. Returns an empty string, or the reason the plant is outside
// the range.
std::string model_spec_for(const host::PlantParams& plant, double tick_s, ModelSpec& out);
// The firmware's model of a run: model_spec_for(calibration_of(config), config.tick_s). Every
// part of the run that describes or plans with the firmware's model goes through this.
std::string firmware_model_spec(const RunConfig& config, ModelSpec& out);

RunResult run(const RunConfig& config);

}  // namespace ldm::sim
