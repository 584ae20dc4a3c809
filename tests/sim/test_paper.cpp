// `ldm-sim paper`: prints Table 1 with every row and writes the five PNG figures. Needs
// matplotlib: a machine without it fails here (it must be installed, not skipped).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <string>

#include "sim_cli.hpp"

namespace ldm::sim::test {
namespace {

// The interpreter ldm-sim itself prefers: the system python3, where Debian's matplotlib lives.
std::string system_python() { return access("/usr/bin/python3", X_OK) == 0 ? "/usr/bin/python3" : "python3"; }

bool python_has_matplotlib() {
  const std::string command = system_python() + " -c 'import matplotlib' >/dev/null 2>&1";
  return std::system(command.c_str()) == 0;
}

TEST(Paper, PrintsTable1AndWritesTheFiveFigures) {
  ASSERT_TRUE(python_has_matplotlib())
      << system_python()
      << " cannot import matplotlib: install python3-matplotlib (scripts/setup-debian.sh does)";
  TempDir dir;
  const auto out = dir / "figures";
  const CliResult r = run_sim({"paper", "--out", out.string()});
  ASSERT_EQ(r.status, 0) << r.err << r.out;
  for (const char* row : {"single", "dual", "triple", "quadruple", "optimal"})
    EXPECT_NE(r.out.find(row), std::string::npos) << "table lacks the row " << row << "\n" << r.out;
  for (const char* text : {"Table 1", "omega", "zeta", "duty_high", "cost", "Residuals",
                           "not self-consistent", "speed-up", "full model", "writing fig09_dual.png"})
    EXPECT_NE(r.out.find(text), std::string::npos) << "output lacks '" << text << "'\n" << r.out;
  for (const char* png : {"fig08_single.png", "fig09_dual.png", "fig10_triple.png", "fig11_quadruple.png",
                          "fig_optimal_vs_paper.png"}) {
    const auto path = out / png;
    ASSERT_TRUE(std::filesystem::exists(path)) << path;
    const std::string bytes = read_text(path);
    EXPECT_GT(bytes.size(), 1000u) << path;
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << path << " is not a PNG";
    EXPECT_NE(r.out.find(path.string()), std::string::npos) << "the path written is not printed: " << path;
  }
  EXPECT_TRUE(std::filesystem::exists(out / "quadruple_t1-20ms_t2-8ms_t3-2ms.csv"));
  EXPECT_TRUE(std::filesystem::exists(out / "figures.json"));
}

TEST(Paper, UnwritableOutputDirectoryExitsOne) {
  TempDir dir;
  write_text(dir / "a-file", "x");
  const CliResult r = run_sim({"paper", "--out", (dir / "a-file" / "sub").string()});
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find("ldm-sim: paper:"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace ldm::sim::test
