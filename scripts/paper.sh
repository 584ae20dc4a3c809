#!/usr/bin/env bash
# Main job: builds the simulator and reproduces the paper (Table 1 and Figures 8-11 plus the
# optimal profile). Extra arguments go to `ldm-sim paper` (e.g. --out DIR).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
cmake --preset default >/dev/null
cmake --build --preset default --target ldm-sim
exec build/bin/ldm-sim paper "$@"
