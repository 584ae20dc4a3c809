// `ldm-sim identify FILE.csv`: omega, zeta and the gain, with standard errors and ~95 %
// intervals, from a recorded position response (host/identify), and optionally the plant file
// of the identified model.
#pragma once

#include "options.hpp"

namespace ldm::sim::cli {

// Prints the estimates (text or JSON) and writes the plant file of --out. Returns the exit
// status: 0; 2 for bad input (the file or its contents; one line on stderr, nothing written); 1
// when the fit fails or is outside the firmware's range, or the plant file cannot be written.
int run_identify(const IdentifyOptions& options);

}  // namespace ldm::sim::cli
