// The calibration every firmware image carries until the board is calibrated on its own coil:
// the simulator's calibration of the documented default plant (ldm::sim::model_spec_for on
// host::default_plant(), so zeta includes the back-EMF damping Kf Ke / R) and its default duty
// limit. Written out here because a cross build cannot run host code; tests/sim/
// test_calibration.cpp computes both again from the same functions and fails when they differ.
#pragma once

#include <cstdint>

#include "ldm/model.hpp"
#include "ldm/units.hpp"

namespace ldm::board {

inline constexpr std::uint32_t kDefaultOmegaUradS = 41'265'760;    // 41.27 rad/s
inline constexpr std::uint32_t kDefaultZetaPpm = 828'794;          // 0.790 + back-EMF damping
inline constexpr std::int32_t kDefaultGainNmPerDuty = 66'666'667;  // 15 % holds 10 mm
inline constexpr std::int32_t kDefaultLimitQ16 = 37'989;           // 57.97 %

// The default calibration for a tick of `tick_us`.
constexpr ModelSpec default_model(std::uint32_t tick_us) {
  return ModelSpec{kDefaultOmegaUradS, kDefaultZetaPpm, kDefaultGainNmPerDuty, tick_us};
}
inline constexpr Duty kDefaultLimit = Duty::from_q16(kDefaultLimitQ16);

}  // namespace ldm::board
