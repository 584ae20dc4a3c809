// The plant parameters ldm-sim can set, by TOML file key and by flag, with their checks; and the
// reader of the TOML plant file ([plant] table, keys named like the flags, unknown keys rejected).
#pragma once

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

// Reads the [plant] table of a TOML file over `plant` (keys it does not give keep their value).
// Returns a one-line message naming the problem (unreadable, empty or malformed file; a directory,
// a device or over 1 MiB; unknown table or key; a value that is not a number or is out of
// range), or nothing on success. Pipes are read like files.
std::optional<std::string> read_plant_file(const std::string& path, host::PlantParams& plant);

}  // namespace ldm::sim::cli
