// ldm-sim's command line: parsing (CLI11) and validation of every flag into a RunConfig, or a
// help text, or the one-line message that names what is wrong.
#pragma once

#include <filesystem>
#include <string>

#include "ldm/sim/runner.hpp"

namespace ldm::sim::cli {

// A simulation run as the flags describe it.
struct SimOptions {
  RunConfig run;
  std::string profile_name;  // single|dual|triple|quadruple|optimal|stages
  std::string csv_path;      // empty: no CSV
  bool json = false;
  // --profile robust: the plant file whose [identified] table gave the uncertainty (empty: the
  // flags or their defaults did).
  std::string robust_from;
  // --calibration: the plant file the firmware's calibration (RunConfig::calibration) came from.
  std::string calibration_from;
};

struct PaperOptions {
  std::filesystem::path out_dir = "paper-out";
};

// `ldm-sim robustness`: the sweep of the true omega; points over -20..+20 % (odd, so the
// nominal plant is one of them).
struct RobustnessOptions {
  std::filesystem::path out_dir = "robustness-out";
  int points = 41;
  bool bound = true;  // the minimax bound (LPs, about a minute); --no-bound leaves it out
};

// `ldm-sim identify FILE.csv`: omega, zeta and the gain from a recorded position response.
struct IdentifyOptions {
  std::string csv_path;
  std::string out_path;  // --out: the plant file to write (empty: none)
  bool json = false;
  // --tick-us: the firmware tick the calibration is checked and reported at; 0 when not given
  // (the recording's sample interval when it is a valid tick, else 100 us).
  double tick_s = 0.0;
  // --signal: the recorded response identified from: the position (x_m) or, sensorless, the
  // coil current (sensed_current_a when the CSV has it, else current_a) with --supply.
  enum class Signal { position, current } signal = Signal::position;
  double supply_v = 0.0;  // --supply V: required with --signal current
  double mass_kg = 0.0;   // --mass-kg: the moving mass (0: not given); the current's gain needs it
  // --dead-band-mm: the friction's dead band half-width in m (identify::Options::dead_band_m), 0
  // when not given; --signal position only.
  double dead_band_m = 0.0;
};

enum class Mode { simulate, paper, robustness, identify, exit };

struct ParseResult {
  Mode mode = Mode::exit;
  SimOptions sim;
  PaperOptions paper;
  RobustnessOptions robustness;
  IdentifyOptions identify;
  // Mode::exit only: 0 with `text` for stdout (--help, --version), or 2 with `text` the
  // one-line message for stderr (already prefixed "ldm-sim: ").
  int exit_status = 0;
  std::string text;
};

// Default run length after the last move command (plus the explicit stages' length).
inline constexpr double kSettleMarginS = 0.250;

ParseResult parse(int argc, const char* const* argv);

}  // namespace ldm::sim::cli
