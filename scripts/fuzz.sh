#!/usr/bin/env bash
# Builds the libFuzzer target of the CAN node and codec (tests/fuzz/fuzz_can_node.cpp) with clang,
# AddressSanitizer and UndefinedBehaviorSanitizer (no recovery: any UB aborts), and runs it for
# EXECUTIONS inputs (default 1,000,000: about 45 s on this project's 2-core machines) on a copy
# of the seed corpus (tests/fuzz/corpus), at most LDM_FUZZ_MAX_SECONDS. A count, not a time, so
# a loaded machine only takes longer. Prints
#   figure fuzz_can_node_executions N runs (limit >= 1000000)
#   figure fuzz_can_node_exec_per_s N runs/s (limit none)
# from libFuzzer's final stats, and fails when the fuzzer found a crash, a leak, UB or a broken
# invariant (the input is saved as build/fuzz/crash-* or leak-*; replay it with
# `build/fuzz/fuzz_can_node FILE`), or ran fewer executions than asked (the time cap came first).
#
# Usage: scripts/fuzz.sh [EXECUTIONS]
#   LDM_FUZZ_MAX_SECONDS     the cap (default 600)
#   LDM_FUZZ_MAX_LEN         the longest input tried, in bytes (default 256)
#   LDM_FUZZ_DIR             where to build and run (default build/fuzz)
set -euo pipefail
cd "$(dirname "$0")/.."
min_executions=${1:-1000000}
seconds=${LDM_FUZZ_MAX_SECONDS:-600}
max_len=${LDM_FUZZ_MAX_LEN:-256}
case "$min_executions" in '' | *[!0-9]*) echo "fuzz: EXECUTIONS must be a whole number, not '$min_executions'" >&2; exit 2 ;; esac
case "$seconds" in '' | *[!0-9]*) echo "fuzz: LDM_FUZZ_MAX_SECONDS must be a whole number, not '$seconds'" >&2; exit 2 ;; esac
scripts/setup-debian.sh
command -v clang++ >/dev/null || { echo "fuzz: clang++ not found: install clang (scripts/setup-debian.sh does)" >&2; exit 2; }

out=${LDM_FUZZ_DIR:-build/fuzz}
mkdir -p "$out"
bin="$out/fuzz_can_node"
# One translation unit over the header-only core and HAL: compiled directly (a few seconds).
clang++ -std=c++20 -O2 -g -fno-omit-frame-pointer \
  -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
  -Wall -Wextra -Wpedantic -Wconversion -Wshadow -Werror \
  -Ifirmware/include -Ifirmware/units/include -Ihal/include -Ihal/fake/include \
  tests/fuzz/fuzz_can_node.cpp -o "$bin"

corpus="$out/corpus"
rm -rf "$corpus"
cp -r tests/fuzz/corpus "$corpus"
log="$out/fuzz.log"
rm -f "$out"/crash-* "$out"/leak-* "$out"/timeout-* "$out"/oom-*
status=0
# A small quarantine: the only heap use is the test's own scaffolding (the core allocates
# nothing), and recycling freed memory sooner saves the page faults of a 256 MB quarantine (about
# a quarter of the executions).
ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:quarantine_size_mb=16:malloc_context_size=10} \
  UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1} \
  "$bin" -max_total_time="$seconds" -runs="$min_executions" -max_len="$max_len" -print_final_stats=1 \
  -artifact_prefix="$out/" "$corpus" >"$log" 2>&1 || status=$?

executions=$(sed -n 's/^stat::number_of_executed_units: *\([0-9]*\).*/\1/p' "$log" | tail -1)
per_s=$(sed -n 's/^stat::average_exec_per_sec: *\([0-9]*\).*/\1/p' "$log" | tail -1)
if [ "$status" -ne 0 ] || [ -z "$executions" ]; then
  tail -n 60 "$log" >&2
  artifact=$(ls "$out"/crash-* "$out"/leak-* "$out"/timeout-* "$out"/oom-* 2>/dev/null | head -1 || true)
  echo "fuzz: the fuzzer failed (exit status $status)${artifact:+; input saved as $artifact (replay: $bin $artifact)}" >&2
  exit 1
fi
echo "figure fuzz_can_node_executions $executions runs (limit >= $min_executions)"
echo "figure fuzz_can_node_exec_per_s $per_s runs/s (limit none)"
if [ "$executions" -lt "$min_executions" ]; then
  echo "fuzz: only $executions executions within the ${seconds} s cap (asked for $min_executions)" >&2
  exit 1
fi
echo "fuzz: $executions executions, no crash, leak or undefined behaviour"
