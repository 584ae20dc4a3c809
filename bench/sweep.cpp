// ldm-sweep: the long randomized sweep of the time-optimal generator (tests/firmware/
// test_sweep_cases.hpp), by default 1,000,000 plans from seed 1, each replayed on the host's exact
// plant. Prints its figures (`figure NAME VALUE UNIT (limit LIMIT)`) and every failing case; exits
// 1 on any refusal of a valid move, end off the goal beyond the stated bound or duty over the
// limit, 2 on bad arguments.
//
//   ldm-sweep [--plans N] [--seed S]   (--help for more)
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "test_sweep_cases.hpp"

namespace {

void figure(const char* name, double value, const char* unit, double limit, int decimals = 0) {
  std::printf("figure %s %.*f %s (limit %.*f)\n", name, decimals, value, unit, decimals, limit);
}

}  // namespace

int main(int argc, char** argv) {
  long plans = 1'000'000;
  unsigned long long seed = 1;
  CLI::App app{
      "The long randomized sweep of the time-optimal generator: random plants, limits, starts (at rest, "
      "between rests, coasting) and targets, each plan replayed on the host's exact plant. Exits 1 on any "
      "refusal of a valid move, end beyond the stated bound or duty over the limit, 2 on bad arguments.",
      "ldm-sweep"};
  app.add_option("--plans", plans, "number of plans (about 10 s per million on one core)")
      ->check(CLI::Range(1L, 1'000'000'000L))
      ->capture_default_str();
  app.add_option("--seed", seed, "random seed; the same seed gives the same cases")->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "ldm-sweep: %s (try --help)\n", e.what());
    return 2;
  }
  const auto t0 = std::chrono::steady_clock::now();
  long shown = 0;
  const ldm::sweep::Summary s =
      ldm::sweep::run_sweep(seed, plans, [&](const ldm::sweep::Case& c, const ldm::sweep::Outcome& o) {
        if (++shown > 50) return;
        if (!o.planned)
          std::printf("FAIL refused (%s): %s\n", ldm::to_string(o.error), ldm::sweep::describe(c).c_str());
        else
          std::printf("FAIL end error %.6g nm (bound %.6g nm), duty excess %.0f LSB: %s\n", o.end_error_nm,
                      o.bound_nm, o.worst_duty_excess, ldm::sweep::describe(c).c_str());
      });
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "ldm-sweep: %ld plans from seed %llu (%ld from rest, %ld retargets, %ld coasting) in %.1f s (%.2f s "
      "per "
      "million); %ld refused with the continuous optimum confirming (an arc beyond the 65535 ticks the "
      "powers "
      "reach)\n",
      s.plans, seed, s.rest, s.retarget, s.coast, secs, secs * 1e6 / static_cast<double>(s.plans),
      s.refused_valid);
  std::printf("  braking arcs first: %ld coasting starts (at most %d arcs), %ld others\n", s.braked_coast,
              s.most_braking_arcs, s.braked_other);
  figure("sweep_refusals_of_valid_moves", static_cast<double>(s.refused_invalid), "plans", 0);
  figure("sweep_ends_beyond_bound", static_cast<double>(s.over_bound), "plans", 0);
  figure("sweep_worst_end_error_of_bound", 100.0 * s.worst_error_ratio, "percent", 100, 1);
  figure("sweep_duties_over_limit", static_cast<double>(s.over_limit), "plans", 0);
  figure("sweep_braked_starts_at_rest_or_between_rests", static_cast<double>(s.braked_other), "plans", 0);
  figure("sweep_worst_duty_over_limit", s.worst_duty_excess, "q16_lsb", 0);
  std::printf("  worst end error: %s\n", ldm::sweep::describe(s.worst_case).c_str());
  return s.ok() && s.braked_other == 0 ? 0 : 1;
}
