// ldm-sim: simulates a staged-profile move of the LDM through the firmware-in-the-loop runner
// and reports metrics (summary, JSON, CSV), reproduces the paper (`ldm-sim paper`), or sweeps the
// model error of every profile (`ldm-sim robustness`), or identifies the model from a recording
// (`ldm-sim identify`).
#include <cstdio>
#include <exception>
#include <iostream>
#include <new>

#include "identify.hpp"
#include "ldm/sim/runner.hpp"
#include "options.hpp"
#include "output.hpp"
#include "paper.hpp"
#include "robustness.hpp"

namespace {

// Flushes stdout: a failed write (a full disk, a closed descriptor) is a runtime failure, status
// 1. The paper's report is printed through both C stdio and std::cout, so both are checked.
int flushed_stdout(int status) {
  std::cout.flush();
  const bool written = std::fflush(stdout) == 0 && std::ferror(stdout) == 0;
  if (!std::cout || !written) {
    std::cerr << "ldm-sim: cannot write to stdout\n";
    return 1;
  }
  return status;
}

int simulate(const ldm::sim::cli::SimOptions& options) {
  namespace cli = ldm::sim::cli;
  const ldm::sim::RunResult result = ldm::sim::run(options.run);
  // The runner tells a breakdown of the run (the plant model's numerics, memory) from what the
  // input asks for that cannot be done (a target the planner cannot reach, ...).
  if (!result.ok()) {
    // The runner passes on the what() of a failure; std::bad_alloc's is no sentence.
    const bool out_of_memory = result.runtime_failure && result.error == std::bad_alloc().what();
    std::cerr << "ldm-sim: " << (out_of_memory ? "out of memory" : result.error) << "\n";
    return result.runtime_failure ? 1 : 2;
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
  return flushed_stdout(0);
}

}  // namespace

int main(int argc, char** argv) {
  namespace cli = ldm::sim::cli;
  try {
    const cli::ParseResult parsed = cli::parse(argc, argv);
    switch (parsed.mode) {
      case cli::Mode::exit:
        if (parsed.exit_status != 0) {
          std::cerr << parsed.text << "\n";
          return parsed.exit_status;
        }
        std::cout << parsed.text;  // --help, --version
        return flushed_stdout(0);
      case cli::Mode::paper: {
        const int status = cli::run_paper(parsed.paper);
        return status != 0 ? status : flushed_stdout(0);
      }
      case cli::Mode::robustness: {
        const int status = cli::run_robustness(parsed.robustness);
        return status != 0 ? status : flushed_stdout(0);
      }
      case cli::Mode::identify: {
        const int status = cli::run_identify(parsed.identify);
        return status != 0 ? status : flushed_stdout(0);
      }
      case cli::Mode::simulate: return simulate(parsed.sim);
    }
  } catch (const std::bad_alloc&) {
    std::cerr << "ldm-sim: out of memory\n";
    return 1;
  } catch (const std::exception& e) {
    // Bad input never gets here (parse() and the runner report it): this is a breakdown.
    std::cerr << "ldm-sim: " << e.what() << "\n";
    return 1;
  }
  return 1;
}
