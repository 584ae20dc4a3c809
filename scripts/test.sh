#!/usr/bin/env bash
# Builds everything and runs every test: the sanitizer build (ASan + UBSan) under ctest, and a
# release build of the tools and benchmarks so they cannot rot.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
jobs=$(nproc 2>/dev/null || echo 2)
cmake --preset default >/dev/null
cmake --build --preset default -j "$jobs"
cmake --preset asan >/dev/null
cmake --build --preset asan -j "$jobs"
ctest --preset asan -j "$jobs"
