// `ldm-sim robustness`: every figure comes from run(), the same closed loop as a single ldm-sim
// run (the configurations match the flags of one exactly, so a table entry can be checked with
// `ldm-sim ... --true-scale mass=F --duration-ms D --json`); the PNGs are drawn by
// plot_robustness.py (matplotlib) from the CSVs written here.
#include "robustness.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "ldm/host/metrics.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/robust/minimax.hpp"
#include "ldm/shaping/shapers.hpp"
#include "ldm/sim/runner.hpp"
#include "out_files.hpp"
#include "output.hpp"

namespace ldm::sim::cli {
namespace {

constexpr double kSweepPct = 20.0;  // the omega error swept: -20..+20 %
// The ranges the table reports the worst case over: +-5, +-10, +-20 %.
constexpr std::array<double, 3> kRangesPct{5.0, 10.0, 20.0};
constexpr std::size_t kRanges = kRangesPct.size();

std::string format(const char* pattern, double value) {
  char text[64];
  std::snprintf(text, sizeof text, pattern, value);
  return text;
}

// A plant of the sweep: what the firmware is calibrated to, the move, and the run's length
// (long enough that slow ringing shows as a late settling, bounded work).
struct PlantCase {
  std::string name;  // file stem
  std::string title;
  host::PlantParams plant;
  double target_m = 0.0;
  double duration_s = 0.0;
  double duration_ms = 0.0;
};

// Written as the flags of a single run give them (mm * 1e-3, ms * 1e-3, us * 1e-6, pct / 100),
// so the doubles are the very ones `ldm-sim` computes from the same flags.
std::vector<PlantCase> plants() {
  PlantCase def{"default", "default plant", host::default_plant(), 10.0 * 1e-3, 500.0 * 1e-3, 500.0};
  // w 100 rad/s, zeta 0.05, 10 mm per full duty, the ideal model (host::light_plant(): the same
  // doubles as the flags of tests/sim/test_shaping.cpp's kLight give).
  const host::PlantParams light = host::light_plant();
  PlantCase lt{"light", "lightly damped plant", light, 5.0 * 1e-3, 1000.0 * 1e-3, 1000.0};
  return {def, lt};
}

// ---- The rows --------------------------------------------------------------------------------
// A profile of the table: robust_P is host/robust's planner for omega within +-P % (zeta as
// calibrated), as `ldm-sim --profile robust --robust-omega-pct P` plays it.
struct ProfileCase {
  std::string name;
  ProfileKind kind = ProfileKind::optimal;
  shaping::Kind shaper = shaping::Kind::zvd;
  bool paper_timings = false;  // quadruple: t1 20, t2 8, t3 2 ms
  double robust_pct = 0.0;     // robust: the omega uncertainty designed for
};

std::vector<ProfileCase> profiles() {
  return {{"optimal", ProfileKind::optimal},
          {"robust_5", ProfileKind::robust, shaping::Kind::zvd, false, 5.0},
          {"robust_10", ProfileKind::robust, shaping::Kind::zvd, false, 10.0},
          {"robust_20", ProfileKind::robust, shaping::Kind::zvd, false, 20.0},
          {"zv", ProfileKind::shaped, shaping::Kind::zv},
          {"zvd", ProfileKind::shaped, shaping::Kind::zvd},
          {"ei", ProfileKind::shaped, shaping::Kind::ei},
          {"mzv", ProfileKind::shaped, shaping::Kind::mzv},
          {"quadruple", ProfileKind::quadruple, shaping::Kind::zvd, true}};
}

// Why a profile has no row of figures on a plant, or empty when it has.
std::string not_available(const PlantCase& p, const ProfileCase& c, const ModelSpec& spec) {
  if (c.kind == ProfileKind::shaped) {
    // The shaper is tuned to the firmware's model, whose zeta includes the back-EMF damping.
    const double zeta = spec.zeta_ppm * 1e-6;
    const double limit = shaping::max_damping_ratio(c.shaper);
    if (!(zeta <= limit)) {
      std::string upper = shaping::name(c.shaper);
      for (char& ch : upper) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
      return "n/a (zeta " + format("%.2f", zeta) + " beyond " + upper + "'s " + format("%g", limit) + ")";
    }
  }
  // The paper's timings were fitted to the default plant's response to a 10 mm move; on another
  // plant they are no design at all (and scaling them by omega would not carry the other zeta
  // and the other ratio of hold to drive duty), so the row is left out rather than made up.
  if (c.paper_timings && p.name != "default") return "n/a (the paper's timings are for the default plant)";
  return {};
}

RunConfig config_for(const PlantCase& p, const ProfileCase& c, double mass_scale) {
  RunConfig r;
  r.plant = p.plant;
  r.duty_max = host::default_duty_max() * 100.0 / 100.0;  // as --duty-max's default is applied
  r.tick_s = 100.0 * 1e-6;
  r.pwm_model = host::PwmModel::averaged;
  r.kind = c.kind;
  r.shaper = c.shaper;
  if (c.paper_timings) {
    r.t1_s = 200 * r.tick_s;
    r.t2_s = 80 * r.tick_s;
    r.t3_s = 20 * r.tick_s;
  }
  r.robust_omega_pct = c.robust_pct;
  r.robust_zeta_pct = 0.0;
  r.true_scale.mass = mass_scale;
  r.moves = {MoveCommand{0.0, p.target_m}};
  r.duration_s = p.duration_s;
  return r;
}

struct ProfileSweep {
  std::string name;
  std::string na;                     // non-empty: no figures, the reason
  std::vector<double> settling_s;     // per point; NaN when the run never settles
  std::vector<double> overshoot_pct;  // per point
};

struct PlantSweep {
  PlantCase plant;
  ModelSpec spec{};
  std::vector<double> error_pct;   // omega error per point
  std::vector<double> mass_scale;  // 1 / (1 + e)^2 per point
  std::size_t nominal = 0;         // the point with e = 0
  std::vector<ProfileSweep> profiles;
};

// The worst case over |e| <= range: the longest settling (+inf when a run never settles) and
// the largest overshoot.
struct Worst {
  double settling_s = 0.0;
  double overshoot_pct = 0.0;
};

Worst worst_over(const PlantSweep& s, const ProfileSweep& p, double range_pct) {
  Worst w;
  for (std::size_t i = 0; i < s.error_pct.size(); ++i) {
    if (std::fabs(s.error_pct[i]) > range_pct + 1e-9) continue;
    const double settle =
        std::isfinite(p.settling_s[i]) ? p.settling_s[i] : std::numeric_limits<double>::infinity();
    w.settling_s = std::max(w.settling_s, settle);
    w.overshoot_pct = std::max(w.overshoot_pct, p.overshoot_pct[i]);
  }
  return w;
}

// Runs one plant's sweep; the reason on a failed run (none is expected: the inputs are fixed).
std::optional<std::string> sweep(const PlantCase& p, int points, PlantSweep& out) {
  out.plant = p;
  if (std::string bad = model_spec_for(p.plant, 100.0 * 1e-6, out.spec); !bad.empty())
    return p.title + ": " + bad;
  for (int i = 0; i < points; ++i) {
    // Integer steps, so the middle point is exactly 0 and the ranges' ends are hit.
    const double e_pct = -kSweepPct + 2.0 * kSweepPct * i / (points - 1);
    const double e = e_pct / 100.0;
    out.error_pct.push_back(e_pct);
    // omega = sqrt(k / m): scaling the mass alone by 1 / (1 + e)^2 gives (1 + e) omega and keeps
    // the rest position k x = Kf u, so every move still ends on its target.
    out.mass_scale.push_back(1.0 / ((1.0 + e) * (1.0 + e)));
  }
  out.nominal = static_cast<std::size_t>(points / 2);
  out.mass_scale[out.nominal] = 1.0;
  for (const ProfileCase& c : profiles()) {
    ProfileSweep ps{c.name, not_available(p, c, out.spec), {}, {}};
    if (ps.na.empty()) {
      for (const double mass : out.mass_scale) {
        const RunResult r = run(config_for(p, c, mass));
        if (!r.ok()) return p.title + ", " + c.name + ", mass x " + format("%.6g", mass) + ": " + r.error;
        const host::StepMetrics m = last_move_metrics(r);
        ps.settling_s.push_back(m.settling_time_s);
        ps.overshoot_pct.push_back(std::isfinite(m.overshoot_pct) ? m.overshoot_pct : 0.0);
      }
    }
    out.profiles.push_back(std::move(ps));
  }
  return std::nullopt;
}

std::string settling_cell(double s, const PlantCase& p) {
  if (!std::isfinite(s)) return ">= " + format("%g", p.duration_ms) + " ms";
  return format("%.1f ms", s * 1e3);
}

// ---- The minimax bound -----------------------------------------------------------------------
// One optional bound on the worst settling time per range (s): the best worst-case settling time
// any duty profile within the limit reaches over the range's sampled plants (host/robust: an LP
// on the tick grid per candidate settling tick). When any is given the table gains a column
// "ratio to the minimax bound" after each range's worst settling (the profile's worst / the
// bound).
using RangeBounds = std::array<std::optional<double>, kRanges>;

// The bound on the lightly damped plant, which is the ideal second-order model the LP solves
// exactly (no inductance, back-EMF or friction). Its set for a range R: the true plants of the
// sweep at e = -R, -R/2, 0, R/2, R (through the mass: omega and zeta both (1 + e) x the
// plant's, the gain unchanged), the same duty limit, tick and move. The horizon (the profile's
// free part) is 1200 ticks, past which the bound no longer shortened on this plant in
// host/robust's tests. The default plant is the full model: no bound there (the LP's model is
// not its).
RangeBounds minimax_bounds(const PlantSweep& s) {
  RangeBounds bounds{};
  const host::PlantParams& pl = s.plant.plant;
  for (std::size_t r = 0; r < kRanges; ++r) {
    robust::MinimaxProblem p;
    for (const double f : {-1.0, -0.5, 0.0, 0.5, 1.0}) {
      const double e = f * kRangesPct[r] / 100.0;
      p.plants.push_back(
          {pl.natural_frequency_rad_s() * (1.0 + e), pl.damping_ratio() * (1.0 + e), pl.gain_m_per_duty()});
    }
    p.duty_limit = host::default_duty_max();
    p.tick_s = 100e-6;
    p.target_m = s.plant.target_m;
    p.horizon_ticks = 1200;
    const robust::MinimaxResult m = robust::minimax_settling(p);
    std::fprintf(stderr, "ldm-sim: robustness: %s: minimax bound +-%g %%: %s (%zu LPs, %.1f s)\n",
                 s.plant.title.c_str(), kRangesPct[r],
                 m.feasible ? format("%.1f ms", m.settle_s * 1e3).c_str() : ("none: " + m.error).c_str(),
                 m.lp_solves, m.solve_time_s);
    if (m.feasible) bounds[r] = m.settle_s;
  }
  return bounds;
}

std::string markdown_table(const PlantSweep& s, const RangeBounds& bounds = {}) {
  const bool ratio = std::any_of(bounds.begin(), bounds.end(), [](const auto& b) { return b.has_value(); });
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> head{"profile", "settling, nominal"};
  for (std::size_t r = 0; r < kRanges; ++r) {
    const std::string range = "+-" + format("%g", kRangesPct[r]) + " %";
    head.push_back("worst settling " + range);
    if (ratio) head.push_back("ratio to the minimax bound " + range);
    head.push_back("worst overshoot " + range);
  }
  rows.push_back(head);
  for (const ProfileSweep& p : s.profiles) {
    std::vector<std::string> row{p.name};
    if (!p.na.empty()) {
      row.push_back(p.na);
      row.resize(head.size(), "");
      rows.push_back(row);
      continue;
    }
    row.push_back(settling_cell(p.settling_s[s.nominal], s.plant));
    for (std::size_t r = 0; r < kRanges; ++r) {
      const Worst w = worst_over(s, p, kRangesPct[r]);
      row.push_back(settling_cell(w.settling_s, s.plant));
      if (ratio) {
        row.push_back(bounds[r] && std::isfinite(w.settling_s) ? format("%.2f", w.settling_s / *bounds[r])
                      : bounds[r]                              ? "-"
                                                               : "");
      }
      row.push_back(format("%.2f %%", w.overshoot_pct));
    }
    rows.push_back(row);
  }
  // Padded, so the Markdown reads as a table on the terminal too.
  std::vector<std::size_t> width(head.size(), 3);
  for (const auto& row : rows)
    for (std::size_t i = 0; i < row.size(); ++i) width[i] = std::max(width[i], row[i].size());
  std::ostringstream os;
  const auto line = [&](const std::vector<std::string>& row) {
    os << "|";
    for (std::size_t i = 0; i < row.size(); ++i)
      os << " " << row[i] << std::string(width[i] - row[i].size(), ' ') << " |";
    os << "\n";
  };
  line(rows[0]);
  os << "|";
  for (std::size_t i = 0; i < head.size(); ++i) os << std::string(width[i] + 2, '-') << "|";
  os << "\n";
  for (std::size_t i = 1; i < rows.size(); ++i) line(rows[i]);
  return os.str();
}

std::string plant_heading(const PlantSweep& s, int points) {
  const PlantCase& p = s.plant;
  return p.title + ": calibrated omega " + format("%.2f", s.spec.omega_urad_s * 1e-6) + " rad/s, zeta " +
         format("%.3f", s.spec.zeta_ppm * 1e-6) + " (the firmware's model), " +
         format("%g", p.target_m * 1e3) + " mm move, duty limit " +
         format("%.2f", host::default_duty_max() * 100.0) + " %, runs of " + format("%g", p.duration_ms) +
         " ms; true omega (1 + e) x calibrated through the mass, e over -20..+20 % (" +
         std::to_string(points) + " points); settling to +-2 %\n";
}

nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

nlohmann::json plant_json(const PlantSweep& s) {
  nlohmann::json profiles = nlohmann::json::array();
  for (const ProfileSweep& p : s.profiles) {
    nlohmann::json j{{"profile", p.name}, {"available", p.na.empty()}};
    if (!p.na.empty()) {
      j["reason"] = p.na;
      profiles.push_back(j);
      continue;
    }
    nlohmann::json settle = nlohmann::json::array(), over = nlohmann::json::array();
    for (std::size_t i = 0; i < p.settling_s.size(); ++i) {
      settle.push_back(num(p.settling_s[i]));
      over.push_back(p.overshoot_pct[i]);
    }
    j["settling_s"] = settle;  // null: never settled within the run
    j["overshoot_pct"] = over;
    j["nominal_settling_s"] = num(p.settling_s[s.nominal]);
    nlohmann::json ranges = nlohmann::json::array();
    for (const double r : kRangesPct) {
      const Worst w = worst_over(s, p, r);
      ranges.push_back({{"range_pct", r},
                        {"worst_settling_s", num(w.settling_s)},
                        {"settled", std::isfinite(w.settling_s)},
                        {"worst_overshoot_pct", w.overshoot_pct}});
    }
    j["ranges"] = ranges;
    profiles.push_back(j);
  }
  const PlantCase& p = s.plant;
  return {{"plant", p.name},
          {"title", p.title},
          {"model_omega_rad_s", s.spec.omega_urad_s * 1e-6},
          {"model_zeta", s.spec.zeta_ppm * 1e-6},
          {"target_m", p.target_m},
          {"duration_s", p.duration_s},
          {"duty_max", host::default_duty_max()},
          {"omega_error_pct", s.error_pct},
          {"mass_scale", s.mass_scale},
          {"profiles", profiles},
          {"csv", "settling_" + p.name + ".csv"},
          {"png", "robustness_" + p.name + ".png"}};
}

// Omega error against settling time, one column per available profile; an empty cell: the run
// never settled within its duration.
std::string settling_csv(const PlantSweep& s) {
  std::ostringstream os;
  os << "omega_error_pct";
  for (const ProfileSweep& p : s.profiles)
    if (p.na.empty()) os << "," << p.name << "_settling_ms";
  os << "\n";
  for (std::size_t i = 0; i < s.error_pct.size(); ++i) {
    os << format("%.6g", s.error_pct[i]);
    for (const ProfileSweep& p : s.profiles) {
      if (!p.na.empty()) continue;
      os << ",";
      if (std::isfinite(p.settling_s[i])) os << format("%.6g", p.settling_s[i] * 1e3);
    }
    os << "\n";
  }
  return os.str();
}

std::optional<std::string> write_file(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  out.close();
  if (!out) return "cannot write " + path.string();
  return std::nullopt;
}

}  // namespace

int run_robustness(const RobustnessOptions& options) {
  const auto failed = [](const std::string& why) {
    std::cerr << "ldm-sim: robustness: " << why << "\n";
    return 1;
  };
  bool create_out_dir = false;
  if (auto bad = check_out_dir(options.out_dir, create_out_dir)) return failed(*bad);
    // The figures are drawn last, but a missing script is known now: fail before the work.
#ifdef LDM_ROBUSTNESS_PLOT_SCRIPT_SOURCE
  const char* source = LDM_ROBUSTNESS_PLOT_SCRIPT_SOURCE;
#else
  const char* source = nullptr;
#endif
  const std::filesystem::path script =
      find_script("LDM_ROBUSTNESS_PLOT_SCRIPT", "plot_robustness.py", source);
  if (script.empty())
    return failed("plot_robustness.py not found next to the executable (set LDM_ROBUSTNESS_PLOT_SCRIPT)");
  if (create_out_dir) {
    std::error_code ec;
    std::filesystem::create_directory(options.out_dir, ec);
    if (ec) return failed("cannot create " + options.out_dir.string() + ": " + ec.message());
    std::printf("created the directory %s\n", options.out_dir.string().c_str());
  }

  std::vector<PlantSweep> sweeps;
  for (const PlantCase& p : plants()) {
    const auto start = std::chrono::steady_clock::now();
    PlantSweep s;
    if (auto bad = sweep(p, options.points, s)) return failed(*bad);
    std::size_t runs = 0;
    for (const ProfileSweep& ps : s.profiles) runs += ps.settling_s.size();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::fprintf(stderr, "ldm-sim: robustness: %s: %zu runs of %g ms in %.2f s\n", p.title.c_str(), runs,
                 p.duration_ms, wall);
    sweeps.push_back(std::move(s));
  }

  std::vector<RangeBounds> bounds(sweeps.size());
  for (std::size_t i = 0; i < sweeps.size(); ++i)
    if (options.bound && sweeps[i].plant.name == "light") bounds[i] = minimax_bounds(sweeps[i]);

  std::string md = "# Robustness to the omega error\n";
  for (std::size_t i = 0; i < sweeps.size(); ++i) {
    const PlantSweep& s = sweeps[i];
    const std::string heading = plant_heading(s, options.points);
    const std::string table = markdown_table(s, bounds[i]);
    std::printf("\n%s\n%s", heading.c_str(), table.c_str());
    md += "\n" + heading + "\n" + table;
  }
  std::fflush(stdout);

  nlohmann::json report{
      {"sweep_pct", kSweepPct}, {"points", options.points}, {"plants", nlohmann::json::array()}};
  for (std::size_t i = 0; i < sweeps.size(); ++i) {
    nlohmann::json j = plant_json(sweeps[i]);
    nlohmann::json b = nlohmann::json::array();
    for (std::size_t r = 0; r < kRanges; ++r)
      b.push_back(
          {{"range_pct", kRangesPct[r]},
           {"minimax_bound_s", bounds[i][r] ? nlohmann::json(*bounds[i][r]) : nlohmann::json(nullptr)}});
    j["minimax_bound"] = b;
    report["plants"].push_back(j);
  }
  std::vector<std::filesystem::path> written;
  const auto write = [&](const std::string& name, const std::string& text) {
    written.push_back(options.out_dir / name);
    return write_file(written.back(), text);
  };
  if (auto bad = write("robustness.md", md)) return failed(*bad);
  if (auto bad = write("robustness.json", report.dump(2) + "\n")) return failed(*bad);
  for (const PlantSweep& s : sweeps) {
    if (auto bad = write("settling_" + s.plant.name + ".csv", settling_csv(s))) return failed(*bad);
  }

  const std::string python = find_python();
  if (!has_matplotlib(python))
    return failed(python +
                  " cannot import matplotlib: install python3-matplotlib (the tables and CSVs are in " +
                  options.out_dir.string() + ")");
  const int rc = spawn_and_wait({python, script.string(), options.out_dir.string()}, false);
  if (rc != 0) return failed(python + " " + script.string() + " failed (status " + std::to_string(rc) + ")");
  for (const PlantSweep& s : sweeps) {
    const auto png = options.out_dir / ("robustness_" + s.plant.name + ".png");
    std::error_code ec;
    if (!std::filesystem::exists(png, ec)) return failed("plot_robustness.py did not write " + png.string());
    written.push_back(png);
  }
  std::printf("\nwrote:\n");
  for (const auto& path : written) std::printf("  %s\n", path.string().c_str());
  return 0;
}

}  // namespace ldm::sim::cli
