// The randomized planner sweep in the suite: fixed seeds, a bounded count (ldm-sweep runs the
// long one). Every valid move must be planned, end within the stated bound of the goal on the
// exact plant and keep every duty within the limit.
#include <gtest/gtest.h>

#include <cstdio>

#include "test_sweep_cases.hpp"

namespace {

using namespace ldm;

constexpr long kPlansPerSeed = 50000;

void expect_clean(std::uint64_t seed) {
  long shown = 0;
  const sweep::Summary s =
      sweep::run_sweep(seed, kPlansPerSeed, [&](const sweep::Case& c, const sweep::Outcome& o) {
        if (++shown > 10) return;
        if (!o.planned)
          ADD_FAILURE() << "refused (" << to_string(o.error) << "): " << sweep::describe(c);
        else
          ADD_FAILURE() << "end error " << o.end_error_nm << " nm (bound " << o.bound_nm
                        << " nm), duty excess " << o.worst_duty_excess << " LSB: " << sweep::describe(c);
      });
  EXPECT_EQ(s.refused_invalid, 0);
  EXPECT_EQ(s.over_bound, 0);
  EXPECT_EQ(s.over_limit, 0);
  // From rest and from between two holdable rests the move is the time-optimal one, never braked.
  EXPECT_EQ(s.braked_other, 0);
  // The sweep must exercise every kind of start, or it proves nothing about retargets, and the
  // fallback too.
  EXPECT_GT(s.rest, kPlansPerSeed / 4);
  EXPECT_GT(s.retarget, kPlansPerSeed / 4);
  EXPECT_GT(s.coast, kPlansPerSeed / 10);
  EXPECT_GT(s.braked_coast, kPlansPerSeed / 1000);
  std::printf("figure sweep_seed%llu_refusals_of_valid_moves %ld plans (limit 0)\n",
              static_cast<unsigned long long>(seed), s.refused_invalid);
  std::printf("figure sweep_seed%llu_worst_end_error_of_bound %.1f percent (limit 100)\n",
              static_cast<unsigned long long>(seed), 100.0 * s.worst_error_ratio);
  std::printf("figure sweep_seed%llu_duties_over_limit %ld plans (limit 0)\n",
              static_cast<unsigned long long>(seed), s.over_limit);
  std::printf("figure sweep_seed%llu_braked_starts_at_rest_or_between_rests %ld plans (limit 0)\n",
              static_cast<unsigned long long>(seed), s.braked_other);
  std::printf(
      "  %ld plans (%ld from rest, %ld retargets, %ld coasting), %ld refusals confirmed by the continuous "
      "optimum; %ld coasting starts braked first (at most %d arcs)\n",
      s.plans, s.rest, s.retarget, s.coast, s.refused_valid, s.braked_coast, s.most_braking_arcs);
}

TEST(Sweep, RandomPlansFromSeed1LandOnTheGoalWithinTheBound) { expect_clean(1); }
TEST(Sweep, RandomPlansFromSeed2LandOnTheGoalWithinTheBound) { expect_clean(2); }

}  // namespace
