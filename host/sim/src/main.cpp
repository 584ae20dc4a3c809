// ldm-sim: simulates a staged-profile move of the LDM through the firmware-in-the-loop runner
// and reports metrics (summary, JSON, CSV), or reproduces the paper (`ldm-sim paper`).
#include <cstdio>
#include <exception>
#include <iostream>

#include "ldm/sim/runner.hpp"
#include "options.hpp"
#include "output.hpp"
#include "paper.hpp"

namespace {

int simulate(const ldm::sim::cli::SimOptions& options) {
  namespace cli = ldm::sim::cli;
  const ldm::sim::RunResult result = ldm::sim::run(options.run);
  // The runner rejects only what the input asks for (a target the planner cannot reach, ...).
  if (!result.ok()) {
    std::cerr << "ldm-sim: " << result.error << "\n";
    return 2;
  }
  if (!options.csv_path.empty()) {
    if (auto bad = cli::write_csv(options.csv_path, result.samples)) {
      std::cerr << "ldm-sim: --csv: " << *bad << "\n";
      return 1;
    }
  }
  const ldm::host::StepMetrics metrics = cli::last_move_metrics(result);
  if (options.json) {
    std::cout << cli::json_report(options, result, metrics).dump() << "\n";
  } else {
    std::cout << cli::summary_text(options, result, metrics);
    if (!options.csv_path.empty()) std::cout << "wrote " << options.csv_path << "\n";
  }
  std::cout.flush();
  if (!std::cout) {
    std::cerr << "ldm-sim: cannot write to stdout\n";
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  namespace cli = ldm::sim::cli;
  try {
    const cli::ParseResult parsed = cli::parse(argc, argv);
    switch (parsed.mode) {
      case cli::Mode::exit:
        (parsed.exit_status == 0 ? std::cout : std::cerr)
            << parsed.text << (parsed.exit_status == 0 ? "" : "\n");
        return parsed.exit_status;
      case cli::Mode::paper: return cli::run_paper(parsed.paper);
      case cli::Mode::simulate: return simulate(parsed.sim);
    }
  } catch (const std::exception& e) {
    // The plant models throw on a numerical failure (e.g. too many events in one step).
    std::cerr << "ldm-sim: " << e.what() << "\n";
    return 1;
  }
  return 1;
}
