// ldm-sim's exit status tells a runtime failure (1: the plant model broke down, out of memory,
// stdout cannot be written, the paper's output folder cannot be made) from bad input (2), and
// a value at its documented maximum is accepted.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "sim_cli.hpp"

namespace ldm::sim::test {
namespace {

// The sanitizers reserve terabytes of address space, so a limit on it cannot be set there: the
// out-of-memory test exists in the unsanitized build only (the test command runs both builds),
// instead of being reported as skipped.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define LDM_TEST_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define LDM_TEST_SANITIZED 1
#endif
#endif

void expect_one_line_runtime_failure(const CliResult& r, const char* mentions) {
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_EQ(line_count(r.err), 1) << r.err;
  EXPECT_EQ(r.err.rfind("ldm-sim: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find(mentions), std::string::npos)
      << "message should mention '" << mentions << "': " << r.err;
}

TEST(CliExitStatus, PlantModelBreakdownExitsOne) {
  // A valid plant whose coil equation overflows a double (supply 1e306 V, the force constant
  // keeping the default gain): the full model's integration breaks down, which is not bad input.
  const CliResult r = run_sim({"--supply", "1e306", "--force-constant", "4.09e-306", "--target-mm", "10"});
  expect_one_line_runtime_failure(r, "full plant: state became non-finite");
  EXPECT_EQ(r.out, "");
}

#if !defined(LDM_TEST_SANITIZED)
TEST(CliExitStatus, OutOfMemoryExitsOne) {
  // 2e6 ticks keep 2e6 samples (80 MB) in memory: more than 64 MB of address space allows.
  const CliResult r = run_sim({"--duration-ms", "200000", "--target-mm", "10", "--inductance", "0",
                               "--back-emf", "0", "--friction", "0"},
                              RunOptions{"", 64ull << 20});
  expect_one_line_runtime_failure(r, "out of memory");
}
#endif

TEST(CliExitStatus, UnwritableStdoutExitsOne) {
  for (const std::vector<std::string>& args : std::vector<std::vector<std::string>>{
           {"--help"}, {"--version"}, {"paper", "--help"}, {"--target-mm", "10", "--duration-ms", "20"}}) {
    const CliResult r = run_sim(args, RunOptions{"/dev/full", 0});
    expect_one_line_runtime_failure(r, "cannot write to stdout");
  }
}

TEST(CliExitStatus, DurationAtItsDocumentedMaximumRuns) {
  // 200000 ms is 2e6 ticks of 100 us, the documented maximum; 200000e-3 / 100e-6 is
  // 2000000.0000000002 in floating point, which used to be refused.
  const CliResult r = run_sim({"--duration-ms", "200000", "--target-mm", "10", "--inductance", "0",
                               "--back-emf", "0", "--friction", "0"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("200000 ms run"), std::string::npos) << r.out;
}

TEST(CliExitStatus, PaperDoesNotCreateMissingParents) {
  TempDir dir;
  const auto out = dir / "missing" / "deeper" / "out";
  const CliResult r = run_sim({"paper", "--out", out.string()});
  expect_one_line_runtime_failure(r, "does not exist");
  EXPECT_NE(r.err.find((dir / "missing" / "deeper").string()), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "missing"));
  EXPECT_EQ(r.out, "");
}

}  // namespace
}  // namespace ldm::sim::test
