// `ldm-sim paper`: reproduces the paper on the default plant (Table 1 side by side, the fit and
// its residuals, the optimal profile on the ideal and full models) and draws Figures 8-11.
#pragma once

#include "options.hpp"

namespace ldm::sim::cli {

// Prints the report on stdout and writes CSVs, figures.json and PNGs into options.out_dir, which
// is created if missing (and said so) when its parent exists; missing parents are not created.
// Returns the exit status: 0, or 1 with a message on stderr (e.g. matplotlib missing, no such
// parent folder).
int run_paper(const PaperOptions& options);

}  // namespace ldm::sim::cli
