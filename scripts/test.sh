#!/usr/bin/env bash
# Builds everything and runs every test: the sanitizer build (ASan + UBSan) under ctest, a
# release build of the tools and benchmarks (tested too), then the firmware images: the bluepill
# images built (size budgets checked), the QEMU boards (netduino2, netduinoplus2) built and tested.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
jobs=$(nproc 2>/dev/null || echo 2)
cmake --preset default >/dev/null
cmake --build --preset default -j "$jobs"
ctest --preset default -j "$jobs"   # the same suite optimised: catches what -O2 changes
cmake --preset asan >/dev/null
cmake --build --preset asan -j "$jobs"
ctest --preset asan -j "$jobs"
cmake --preset bluepill-f103 >/dev/null
cmake --build --preset bluepill-f103 -j "$jobs"
for board in netduino2 netduinoplus2; do
  cmake --preset "$board" >/dev/null
  cmake --build --preset "$board" -j "$jobs"
  ctest --preset "$board" -j "$jobs"
done
