// The calibration the firmware images carry (boards/common/default_calibration.hpp) is the
// simulator's own calibration of the default plant: computed again here by the same functions,
// it must agree to the last unit, or the images would run a model the simulator never checked.
#include <gtest/gtest.h>

#include <cmath>

#include "default_calibration.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/sim/runner.hpp"

namespace {

TEST(Calibration, TheImagesCarryTheSimulatorsCalibrationOfTheDefaultPlant) {
  for (const std::uint32_t tick_us : {100u, 50u, 1000u}) {
    ldm::ModelSpec sim;
    ASSERT_EQ(ldm::sim::model_spec_for(ldm::host::default_plant(), tick_us * 1e-6, sim), "");
    const ldm::ModelSpec image = ldm::board::default_model(tick_us);
    EXPECT_EQ(image.omega_urad_s, sim.omega_urad_s) << "tick " << tick_us << " us";
    EXPECT_EQ(image.zeta_ppm, sim.zeta_ppm) << "tick " << tick_us << " us";
    EXPECT_EQ(image.gain_nm_per_duty, sim.gain_nm_per_duty) << "tick " << tick_us << " us";
    EXPECT_EQ(image.tick_us, sim.tick_us);
  }
  // The duty limit as ldm-sim turns --duty-max into Q16 (round to nearest).
  const long sim_limit = std::lround(ldm::host::default_duty_max() * ldm::Duty::kOne);
  EXPECT_EQ(ldm::board::kDefaultLimit.q16(), sim_limit);
}

}  // namespace
