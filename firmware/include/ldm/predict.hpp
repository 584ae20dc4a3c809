// Predicts the estimate a given number of ticks ahead along the playback in progress, so a plan
// computed now can start exactly at a later tick from the state the coil will be in then.
#pragma once

#include <cstdint>

#include "ldm/model.hpp"
#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

// State `ticks` ticks after `s` (the state after the tick `pb.cursor` describes) while `pb`
// plays on, each duty clamped to `limit`; with the bridge off, the free response. The same
// duties, tick by tick, as the scheduler plays; at most one advance per stage.
constexpr State predict(const Model& m, State s, const Playback& pb, std::uint32_t ticks, Duty limit) {
  if (!pb.running || pb.profile.empty()) return m.advance(s, 0, ticks);
  const Profile& p = pb.profile;
  Cursor c = pb.cursor;
  const auto rest = [&](const Cursor& at) { return m.rest_nm(p[at.stage].duty.clamped(limit)); };
  while (ticks > 0) {
    if (p.in_hold(c)) return m.advance(s, rest(c), ticks);
    if (c.remaining == 0) {  // the next tick enters the next stage
      p.next_tick(c);
      s = m.step(s, rest(c), 0);
      --ticks;
      continue;
    }
    const std::uint32_t n = c.remaining < ticks ? c.remaining : ticks;
    s = m.advance(s, rest(c), n);
    c.remaining -= n;
    ticks -= n;
  }
  return s;
}

}  // namespace ldm
