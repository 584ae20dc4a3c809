// ldm-sim's command line: CLI11 collects the flags as text, and the checks below turn them into
// a RunConfig with one-line messages that name the flag, the rule and the value given.
#include "options.hpp"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <optional>
#include <string_view>
#include <vector>

#include "ldm/host/text.hpp"
#include "ldm/profile.hpp"
#include "ldm/robust/staged.hpp"
#include "ldm/shaping/shapers.hpp"
#include "plant_file.hpp"

#ifndef LDM_VERSION
#define LDM_VERSION "unknown"
#endif

namespace ldm::sim::cli {
namespace {

using host::text::fmt;
using host::text::parse_number;
using host::text::trim;

// Thrown by the checks below, caught in parse(): bad input ends the parse with one message.
struct Invalid {
  std::string message;
};

[[noreturn]] void fail(std::string message) { throw Invalid{std::move(message)}; }

// The firmware plays duties in Q16 (65536 = 100 %), rounded to the nearest step as the
// simulator hands them over; a non-zero duty that rounds to 0 would silently play nothing.
constexpr double kDutyStepPct = 100.0 / Duty::kOne;
bool rounds_to_zero(double duty_pct) { return std::lround(std::fabs(duty_pct) / kDutyStepPct) == 0; }
std::string rounds_to_zero_message(double duty_pct) {
  char step[32];
  std::snprintf(step, sizeof step, "%.3g", kDutyStepPct);
  return fmt(duty_pct) + " % rounds to 0 in the firmware's Q16 duty (steps of 100/65536 = " + step + " %)";
}

// One sample per tick is kept in memory (and in the CSV).
constexpr double kMaxTicks = 2e6;
// Switching PWM integrates every edge (2 per period): at most this many per run. The error
// control takes 1 to 5 steps per edge with the default coil, and up to about 110 with a coil
// just above its quasi-static limit (host::coil_model), where L / R is 1e-2 of the PWM period.
constexpr double kMaxPwmEdges = 1e6;

double number_of(const std::string& flag, const std::string& text) {
  const auto value = parse_number(text);
  if (!value) fail(flag + ": '" + text + "' is not a number");
  return *value;
}

// Splits on ',' keeping empty pieces, so "15:10," has an (empty, reported) second stage.
std::vector<std::string_view> split_list(std::string_view text) {
  std::vector<std::string_view> parts;
  std::size_t begin = 0;
  for (;;) {
    const std::size_t comma = text.find(',', begin);
    parts.push_back(text.substr(begin, comma == std::string_view::npos ? text.npos : comma - begin));
    if (comma == std::string_view::npos) break;
    begin = comma + 1;
  }
  return parts;
}

// The number of whole ticks in a duration given in ms, or the reason it is not one.
std::uint32_t whole_ticks(const std::string& what, double ms, double tick_us) {
  if (!(ms > 0.0)) fail(what + ": must be > 0 ms (got " + fmt(ms) + ")");
  const double ticks = ms * 1e3 / tick_us;
  const double rounded = std::round(ticks);
  if (std::fabs(ticks - rounded) > 1e-6 * std::max(1.0, rounded))
    fail(what + ": " + fmt(ms) + " ms is not a whole number of " + fmt(tick_us) + " us ticks");
  if (rounded > 4294967295.0) fail(what + ": " + fmt(ms) + " ms is too long");
  return static_cast<std::uint32_t>(rounded);
}

// Every value ldm-sim takes from the flags, as given (text is parsed by the checks).
struct Flags {
  std::string plant_file, calibration_file;
  std::vector<std::pair<const PlantField*, std::string>> plant_values;  // one per field flag
  std::string duty_max_pct, tick_us = "100", pwm_hz = "20000", pwm_model = "averaged", pwm_align = "edge";
  std::string from_mm = "0", target_mm, profile = "optimal";
  std::string t1_ms = "20", t2_ms = "8", t3_ms = "2";  // the paper's timings
  std::string stages, moves, duration_ms, csv, true_scale, curve;
  std::string robust_omega_pct = "10", robust_zeta_pct = "0";
  bool json = false;
  bool current_sense = false;
  std::string adc_bits = "12", adc_span_a = "8.192", current_noise_ma = "0", adc_seed = "1";
  std::string out_dir = "paper-out";
  std::string robustness_out = "robustness-out", robustness_points = "41";
  bool robustness_no_bound = false;
  std::string identify_csv, identify_out, identify_tick_us, identify_signal = "position", identify_supply,
                                                            identify_mass, identify_dead_band;
  bool identify_json = false;
  std::map<std::string, CLI::Option*> given;  // flag name -> option, to ask count()
};

bool was_given(const Flags& f, const std::string& name) {
  const auto it = f.given.find(name);
  return it != f.given.end() && it->second->count() > 0;
}

struct Limits {
  double gain_m_per_duty;
  double duty_max;
  double stop_low_m, stop_high_m;
};

// A position the profile must hold at rest: strictly inside the duty limit, within the stroke.
void check_holdable(const std::string& what, double x_m, const Limits& lim) {
  const double hold = x_m / lim.gain_m_per_duty;
  if (std::fabs(hold) >= lim.duty_max) {
    char text[200];
    std::snprintf(text, sizeof text,
                  "%.6g mm needs a hold duty of %.4g %%, beyond the duty limit of %.4g %% "
                  "(see --duty-max)",
                  x_m * 1e3, hold * 100.0, lim.duty_max * 100.0);
    fail(what + ": " + text);
  }
  if (x_m < lim.stop_low_m || x_m > lim.stop_high_m)
    fail(what + ": " + fmt(x_m * 1e3) + " mm is outside the stroke " + fmt(lim.stop_low_m * 1e3) + ".." +
         fmt(lim.stop_high_m * 1e3) + " mm");
}

std::vector<StageSpec> parse_stages(const std::string& text, double tick_us, double duty_max) {
  const std::string flag = "--stages";
  if (trim(text).empty())
    fail(flag +
         ": empty (expected \"D1:T1,D2:T2,...,Dn\": duty in %, duration in ms; the last "
         "stage holds)");
  const auto parts = split_list(text);
  if (parts.size() > Profile::kCapacity)
    fail(flag + ": at most " + std::to_string(Profile::kCapacity) + " stages (got " +
         std::to_string(parts.size()) + ")");
  std::vector<StageSpec> stages;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const std::string where = flag + ": stage " + std::to_string(i + 1);
    const std::string_view item = trim(parts[i]);
    const bool last = i + 1 == parts.size();
    if (item.empty()) fail(where + " is empty in \"" + text + "\"");
    const std::size_t colon = item.find(':');
    const std::string_view duty_text = item.substr(0, colon);
    const auto duty_pct = parse_number(duty_text);
    if (!duty_pct) fail(where + ": duty '" + std::string(duty_text) + "' is not a number (percent)");
    if (std::fabs(*duty_pct) > duty_max * 100.0 + 1e-9)
      fail(where + ": duty " + fmt(*duty_pct) + " % is beyond the duty limit of " + fmt(duty_max * 100.0) +
           " % (see --duty-max)");
    if (*duty_pct != 0.0 && rounds_to_zero(*duty_pct))
      fail(where + ": duty " + rounds_to_zero_message(*duty_pct));
    StageSpec s;
    s.duty = *duty_pct / 100.0;
    if (colon == std::string_view::npos) {
      if (!last)
        fail(where + " '" + std::string(item) + "' needs a duration (DUTY:MS); only the last stage holds");
    } else {
      const std::string_view ms_text = item.substr(colon + 1);
      const auto ms = parse_number(ms_text);
      if (!ms) fail(where + ": duration '" + std::string(ms_text) + "' is not a number (ms)");
      if (last)
        fail(where + " '" + std::string(item) + "' is the hold stage: give it no duration (e.g. \"" +
             std::string(duty_text) + "\")");
      s.duration_s = whole_ticks(where, *ms, tick_us) * tick_us * 1e-6;
    }
    stages.push_back(s);
  }
  return stages;
}

std::vector<MoveCommand> parse_moves(const std::string& text, double tick_us, const Limits& lim) {
  const std::string flag = "--moves";
  if (trim(text).empty()) fail(flag + ": empty (expected \"T_MS:TARGET_MM,...\")");
  std::vector<MoveCommand> moves;
  const auto parts = split_list(text);
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const std::string where = flag + ": move " + std::to_string(i + 1);
    const std::string_view item = trim(parts[i]);
    if (item.empty()) fail(where + " is empty in \"" + text + "\"");
    const std::size_t colon = item.find(':');
    if (colon == std::string_view::npos) fail(where + " '" + std::string(item) + "' must be T_MS:TARGET_MM");
    const std::string_view t_text = item.substr(0, colon);
    const std::string_view x_text = item.substr(colon + 1);
    const auto t_ms = parse_number(t_text);
    const auto x_mm = parse_number(x_text);
    if (!t_ms) fail(where + ": time '" + std::string(t_text) + "' is not a number (ms)");
    if (!x_mm) fail(where + ": target '" + std::string(x_text) + "' is not a number (mm)");
    if (*t_ms < 0.0) fail(where + ": time must be >= 0 ms (got " + fmt(*t_ms) + ")");
    const std::uint32_t ticks = *t_ms == 0.0 ? 0 : whole_ticks(where + " time", *t_ms, tick_us);
    const double t_s = ticks * tick_us * 1e-6;
    if (!moves.empty() && !(t_s > moves.back().t_s))
      fail(where + ": time " + fmt(*t_ms) + " ms must be after the previous move's " +
           fmt(moves.back().t_s * 1e3) + " ms");
    check_holdable(where + " target", *x_mm * 1e-3, lim);
    moves.push_back(MoveCommand{t_s, *x_mm * 1e-3});
  }
  return moves;
}

ProfileKind kind_of(const std::string& name) {
  static const std::map<std::string, ProfileKind> kinds{
      {"single", ProfileKind::single},   {"dual", ProfileKind::dual},
      {"triple", ProfileKind::triple},   {"quadruple", ProfileKind::quadruple},
      {"optimal", ProfileKind::optimal},
  };
  const auto it = kinds.find(name);
  if (it != kinds.end()) return it->second;
  if (name == "robust") return ProfileKind::robust;
  if (shaping::kind_named(name)) return ProfileKind::shaped;
  fail(
      "--profile: must be single, dual, triple, quadruple, optimal, robust, zv, zvd, ei, mzv or 2hump_ei "
      "(got '" +
      name + "')");
}

// --true-scale "mass=1.1,damping=0.8,...": any subset of the four keys, each once, each factor in
// (0, 10] (beyond that the error is no longer a model error but another plant).
TrueScale parse_true_scale(const std::string& text) {
  const std::string flag = "--true-scale";
  if (trim(text).empty())
    fail(flag + ": empty (expected \"KEY=FACTOR,...\", keys mass, damping, stiffness, force-constant)");
  TrueScale scale;
  std::map<std::string, double*> keys{{"mass", &scale.mass},
                                      {"damping", &scale.damping},
                                      {"stiffness", &scale.stiffness},
                                      {"force-constant", &scale.force_constant}};
  std::map<std::string, bool> seen;
  for (const std::string_view part : split_list(text)) {
    const std::string_view item = trim(part);
    const std::size_t eq = item.find('=');
    if (item.empty() || eq == std::string_view::npos)
      fail(flag + ": '" + std::string(item) +
           "' must be KEY=FACTOR (keys mass, damping, stiffness, force-constant)");
    const std::string key{trim(item.substr(0, eq))};
    const std::string value_text{trim(item.substr(eq + 1))};
    const auto it = keys.find(key);
    if (it == keys.end())
      fail(flag + ": unknown key '" + key + "' (keys mass, damping, stiffness, force-constant)");
    if (seen[key]) fail(flag + ": " + key + " given twice");
    seen[key] = true;
    const auto value = parse_number(value_text);
    if (!value) fail(flag + ": " + key + ": '" + value_text + "' is not a number");
    if (!(*value > 0.0 && *value <= 10.0))
      fail(flag + ": " + key + ": factor must be in (0, 10] (got " + fmt(*value) + ")");
    *it->second = *value;
  }
  return scale;
}

// How many of t1, t2, t3 a kind uses.
int timings_used(ProfileKind kind) {
  switch (kind) {
    case ProfileKind::dual: return 1;
    case ProfileKind::triple: return 2;
    case ProfileKind::quadruple: return 3;
    default: return 0;
  }
}

SimOptions build(const Flags& f) {
  SimOptions s;
  RunConfig& c = s.run;

  c.plant = host::default_plant();
  // The [identified] table of the plant file the firmware's calibration comes from (--calibration,
  // else --plant), if any, and that file's name.
  std::optional<IdentifiedModel> identified;
  std::string identified_from;
  if (was_given(f, "--plant")) {
    if (auto bad = read_plant_file(f.plant_file, c.plant, &identified))
      fail("--plant " + f.plant_file + ": " + *bad);
    identified_from = f.plant_file;
  }
  for (const auto& [field, text] : f.plant_values) {
    if (!was_given(f, field->flag)) continue;
    const double value = number_of(field->flag, text);
    if (auto bad = check_plant_value(*field, value)) fail(std::string(field->flag) + ": " + *bad);
    c.plant.*(field->member) = value;
  }
  if (auto bad = c.plant.validate()) fail("plant: " + *bad);
  // The firmware's calibration from its own plant file (keys it does not give: the default
  // plant's); the plant flags above set the simulated plant only.
  if (was_given(f, "--calibration")) {
    const std::string where = "--calibration " + f.calibration_file + ": ";
    host::PlantParams calibration = host::default_plant();
    std::optional<IdentifiedModel> calibration_identified;
    if (auto bad = read_plant_file(f.calibration_file, calibration, &calibration_identified))
      fail(where + *bad);
    if (auto bad = calibration.validate()) fail(where + *bad);
    c.calibration = calibration;
    identified = calibration_identified;
    identified_from = f.calibration_file;
    s.calibration_from = f.calibration_file;
  }

  const double tick_us = number_of("--tick-us", f.tick_us);
  if (!(tick_us >= 20.0 && tick_us <= 1000.0) || tick_us != std::round(tick_us))
    fail("--tick-us: must be a whole number of microseconds in 20..1000 (got " + fmt(tick_us) + ")");
  c.tick_s = tick_us * 1e-6;
  ModelSpec spec;  // the firmware's model: of the calibration
  if (std::string bad = firmware_model_spec(c, spec); !bad.empty())
    fail((c.calibration ? "--calibration " + f.calibration_file : std::string{"plant"}) + ": " + bad +
         " (the firmware's model range)");

  const double duty_max_pct =
      was_given(f, "--duty-max") ? number_of("--duty-max", f.duty_max_pct) : host::default_duty_max() * 100.0;
  if (!(duty_max_pct > 0.0 && duty_max_pct <= 100.0))
    fail("--duty-max: must be in (0, 100] % (got " + fmt(duty_max_pct) + ")");
  // Every kind drives at this limit: one that rounds to 0 would play nothing (or be refused by
  // the planner), so all kinds refuse it here alike.
  if (rounds_to_zero(duty_max_pct)) fail("--duty-max: " + rounds_to_zero_message(duty_max_pct));
  c.duty_max = duty_max_pct / 100.0;
  if (was_given(f, "--curve")) {
    if (std::string bad = parse_curve(f.curve, "--curve", c.curve); !bad.empty()) fail(bad);
  }

  if (f.pwm_model == "averaged") {
    c.pwm_model = host::PwmModel::averaged;
  } else if (f.pwm_model == "switching") {
    c.pwm_model = host::PwmModel::switching;
  } else {
    fail("--pwm-model: must be averaged or switching (got '" + f.pwm_model + "')");
  }
  if (f.pwm_align == "centre" || f.pwm_align == "center") {
    c.pwm_alignment = host::PwmAlignment::centre;
  } else if (f.pwm_align != "edge") {
    fail("--pwm-align: must be edge or centre (got '" + f.pwm_align + "')");
  }
  if (was_given(f, "--pwm-align") && c.pwm_model != host::PwmModel::switching)
    fail("--pwm-align: applies to --pwm-model switching only (the averaged model has no pulses)");
  c.pwm_hz = number_of("--pwm-hz", f.pwm_hz);
  // The switching model integrates every PWM edge: this and the edge bound below keep a run
  // from taking hours.
  if (!(c.pwm_hz > 0.0 && c.pwm_hz <= 1e6))
    fail("--pwm-hz: must be in (0, 1e6] Hz (got " + fmt(c.pwm_hz) + ")");

  // The profile: a paper kind or optimal, or explicit stages.
  const bool stages_given = was_given(f, "--stages");
  // What the default run length is made of, in ticks, with the flag that asked for each part.
  struct Part {
    std::string flag;
    double ticks;
  };
  std::vector<Part> parts;
  if (stages_given) {
    if (was_given(f, "--profile"))
      fail("--stages: cannot be combined with --profile (the stages are the profile)");
    c.kind = ProfileKind::stages;
    s.profile_name = "stages";
    c.stages = parse_stages(f.stages, tick_us, c.duty_max);
    double stage_ticks = 0.0;
    for (const StageSpec& st : c.stages) stage_ticks += std::round(st.duration_s / c.tick_s);
    parts.push_back({"--stages", stage_ticks});
  } else {
    c.kind = kind_of(f.profile);
    s.profile_name = f.profile;
    if (c.kind == ProfileKind::shaped) {
      c.shaper = *shaping::kind_named(f.profile);
      if (was_given(f, "--moves"))
        fail("--profile " + f.profile + ": shapes one move from rest; cannot be combined with --moves");
      // The shaped move lasts the shaper's length beyond the optimal one.
      const double zeta = spec.zeta_ppm * 1e-6;
      if (!(zeta <= shaping::max_damping_ratio(c.shaper)))
        fail("--profile " + f.profile + ": the shaper is defined for damping ratios up to " +
             fmt(shaping::max_damping_ratio(c.shaper)) + " (Klipper's max_damping_ratio), the model's is " +
             fmt(zeta));
      const auto impulses = shaping::shaper(c.shaper, spec.omega_urad_s * 1e-6, zeta);
      parts.push_back({"--profile", std::round(impulses.back().t_s / c.tick_s)});
    }
  }
  if (c.kind == ProfileKind::robust) {
    if (was_given(f, "--moves"))
      fail("--profile robust: plans one move from rest; cannot be combined with --moves");
    c.robust_omega_pct = number_of("--robust-omega-pct", f.robust_omega_pct);
    c.robust_zeta_pct = number_of("--robust-zeta-pct", f.robust_zeta_pct);
    // Without the flags, a plant file from `ldm-sim identify --out` gives the set: its ~95 %
    // intervals (t quantile x standard error, plus the dead band's share when one was given),
    // relative to the identified values, in %.
    const bool from_identified =
        identified && (!was_given(f, "--robust-omega-pct") || !was_given(f, "--robust-zeta-pct"));
    if (from_identified) {
      const IdentifiedModel& m = *identified;
      if (!was_given(f, "--robust-omega-pct"))
        c.robust_omega_pct =
            100.0 * (m.t_quantile * m.omega_rad_s_stderr + m.omega_rad_s_systematic) / m.omega_rad_s;
      if (!was_given(f, "--robust-zeta-pct"))
        c.robust_zeta_pct = 100.0 * (m.t_quantile * m.zeta_stderr + m.zeta_systematic) / m.zeta;
      s.robust_from = identified_from;
    }
    const std::string from =
        from_identified ? " (from the [identified] table of " + identified_from + ")" : "";
    if (std::string bad = robust::check_uncertainty(c.robust_omega_pct, 0.0); !bad.empty())
      fail("--robust-omega-pct: " + bad + from);
    if (std::string bad = robust::check_uncertainty(0.0, c.robust_zeta_pct); !bad.empty())
      fail("--robust-zeta-pct: " + bad + from);
    // The robust move lasts about two periods of the slowest plant of the set at most.
    const double w_low = spec.omega_urad_s * 1e-6 * (1.0 - c.robust_omega_pct / 100.0);
    parts.push_back({"--profile", std::round(2.0 * 2.0 * std::numbers::pi / w_low / c.tick_s)});
  } else {
    for (const char* flag : {"--robust-omega-pct", "--robust-zeta-pct"})
      if (was_given(f, flag)) fail(std::string(flag) + ": only --profile robust uses it");
  }
  if (was_given(f, "--true-scale")) c.true_scale = parse_true_scale(f.true_scale);
  const int used = timings_used(c.kind);
  const std::string* timing_text[] = {&f.t1_ms, &f.t2_ms, &f.t3_ms};
  double* timing_s[] = {&c.t1_s, &c.t2_s, &c.t3_s};
  for (int i = 0; i < 3; ++i) {
    const std::string flag = "--t" + std::to_string(i + 1) + "-ms";
    if (i >= used) {
      if (was_given(f, flag)) {
        static const char* const users[] = {"dual, triple or quadruple", "triple or quadruple", "quadruple"};
        fail(flag + ": only --profile " + std::string(users[i]) + " uses it");
      }
      continue;
    }
    const auto idx = static_cast<std::size_t>(i);
    const std::uint32_t ticks = whole_ticks(flag, number_of(flag, *timing_text[idx]), tick_us);
    *timing_s[idx] = ticks * c.tick_s;
    parts.push_back({flag, static_cast<double>(ticks)});
  }

  // Holdable by the firmware's calibration, within the simulated plant's stroke.
  const Limits lim{calibration_of(c).gain_m_per_duty(), c.duty_max, c.plant.stop_low_m, c.plant.stop_high_m};
  c.from_m = number_of("--from-mm", f.from_mm) * 1e-3;
  check_holdable("--from-mm", c.from_m, lim);

  // The targets: a sequence, one target, or the rest position of the explicit stages' hold.
  if (was_given(f, "--moves")) {
    if (was_given(f, "--target-mm"))
      fail("--target-mm: cannot be combined with --moves (give each target in --moves)");
    if (stages_given) fail("--moves: cannot be combined with --stages");
    c.moves = parse_moves(f.moves, tick_us, lim);
  } else if (was_given(f, "--target-mm")) {
    const double target_m = number_of("--target-mm", f.target_mm) * 1e-3;
    if (stages_given) {
      // Only the metrics' reference: the stages decide where the coil goes.
      if (target_m < lim.stop_low_m || target_m > lim.stop_high_m)
        fail("--target-mm: " + fmt(target_m * 1e3) + " mm is outside the stroke");
    } else {
      check_holdable("--target-mm", target_m, lim);
    }
    c.moves = {MoveCommand{0.0, target_m}};
  } else if (stages_given) {
    c.moves = {MoveCommand{0.0, c.plant.gain_m_per_duty() * c.stages.back().duty}};  // where it rests
  } else {
    fail("no target: give --target-mm, --moves or --stages");
  }

  const double last_move_s = c.moves.back().t_s;
  const double last_move_ticks = std::round(last_move_s / c.tick_s);
  const std::string tick_limit = "the limit of " + fmt(kMaxTicks) + " ticks (" +
                                 fmt(kMaxTicks * tick_us * 1e-3) + " ms at " + fmt(tick_us) + " us)";
  if (was_given(f, "--duration-ms")) {
    const double ms = number_of("--duration-ms", f.duration_ms);
    if (!(ms > 0.0)) fail("--duration-ms: must be > 0 ms (got " + fmt(ms) + ")");
    // Counted as the run counts them (a partial last tick is run whole), from the exact ms
    // and us: a quotient of seconds would put 200000 ms at 2000000.0000000002 ticks.
    const double ticks = std::ceil(ms * 1e3 / tick_us - 1e-9);
    if (ticks > kMaxTicks)
      fail("--duration-ms: " + fmt(ms) + " ms is " + fmt(ticks) + " ticks, beyond " + tick_limit);
    c.duration_s = ms * 1e-3;
    if (!(ticks >= last_move_ticks + 1.0))
      fail("--duration-ms: " + fmt(ms) + " ms ends before the last move command at " +
           fmt(last_move_s * 1e3) + " ms has run a tick");
  } else {
    // The default length: the last command, the stages it plays, and a margin to settle.
    double transient_ticks = 0.0;
    for (const Part& part : parts) transient_ticks += part.ticks;
    c.duration_s = last_move_s + transient_ticks * c.tick_s + kSettleMarginS;
    const double ticks = last_move_ticks + transient_ticks + std::ceil(kSettleMarginS * 1e6 / tick_us - 1e-9);
    if (ticks > kMaxTicks) {
      // Named after what made it long: --duration-ms was not given.
      if (was_given(f, "--moves")) parts.insert(parts.begin(), Part{"--moves", last_move_ticks});
      const auto longest = std::max_element(parts.begin(), parts.end(),
                                            [](const Part& a, const Part& b) { return a.ticks < b.ticks; });
      std::string sum;
      for (const Part& part : parts) {
        if (part.ticks == 0.0) continue;
        sum += (part.flag == "--moves" ? "the last move at " : part.flag + " ") +
               fmt(part.ticks * tick_us * 1e-3) + " ms + ";
      }
      fail(longest->flag + ": the run would last " + fmt(c.duration_s * 1e3) + " ms (" + sum +
           fmt(kSettleMarginS * 1e3) + " ms to settle, the default length without --duration-ms), beyond " +
           tick_limit);
    }
  }

  // Switching PWM: every edge is integrated.
  if (needs_full_model(c) && c.pwm_model == host::PwmModel::switching) {
    const double edges = 2.0 * c.pwm_hz * c.duration_s;
    if (edges > kMaxPwmEdges)
      fail("--pwm-model switching: " + fmt(edges) + " PWM edges to integrate (2 per period at " +
           fmt(c.pwm_hz) + " Hz for " + fmt(c.duration_s * 1e3) + " ms), beyond the bound of " +
           fmt(kMaxPwmEdges) +
           " edges: lower --pwm-hz or the run's length (--duration-ms), or use --pwm-model averaged");
  }

  // The current sense in the loop: --current-sense, its options only with it.
  if (f.current_sense) {
    hal::FakeCurrentSenseOptions sense;
    const double bits = number_of("--adc-bits", f.adc_bits);
    if (!(bits >= 8.0 && bits <= 16.0) || bits != std::round(bits))
      fail("--adc-bits: must be a whole number of bits in 8..16 (got " + fmt(bits) + ")");
    sense.scale.bits = static_cast<std::uint8_t>(bits);
    sense.scale.zero_code = static_cast<std::uint16_t>(1u << (sense.scale.bits - 1));  // bipolar: mid-scale
    const double span_a = number_of("--adc-span-a", f.adc_span_a);
    if (!(span_a > 0.0 && span_a <= 1000.0))
      fail("--adc-span-a: must be in (0, 1000] A (got " + fmt(span_a) + ")");
    const double span_ma = std::round(span_a * 1e3);
    if (span_ma < 1.0 || std::fabs(span_a * 1e3 - span_ma) > 1e-6 * span_ma)
      fail("--adc-span-a: " + fmt(span_a) + " A is not a whole number of mA (the scale's unit)");
    sense.scale.span_ma = static_cast<std::int32_t>(span_ma);
    const double noise_ma = number_of("--current-noise-ma", f.current_noise_ma);
    if (!(noise_ma >= 0.0 && noise_ma <= 1e6))
      fail("--current-noise-ma: must be in 0..1e6 mA RMS (got " + fmt(noise_ma) + ")");
    sense.noise_rms_a = noise_ma * 1e-3;
    const std::string_view seed_text = trim(f.adc_seed);
    std::uint64_t seed = 0;
    const auto [end, ec] = std::from_chars(seed_text.data(), seed_text.data() + seed_text.size(), seed);
    if (seed_text.empty() || ec != std::errc{} || end != seed_text.data() + seed_text.size())
      fail("--adc-seed: must be a whole number in 0..18446744073709551615 (got '" + f.adc_seed + "')");
    sense.seed = seed;
    c.current_sense = sense;
  } else {
    for (const char* flag : {"--adc-bits", "--adc-span-a", "--current-noise-ma", "--adc-seed"})
      if (was_given(f, flag)) fail(std::string(flag) + ": only --current-sense uses it");
  }

  if (was_given(f, "--csv") && f.csv.empty()) fail("--csv: empty file name");
  s.csv_path = f.csv;
  s.json = f.json;
  return s;
}

// One line: CLI11's messages are single sentences, but make sure.
std::string one_line(std::string text) {
  for (char& ch : text) {
    if (ch == '\n' || ch == '\r') ch = ' ';
  }
  while (!text.empty() && text.back() == ' ') text.pop_back();
  return text;
}

constexpr const char* kFooter = R"(
Profiles: the paper's kinds drive at the duty limit toward the target for t1, reverse at minus the
limit for t2, drive again for t3, then hold at target/gain; optimal is the time-optimal move.
--stages "D1:T1,D2:T2,...,Dn": signed duty in %, duration in ms (whole ticks); the last stage holds
  (write --stages=-30:5,15 when the first duty is negative). Metrics then use --target-mm if given,
  else the rest position of Dn.
--moves "T_MS:TARGET_MM,...": targets commanded at increasing times (a retarget may land mid-move).
--profile zv|zvd|ei|mzv|2hump_ei: input shapers as a user would pick them (Klipper's definitions,
  klippy/extras/shaper_defs.py) tuned to the firmware's model (f = w / 2 pi, its zeta; EI and 2HUMP_EI
  for 5 % vibration): the optimal move from rest, as the firmware plans it, convolved with the
  shaper's impulses, their times rounded to whole ticks (which detunes it by up to half a tick per
  impulse), played as explicit stages (at most 24). The amplitudes are positive and sum to 1, so the
  shaped duty stays within the duty limit and ends on the same hold. One move from rest at t = 0.
--profile robust [--robust-omega-pct P] [--robust-zeta-pct Z]: the fastest profile of at most 18
  stages (the firmware's capacity) within the duty limit that settles every plant with omega within
  +-P % and zeta within +-Z % of the model's inside +-2 % for ever, overshooting by at most 1 %
  (host/robust: a minimax LP over 9 x 3 sampled plants with GLPK, a few seconds; see the README).
  One move from rest at t = 0. No such profile: exit 2 with the reason.
--true-scale "mass=1.1,damping=0.8,stiffness=0.97,force-constant=1.02": model error. The simulated
  plant's parameters are scaled (any subset of the keys, factors in (0, 10]); the firmware keeps the
  calibration of the plant as given (default, --plant and the flags), so it plans for the wrong
  plant. The coil starts at rest where the start's hold duty holds the scaled plant.
--plant FILE: TOML with a [plant] table of mass_kg, damping_ns_per_m, stiffness_n_per_m,
  force_constant_n_per_a, resistance_ohm, supply_v, inductance_h, back_emf_v_s_per_m, friction_n,
  stop_low_m, stop_high_m; missing keys keep the default plant's value; flags override the file.
--calibration FILE: the firmware's calibration from a plant file of the same format (missing keys:
  the default plant's), such as `ldm-sim identify --out` writes: the firmware's model (omega, zeta
  with the back-EMF damping, gain), the hold duties and the planners come from it, while the
  simulated plant is --plant with the flags (and --true-scale). Its [identified] table, if any,
  gives --profile robust its set (--plant's is then not used). The report names the file.
--current-sense [--adc-bits N] [--adc-span-a A] [--current-noise-ma MA] [--adc-seed S]: the HAL's
  fake current sense in the loop: once per tick, at the tick boundary t_k where the duty of tick k
  starts (under centre-aligned PWM the middle of its on-pulse), it converts the plant's coil
  current, with the noise, to a code of N bits spanning A amps around mid-scale (rounded, clipped at
  the codes' ends); --csv then writes it back in amps as a last column, sensed_current_a (the row at
  t_k: the conversion at t_k).
The ideal model runs when inductance, back-EMF and friction are 0 and PWM is averaged, otherwise
the full model: the default plant has all three (add --inductance 0 --back-emf 0 --friction 0 for
the paper's ideal model). A coil whose L/R is at most 1e-2 of the tick (and of the PWM period under
switching PWM) and 1e-3 of the mechanical time constant is quasi-static: its current follows the
voltage at once, which moves the coil by at most L/R x its top speed (the summary says so).
Duties are played in steps of 100/65536 %: a duty limit or stage duty that rounds to 0 is refused.
Default run length: 250 ms after the last command plus the stages' length; at most 2e6 ticks, and
under switching PWM at most 1e6 PWM edges (2 per period: 25 s at 20 kHz).
Exit status: 0 ok, 1 runtime failure (cannot write the CSV or stdout, a numerical breakdown of the
plant model, out of memory), 2 bad input.
Examples:
  ldm-sim --target-mm 10 --json
  ldm-sim --profile quadruple --t1-ms 20 --t2-ms 8 --t3-ms 2 --target-mm 10 --csv quad.csv
  ldm-sim --stages 55:20,15 --inductance 0 --back-emf 0 --friction 0
  ldm-sim --moves 0:10,15:4
  ldm-sim --profile zvd --target-mm 5 --true-scale mass=1.1
  ldm-sim --profile robust --robust-omega-pct 10 --target-mm 5 --true-scale mass=0.83
  ldm-sim paper --out paper-out
  ldm-sim robustness --out robustness-out
  ldm-sim --target-mm 5 --csv rec.csv && ldm-sim identify rec.csv --out plant.toml
  ldm-sim --calibration plant.toml --target-mm 10
  ldm-sim --target-mm 5 --current-sense --current-noise-ma 5 --csv rec.csv)";

constexpr const char* kIdentifyFooter = R"(
Identifies the drive's model from a recorded position response (a commissioning run with a position
sensor, or ldm-sim's own --csv): natural frequency omega, damping ratio zeta and gain (rest position
per unit duty), with standard errors and ~95 % intervals.
CSV: ldm-sim's format, a header naming the columns (t_s,x_m,v_mps,duty,current_a as ldm-sim --csv
writes it): t_s (s), x_m (m) and duty (signed, -1..1) are found by name, other columns are ignored.
The times must increase uniformly (to 1e-9 of the time scale), at least 50 samples, every value a
finite number. The duty of a line is the one applied during the interval ending at its t_s (as
ldm-sim writes it): the first line's held the coil before the recording, which must start at rest;
the duty must change (any sequence: a move, steps, stages).
Model: x'' + 2 zeta w x' + w^2 x = w^2 g u with u the duty held over each interval (zero-order hold),
at rest before the first sample at the position the first duty holds, read by the sensor as
x + offset (the sensor's zero is arbitrary: the offset is fitted too). Back-EMF damping (Kf Ke / R)
shows in zeta, as the firmware's calibration counts it.
Method: output-error least squares on the exact discrete model (the matrix exponential of each
interval), Levenberg-Marquardt over omega, zeta, gain and offset, started from linear ARX fits
x[k+1] = a1 x[k] + a2 x[k-1] + b1 u[k] + b2 u[k-1] + c (on every 1st, 2nd, 4th, ... sample; their
discrete poles give omega and zeta) and a coarse grid over 5..500 rad/s; the lowest residual wins.
Then a coil lag: the force follows the duty through tau i' = u - i (a coil's L / R; the back-EMF
through the inductance has the same four coefficients, so it is part of the lag and zeta), fitted
as a fifth parameter from the four-parameter fit, 0 <= tau <= 1 / w, and kept only when an F-test
at 5 % rejects tau = 0 (else tau = 0). Standard errors from the Jacobian: cov = s^2 (J^T J)^-1,
s^2 = RSS / (n - p), p = 4 or 5; intervals value +- t(0.975, n - p) x stderr. They assume white
residuals: the residuals' lag-1 autocorrelation is
printed, with a note when it is far from 0 (the model misses part of the response, or the sensor's
noise is coloured: the intervals are then too narrow).
Friction: stiction stops the coil anywhere within a dead band +-B of the rest the model gives
(B = friction / stiffness), which biases the gain (a 5 mm move: about -0.5 % on the default plant)
and which the noise's intervals do not cover. --dead-band-mm B (measure it as half the difference
between the rests of one duty approached from below and from above) widens each interval by the
worst shift offsets of +-B, one per stretch of constant duty, give the estimate to first order
(the *_systematic figures).
--out plant.toml: a plant file for ldm-sim --plant (and ldm-node, ldmd): the ideal plant with the
identified dynamics on the default plant's mass (0.01 kg), resistance (3.6 ohm) and supply (12 V),
which the ideal model's response does not depend on (stiffness m w^2, damping 2 zeta sqrt(k m),
force constant g k R / V; inductance, back-EMF and friction 0; the default plant's end stops,
widened to the positions recorded), and an [identified] table with the estimates (tau too), their
standard errors and correlations, and the CSV's name. ldm-sim --plant plant.toml --profile robust
takes its uncertainty set from that table (the ~95 % intervals) unless --robust-omega-pct or
--robust-zeta-pct gives it.
--tick-us: the firmware tick the calibration (omega, zeta, gain in the firmware's units) is checked
and reported at; default the recording's sample interval when it is a whole 20..1000 us, else 100.
Exit status: 0; 2 for bad input (one line naming the problem: unreadable file, missing column,
non-finite value, time not increasing or not uniform, too few samples, constant duty; nothing is
written); 1 when the fit does not converge or its omega, zeta or gain is outside the firmware's range
(omega 5..500 rad/s, zeta 0..1.5), or the plant file cannot be written.
--signal current --supply V: sensorless, from the coil current alone (t_s, duty and current_a, or
sensed_current_a when the CSV has it: the ADC's reading ldm-sim --current-sense writes), as the
drive's current-sense ADC samples it once per tick at the middle of the PWM on-pulse. The moving
coil's back-EMF shows in the current; the fit (output-error least squares on the exact discrete
model of L i' = u V - R i - Ke x' and the mass-spring, 6 parameters: omega, zeta_m, beta = Ke Kf / m,
R, L, the sensor's offset) gives omega, zeta (the drive's, with the back-EMF damping, as the
firmware is calibrated), zeta_m, R and L with ~95 % intervals. The gain is not observable from the
current: --mass-kg M gives it (Kf = Ke in SI units: Kf = sqrt(beta m)) and --out then writes the
full coil as a plant file (--out needs --mass-kg). Excitation: a doublet (+D for T, -D for T, then
0; e.g. 30 % for 50 ms each, recorded for 600 ms) swings the coil through its rest both ways. Exit 1
with the reason when the back-EMF is too small to identify anything: omega's interval wider than
-+2 %, zeta's wider than -+0.05, or the back-EMF term not distinguishable from 0.
Examples:
  ldm-sim --target-mm 5 --csv rec.csv
  ldm-sim identify rec.csv
  ldm-sim identify rec.csv --json --out plant.toml
  ldm-sim --plant plant.toml --target-mm 5
  ldm-sim --stages "30:50,-30:50,0" --duration-ms 600 --pwm-model switching --current-sense \
      --current-noise-ma 5 --csv cur.csv
  ldm-sim identify cur.csv --signal current --supply 12 --mass-kg 0.01 --out coil.toml)";

}  // namespace

ParseResult parse(int argc, const char* const* argv) {
  Flags f;
  CLI::App app{
      "Sensorless linear DC motor positioning simulator: the firmware's staged PWM duty "
      "profiles driving the host plant model.",
      "ldm-sim"};
  app.set_version_flag("--version", LDM_VERSION);
  app.footer(kFooter);
  auto add = [&](const std::string& name, std::string& into, const std::string& type, const std::string& help,
                 const char* group) {
    CLI::Option* o = app.add_option(name, into, help)->type_name(type)->group(group);
    f.given[name] = o;
    return o;
  };

  const char* plant_group = "Plant (default: the plant fitted to the paper)";
  add("--plant", f.plant_file, "FILE", "TOML plant file ([plant] table); flags override it", plant_group);
  add("--calibration", f.calibration_file, "FILE",
      "the firmware's calibration from its own plant file (as --plant's, e.g. `ldm-sim identify --out`); "
      "the simulated plant stays --plant and the flags (default: the firmware is calibrated to that plant)",
      plant_group);
  f.plant_values.reserve(plant_fields().size());
  for (const PlantField& field : plant_fields()) {
    if (std::string_view(field.flag).empty()) continue;
    f.plant_values.emplace_back(&field, std::string{});
    add(field.flag, f.plant_values.back().second, field.value_name, field.help, plant_group);
  }
  char duty_help[96];
  std::snprintf(duty_help, sizeof duty_help,
                "duty limit in %% (default %.4g, the paper's fitted first-stage duty)",
                host::default_duty_max() * 100.0);
  add("--duty-max", f.duty_max_pct, "PCT", duty_help, plant_group);
  add("--tick-us", f.tick_us, "US", "scheduler tick, whole us in 20..1000 (default 100)", plant_group);
  add("--pwm-hz", f.pwm_hz, "HZ", "PWM frequency for --pwm-model switching (default 20000)", plant_group);
  add("--pwm-model", f.pwm_model, "averaged|switching", "PWM model (default averaged)", plant_group);
  add("--pwm-align", f.pwm_align, "edge|centre",
      "--pwm-model switching: each period's ON time at its start (edge, default) or split around its ends "
      "(centre: every tick boundary is the middle of a pulse, where --current-sense samples)",
      plant_group);

  add("--curve", f.curve, "\"D1:MM1,...\"",
      "the firmware's static curve (calibration, like the model): 2..16 points of duty % and the rest in mm "
      "it "
      "holds, both increasing; the hold duties and the gain come from it (default: the model's linear gain)",
      plant_group);
  add("--true-scale", f.true_scale, "\"KEY=F,...\"",
      "model error: scale the simulated plant's mass, damping, stiffness, force-constant by F in (0, 10]; "
      "the firmware keeps the unscaled calibration",
      plant_group);

  const char* move_group = "Move";
  add("--from-mm", f.from_mm, "MM", "start at rest here (default 0)", move_group);
  add("--target-mm", f.target_mm, "MM", "target position", move_group);
  add("--profile", f.profile, "single|dual|triple|quadruple|optimal|robust|zv|zvd|ei|mzv|2hump_ei",
      "profile kind (default optimal); robust: settles across an uncertainty set (see below); zv..2hump_ei: "
      "the optimal move input-shaped",
      move_group);
  add("--robust-omega-pct", f.robust_omega_pct, "P",
      "--profile robust: the model's omega may be off by up to +-P % (0..50; default: the ~95 % interval of "
      "the --plant file's [identified] table, else 10)",
      move_group);
  add("--robust-zeta-pct", f.robust_zeta_pct, "Z",
      "--profile robust: the model's zeta may be off by up to +-Z % (0..50; default: as for omega, else 0)",
      move_group);
  add("--t1-ms", f.t1_ms, "MS", "first stage of dual/triple/quadruple (default 20, the paper's)", move_group);
  add("--t2-ms", f.t2_ms, "MS", "reversal stage of triple/quadruple (default 8)", move_group);
  add("--t3-ms", f.t3_ms, "MS", "second drive stage of quadruple (default 2)", move_group);
  add("--stages", f.stages, "\"D1:T1,...,Dn\"", "explicit stages: duty %:ms, the last holds", move_group);
  add("--moves", f.moves, "\"T_MS:MM,...\"", "a sequence of targets commanded at the given times",
      move_group);

  const char* out_group = "Output";
  add("--duration-ms", f.duration_ms, "MS", "length of the run (default: see below)", out_group);
  add("--csv", f.csv, "FILE",
      "write every sample: t_s,x_m,v_mps,duty,current_a (and sensed_current_a with --current-sense)",
      out_group);
  f.given["--json"] =
      app.add_flag("--json", f.json, "print one JSON object with the metrics and stages")->group(out_group);
  f.given["--current-sense"] =
      app.add_flag(
             "--current-sense", f.current_sense,
             "sample the coil current through the fake ADC once per tick, at the tick boundary (see below)")
          ->group(out_group);
  add("--adc-bits", f.adc_bits, "N", "--current-sense: the ADC's resolution, 8..16 bits (default 12)",
      out_group);
  add("--adc-span-a", f.adc_span_a, "A",
      "--current-sense: the current the codes span, bipolar around mid-scale, whole mA (default 8.192)",
      out_group);
  add("--current-noise-ma", f.current_noise_ma, "MA",
      "--current-sense: the sensor's white noise before the rounding, mA RMS (default 0)", out_group);
  add("--adc-seed", f.adc_seed, "S", "--current-sense: the seed of that noise (default 1)", out_group);

  CLI::App* paper = app.add_subcommand(
      "paper",
      "Reproduce the paper: Table 1 side by side, the fit, the optimal profile, Figures 8-11 as PNG");
  paper
      ->add_option(
          "--out", f.out_dir,
          "output directory for CSVs and PNGs (default paper-out; created if missing, not its parents)")
      ->type_name("DIR");
  paper->footer(
      "\nRuns the default plant with the default duty limit: Table 1 (paper vs ours, ideal model), the fit\n"
      "and its residuals, the optimal profile (ideal and full model), then CSVs, figures.json and the PNGs\n"
      "fig08_single, fig09_dual, fig10_triple, fig11_quadruple and fig_optimal_vs_paper in DIR.\n"
      "The PNGs are drawn by plot_paper.py with /usr/bin/python3 (or $LDM_PYTHON) and matplotlib:\n"
      "install python3-matplotlib (scripts/setup-debian.sh does). Exit status 1 if anything fails.");

  CLI::App* robustness = app.add_subcommand(
      "robustness",
      "Settling and overshoot of each profile when the true omega is off the calibration by up to +-20 %");
  robustness
      ->add_option("--out", f.robustness_out,
                   "output directory (default robustness-out; created if missing, not its parents)")
      ->type_name("DIR");
  robustness
      ->add_option("--points", f.robustness_points,
                   "sweep points over -20..+20 % omega error, odd in 3..401 (default 41: every 1 %)")
      ->type_name("N");
  robustness->add_flag("--no-bound", f.robustness_no_bound,
                       "leave out the minimax bound (its linear programs take about a minute)");
  robustness->footer(R"(
Two plants, each calibrated once (the firmware's model) and then simulated with the true omega
(1 + e) x the calibrated one for e in -20..+20 %, through the mass alone (mass x 1 / (1 + e)^2:
the gain and the rest position are unchanged):
  default: the default plant (full model, averaged PWM), a 10 mm move, runs of 500 ms;
  light:   w 100 rad/s, zeta 0.05, 10 mm per full duty (ideal model), a 5 mm move, runs of 1000 ms;
both at the default duty limit. Profiles: optimal, zv, zvd, ei, mzv (input-shaped optimal moves, see
ldm-sim --help; EI is n/a beyond its zeta 0.4, as on the default plant) and the paper's quadruple
(t1 20, t2 8, t3 2 ms: n/a on the light plant, whose dynamics those timings were not made for).
Prints one table per plant: the settling time at the nominal plant, and over +-5, +-10 and +-20 %
the worst settling time (">= DURATION" when a run never settles) and the worst overshoot.
Writes DIR/robustness.md (the tables), DIR/robustness.json (every run's figures),
DIR/settling_<plant>.csv and DIR/robustness_<plant>.png (settling time against the omega error,
drawn by plot_robustness.py with /usr/bin/python3 (or $LDM_PYTHON) and matplotlib: install
python3-matplotlib). Progress on stderr. Exit status 0; 1 if anything fails (the CSVs are written
before the figures); 2 for bad input.)");
  CLI::App* identify = app.add_subcommand(
      "identify",
      "Identify omega, zeta and the gain, with their uncertainty, from a recorded position response or, "
      "sensorless, the coil current");
  identify->add_option("FILE", f.identify_csv, "the recording: ldm-sim's CSV (t_s, x_m, duty; see below)")
      ->type_name("FILE.csv")
      ->required();
  identify->add_flag("--json", f.identify_json, "print one JSON object with the estimates");
  identify
      ->add_option("--out", f.identify_out,
                   "write a plant file of the identified model (with an [identified] table) for --plant")
      ->type_name("plant.toml");
  identify
      ->add_option("--tick-us", f.identify_tick_us,
                   "firmware tick for the calibration, whole us in 20..1000 (default: the sample interval)")
      ->type_name("US");
  identify
      ->add_option(
          "--signal", f.identify_signal,
          "what the recording is identified from: position (x_m, default) or current (the coil current, "
          "sensorless: sensed_current_a if the CSV has it, else current_a; needs --supply)")
      ->type_name("position|current");
  identify->add_option("--supply", f.identify_supply, "--signal current: the bridge's supply in V (> 0)")
      ->type_name("V");
  identify
      ->add_option(
          "--mass-kg", f.identify_mass,
          "--signal current: the moving mass in kg (> 0); gives the gain (Kf = Ke), which the current "
          "alone does not; needed for --out")
      ->type_name("KG");
  identify
      ->add_option("--dead-band-mm", f.identify_dead_band,
                   "--signal position: the friction's dead band in mm (>= 0; half the reversal of a "
                   "bidirectional approach): the intervals include the worst shift it can give (default 0)")
      ->type_name("MM");
  identify->footer(kIdentifyFooter);
  app.require_subcommand(0, 1);

  ParseResult r;
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    r.text = app.help();
    return r;
  } catch (const CLI::CallForAllHelp&) {
    r.text = app.help("", CLI::AppFormatMode::All);
    return r;
  } catch (const CLI::CallForVersion& e) {
    r.text = std::string(e.what()) + "\n";
    return r;
  } catch (const CLI::ParseError& e) {
    r.exit_status = 2;
    r.text = one_line("ldm-sim: " + std::string(e.what()));
    return r;
  }

  try {
    if (paper->parsed()) {
      // The paper is reproduced on the default plant with the default limit, nothing else.
      for (const auto& [name, option] : f.given) {
        if (option->count() > 0)
          fail("paper: " + name + " does not apply (paper mode runs the default plant)");
      }
      r.mode = Mode::paper;
      if (f.out_dir.empty()) fail("paper: --out: empty directory name");
      r.paper.out_dir = f.out_dir;
      return r;
    }
    if (robustness->parsed()) {
      // The two plants are fixed: flags of a single run do not apply.
      for (const auto& [name, option] : f.given) {
        if (option->count() > 0)
          fail("robustness: " + name + " does not apply (the sweep runs its two fixed plants)");
      }
      r.mode = Mode::robustness;
      if (f.robustness_out.empty()) fail("robustness: --out: empty directory name");
      r.robustness.out_dir = f.robustness_out;
      const double points = number_of("robustness: --points", f.robustness_points);
      if (!(points >= 3 && points <= 401) || points != std::round(points) || std::fmod(points, 2.0) == 0.0)
        fail("robustness: --points: must be an odd whole number in 3..401 (got " + f.robustness_points + ")");
      r.robustness.points = static_cast<int>(points);
      r.robustness.bound = !f.robustness_no_bound;
      return r;
    }
    if (identify->parsed()) {
      // The recording decides the plant: flags of a single run do not apply.
      for (const auto& [name, option] : f.given) {
        if (option->count() > 0)
          fail("identify: " + name + " does not apply (identify's options go after 'identify')");
      }
      r.mode = Mode::identify;
      if (f.identify_csv.empty()) fail("identify: empty file name");
      r.identify.csv_path = f.identify_csv;
      r.identify.json = f.identify_json;
      if (identify->count("--out") > 0 && f.identify_out.empty()) fail("identify: --out: empty file name");
      r.identify.out_path = f.identify_out;
      if (identify->count("--tick-us") > 0) {
        const double tick_us = number_of("identify: --tick-us", f.identify_tick_us);
        if (!(tick_us >= 20.0 && tick_us <= 1000.0) || tick_us != std::round(tick_us))
          fail("identify: --tick-us: must be a whole number of microseconds in 20..1000 (got " +
               fmt(tick_us) + ")");
        r.identify.tick_s = tick_us * 1e-6;
      }
      if (f.identify_signal == "current") {
        r.identify.signal = IdentifyOptions::Signal::current;
      } else if (f.identify_signal != "position") {
        fail("identify: --signal: must be position or current (got '" + f.identify_signal + "')");
      }
      const bool current = r.identify.signal == IdentifyOptions::Signal::current;
      if (identify->count("--supply") > 0) {
        if (!current) fail("identify: --supply applies to --signal current only");
        r.identify.supply_v = number_of("identify: --supply", f.identify_supply);
        if (!(r.identify.supply_v > 0.0))
          fail("identify: --supply: must be > 0 V (got " + fmt(r.identify.supply_v) + ")");
      } else if (current) {
        fail(
            "identify: --signal current needs --supply V (the bridge's supply: the current's scale is V / "
            "R)");
      }
      if (identify->count("--mass-kg") > 0) {
        if (!current) fail("identify: --mass-kg applies to --signal current only");
        r.identify.mass_kg = number_of("identify: --mass-kg", f.identify_mass);
        if (!(r.identify.mass_kg > 0.0))
          fail("identify: --mass-kg: must be > 0 kg (got " + fmt(r.identify.mass_kg) + ")");
      }
      if (identify->count("--dead-band-mm") > 0) {
        if (current) fail("identify: --dead-band-mm applies to --signal position only");
        const double mm = number_of("identify: --dead-band-mm", f.identify_dead_band);
        if (!(mm >= 0.0 && mm <= 1000.0))
          fail("identify: --dead-band-mm: must be in 0..1000 mm (got " + fmt(mm) + ")");
        r.identify.dead_band_m = mm * 1e-3;
      }
      if (current && !r.identify.out_path.empty() && r.identify.mass_kg == 0.0)
        fail(
            "identify: --signal current --out needs --mass-kg: the gain (position per duty) is not "
            "observable "
            "from the current alone");
      return r;
    }
    r.sim = build(f);
    r.mode = Mode::simulate;
  } catch (const Invalid& bad) {
    r.mode = Mode::exit;
    r.exit_status = 2;
    r.text = one_line("ldm-sim: " + bad.message);
  }
  return r;
}

}  // namespace ldm::sim::cli
