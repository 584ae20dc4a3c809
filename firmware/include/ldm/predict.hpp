// Predicts the estimate a given number of ticks ahead along the playback in progress, so a plan
// computed now can start exactly at a later tick from the state the coil will be in then.
#pragma once

#include <cstdint>

#include "ldm/curve.hpp"
#include "ldm/model.hpp"
#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

// State `ticks` ticks after `s` (the state after the tick `pb.cursor` describes) while `pb`
// plays on, each duty clamped to `limit`; with the bridge off, the free response. The same
// duties, tick by tick, as the scheduler plays; at most one advance per stage. The rests are the
// estimator's: the curve's when there is one (Curve::rest_nm), else the model's gain.
constexpr State predict(const Model& m, State s, const Playback& pb, std::uint32_t ticks, Duty limit,
                        const Curve* curve = nullptr) {
  if (!pb.running || pb.profile.empty())
    return m.advance(s, curve != nullptr ? curve->rest_nm(Duty{}) : 0, ticks);
  const Profile& p = pb.profile;
  Cursor c = pb.cursor;
  const auto rest = [&](const Cursor& at) {
    const Duty d = p[at.stage].duty.clamped(limit);
    return curve != nullptr ? curve->rest_nm(d) : m.rest_nm(d);
  };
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
