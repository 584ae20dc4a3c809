// Argument checks shared by the plant implementations (private to host/plant).
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>

#include "ldm/host/plant.hpp"

namespace ldm::host::detail {

// A judge that silently accepted nonsense would hide the firmware bugs it exists to catch.
inline void require_valid(const PlantParams& params) {
  if (const auto message = params.validate()) throw std::invalid_argument("plant: " + *message);
}

inline void require_valid_step(double dt_s, double duty) {
  if (!std::isfinite(dt_s) || dt_s < 0.0) {
    throw std::invalid_argument("plant: dt must be finite and >= 0 s (got " + std::to_string(dt_s) + ")");
  }
  if (!std::isfinite(duty) || duty < -1.0 || duty > 1.0) {
    throw std::invalid_argument("plant: duty must be in [-1, 1] (got " + std::to_string(duty) + ")");
  }
}

}  // namespace ldm::host::detail
