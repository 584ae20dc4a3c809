// A staged duty profile: a fixed-capacity list of stages (signed duty, length in ticks), whose
// last stage holds; and the paper's four kinds with caller-given timings.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "ldm/units.hpp"

namespace ldm {

struct Stage {
  Duty duty;
  Ticks length;  // ignored for the last stage, which holds until the next profile
  friend constexpr bool operator==(const Stage&, const Stage&) = default;
};

class Profile {
 public:
  static constexpr std::size_t kCapacity = 8;

  // Appends a stage; false (and nothing changed) when full or the duty is beyond +-100 %.
  constexpr bool push(Duty duty, Ticks length) {
    if (count_ == kCapacity || !duty.is_valid()) return false;
    stages_[count_++] = Stage{duty, length};
    return true;
  }
  constexpr std::size_t size() const { return count_; }
  constexpr bool empty() const { return count_ == 0; }
  constexpr const Stage& operator[](std::size_t i) const { return stages_[i]; }
  constexpr Duty hold_duty() const { return count_ == 0 ? Duty{} : stages_[count_ - 1].duty; }
  // Ticks until the hold stage starts (sum of all but the last stage).
  constexpr std::uint64_t transient_ticks() const {
    std::uint64_t sum = 0;
    for (std::size_t i = 0; i + 1 < count_; ++i) sum += stages_[i].length.count();
    return sum;
  }
  friend constexpr bool operator==(const Profile& a, const Profile& b) {
    if (a.count_ != b.count_) return false;
    for (std::size_t i = 0; i < a.count_; ++i)
      if (!(a.stages_[i] == b.stages_[i])) return false;
    return true;
  }

 private:
  std::array<Stage, kCapacity> stages_{};
  std::size_t count_ = 0;
};

// The paper's kinds. `drive` is the signed first-stage duty (the limit, toward the target);
// the reversal stage uses -drive; `hold` is the duty that holds the target.
constexpr Profile single_stage(Duty hold) {
  Profile p;
  p.push(hold, Ticks{0});
  return p;
}
constexpr Profile dual_stage(Duty drive, Ticks t1, Duty hold) {
  Profile p;
  p.push(drive, t1);
  p.push(hold, Ticks{0});
  return p;
}
constexpr Profile triple_stage(Duty drive, Ticks t1, Ticks t2, Duty hold) {
  Profile p;
  p.push(drive, t1);
  p.push(-drive, t2);
  p.push(hold, Ticks{0});
  return p;
}
constexpr Profile quadruple_stage(Duty drive, Ticks t1, Ticks t2, Ticks t3, Duty hold) {
  Profile p;
  p.push(drive, t1);
  p.push(-drive, t2);
  p.push(drive, t3);
  p.push(hold, Ticks{0});
  return p;
}

}  // namespace ldm
