// The plant parameters ldm-sim can set, by TOML file key and by flag, with their checks; and the
// reader of the TOML plant file ([plant] table, keys named like the flags, unknown keys rejected;
// an optional [identified] table, as `ldm-sim identify --out` writes it) and its writer.
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <string>

#include "ldm/host/plant.hpp"

namespace ldm::sim::cli {

enum class Bound { positive, non_negative, finite };

// One settable plant parameter. `flag` is empty for those only the file sets (the end stops).
struct PlantField {
  const char* key;         // TOML key in [plant], e.g. "mass_kg"
  const char* flag;        // e.g. "--mass"
  const char* value_name;  // placeholder in --help, e.g. "KG"
  const char* unit;        // for messages, e.g. "kg"
  const char* help;        // for --help, with the unit
  double host::PlantParams::*member;
  Bound bound;
};

std::span<const PlantField> plant_fields();

// "must be > 0 kg (got -1)" when value is outside the field's bound, else nothing.
std::optional<std::string> check_plant_value(const PlantField& field, double value);

// The [identified] table `ldm-sim identify --out` writes next to [plant]: the model identified
// from a recording (the [plant] table realises it) with its uncertainty, for the planners that
// take it into account. The std_error keys and the first six values are required; the others
// are 0 (source_csv and method empty) when the file does not give them.
struct IdentifiedModel {
  std::string source_csv;  // the recording's file name
  std::string method;
  double omega_rad_s = 0.0, omega_rad_s_stderr = 0.0;
  double zeta = 0.0, zeta_stderr = 0.0;
  double gain_m_per_duty = 0.0, gain_m_per_duty_stderr = 0.0;
  double offset_m = 0.0, offset_m_stderr = 0.0;
  // The friction's dead band the identification was told of (identify --dead-band-mm), and the
  // worst shift it can give each estimate: the intervals are value -+ (t_quantile x stderr +
  // systematic). 0 when none was given (and in files written before it was).
  double dead_band_m = 0.0;
  double omega_rad_s_systematic = 0.0, zeta_systematic = 0.0, gain_m_per_duty_systematic = 0.0;
  // The coil's lag (tau i' = u - i behind the duty), 0 when the identification did not keep it
  // (and in files written before it was identified).
  double coil_tau_s = 0.0, coil_tau_s_stderr = 0.0;
  double correlation_omega_zeta = 0.0, correlation_omega_gain = 0.0, correlation_zeta_gain = 0.0;
  double t_quantile = 0.0;  // the intervals are value -+ (t_quantile x stderr + systematic) (~95 %)
  double rms_residual_m = 0.0;
  double residual_lag1 = 0.0;
  double samples = 0.0;
  double sample_interval_s = 0.0;
};

// What a text file read by read_text_file is for, in its messages: "is a directory, not <what>",
// "larger than <max_text>, not <what>", "contains NUL bytes, not <text_kind>".
struct TextFileKind {
  const char* what;       // "a plant file"
  const char* text_kind;  // "a TOML text file"
  std::size_t max_bytes;  // a pipe from a generator that never ends is cut off here
  const char* max_text;   // "1 MiB"
};

// The whole text of the file at `path` into `text`, or one line naming why it cannot be one:
// cannot open or read (with the system's reason), a directory, a device or a socket, more than
// kind.max_bytes, NUL bytes. Pipes (`<(...)`) are read like files.
std::optional<std::string> read_text_file(const std::string& path, const TextFileKind& kind,
                                          std::string& text);

// Reads the [plant] table of a TOML file over `plant` (keys it does not give keep their value),
// and its [identified] table, if any, into `identified` (when given; else the table is checked
// and dropped). Returns a one-line message naming the problem (unreadable, empty or malformed
// file; a directory, a device or over 1 MiB; unknown table or key; a value that is not a number
// or is out of range; a required [identified] key missing), or nothing on success. Pipes are
// read like files.
std::optional<std::string> read_plant_file(const std::string& path, host::PlantParams& plant,
                                           std::optional<IdentifiedModel>* identified = nullptr);

// The text of a plant file: `comment` (each line prefixed "# "), every [plant] key of `plant`
// (so nothing falls back to the default plant when read), and the [identified] table when given.
// Numbers are written with 17 significant digits: read back they are the same doubles.
std::string plant_file_text(const host::PlantParams& plant, const IdentifiedModel* identified,
                            const std::string& comment);

}  // namespace ldm::sim::cli
