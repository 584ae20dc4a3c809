#!/usr/bin/env bash
# Builds everything and runs every test, warnings as errors: the formatting check; the release
# build of the tools and benchmarks with its tests (the CAN tests on vcan in user-mode Linux
# among them); the sanitizer build (ASan + UBSan) with the same tests; the ThreadSanitizer build
# of the concurrency tests; the CAN fuzzer (10^6 inputs); then the firmware images: the bluepill
# images built (size budgets checked), the QEMU boards (netduino2, netduinoplus2) built and
# tested (the SLCAN session on the serial line among them).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
jobs=$(nproc 2>/dev/null || echo 2)
scripts/check-format.sh
werror=-DLDM_WERROR=ON
cmake --preset default "$werror" >/dev/null
cmake --build --preset default -j "$jobs"
ctest --preset default -j "$jobs"   # the same suite optimised: catches what -O2 changes
cmake --preset asan "$werror" >/dev/null
cmake --build --preset asan -j "$jobs"
ctest --preset asan -j "$jobs"
cmake --preset tsan "$werror" >/dev/null
cmake --build --preset tsan -j "$jobs"
ctest --preset tsan
scripts/fuzz.sh 1000000   # libFuzzer on the CAN node and codec (clang, ASan + UBSan)
cmake --preset bluepill-f103 "$werror" >/dev/null
cmake --build --preset bluepill-f103 -j "$jobs"
for board in netduino2 netduinoplus2; do
  cmake --preset "$board" "$werror" >/dev/null
  cmake --build --preset "$board" -j "$jobs"
  ctest --preset "$board" -j "$jobs"
done
