// The CAN node's parameters on the boards, which store none yet (SaveParams answers save_failed):
// the images' calibration (default_calibration.hpp) with the tick and the duty limit the App runs
// with (application_config()), the protocol's default periods, node 1.
// Host code includes it too (the SLCAN session's replay), so both sides start the same node.
#pragma once

#include <cstdint>

#include "default_calibration.hpp"
#include "ldm/can_node.hpp"

namespace ldm::board {

inline constexpr std::uint8_t kNodeId = 1;

// The duty limit (0..100 %) in the wire's 0.01 % units, rounded: 57.97 % is 5797. (32-bit: at
// most 65,536 x 10,000.)
constexpr std::int32_t centi_pct_of_q16(std::int32_t q16) {
  return (q16 * 10'000 + Duty::kOne / 2) / Duty::kOne;
}

constexpr can::NodeParams default_node_params(std::uint32_t tick_us, Duty limit = kDefaultLimit) {
  can::NodeParams p;
  p.omega_urad_s = static_cast<std::int32_t>(kDefaultOmegaUradS);
  p.zeta_ppm = static_cast<std::int32_t>(kDefaultZetaPpm);
  p.gain_nm_per_duty = kDefaultGainNmPerDuty;
  p.duty_limit_pct_x100 = centi_pct_of_q16(limit.q16());
  p.tick_us = static_cast<std::int32_t>(tick_us);
  p.node_id = kNodeId;
  return p;
}
// (Their ranges are checked by tests/firmware/test_serial_node.cpp: NodeParams::valid() is not a
// constant expression for GCC 12 with -fsanitize=undefined, the asan preset's.)
static_assert(centi_pct_of_q16(kDefaultLimitQ16) == 5797);

}  // namespace ldm::board
