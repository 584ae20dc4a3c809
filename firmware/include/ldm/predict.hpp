// Predicts the estimate a given number of ticks ahead along the profile being played, so a
// plan computed now can start exactly at a later tick from the state the coil will be in.
#pragma once

#include <cstdint>

#include "ldm/model.hpp"
#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

// State after `ticks` more ticks, starting from `s`, when the next tick continues stage
// `stage` with `remaining` ticks left in it (the scheduler's cursor); duties clamped to
// `limit`. With `running` false the bridge is off: duty 0. At most one advance per stage.
constexpr State predict(const Model& m, State s, bool running, const Profile& p, std::size_t stage,
                        std::uint32_t remaining, std::uint32_t ticks, Duty limit) {
  if (!running || p.empty()) return m.advance(s, 0, ticks);
  const std::size_t last = p.size() - 1;
  while (ticks > 0) {
    if (stage != last && remaining == 0) {
      ++stage;
      remaining = p[stage].length.count();
      continue;
    }
    const std::uint32_t n = stage == last ? ticks : (remaining < ticks ? remaining : ticks);
    s = m.advance(s, m.rest_nm(p[stage].duty.clamped(limit)), n);
    ticks -= n;
    if (stage != last) remaining -= n;
  }
  return s;
}

}  // namespace ldm
