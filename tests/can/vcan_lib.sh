# shellcheck shell=bash
# shellcheck disable=SC2154,SC2034 # prog, node_exe, ctl_exe come from the script that sources this;
# found, mf, v, a, rc, ... are results it reads
# Shared by the tests/can/test_*_vcan.sh scripts that run ldm-node and ldmctl inside user-mode
# Linux (sourced there, after `set -euo pipefail`, with `prog` set). Provides:
#   lib_enter SECONDS USAGE ARGS...: outside UML, checks that every ARG is an executable and runs
#                      the calling script again inside UML (uml-run.sh, vcan0, SECONDS) with them
#                      (their full paths; exit 2 on bad arguments); inside, checks them again and
#                      returns (exit 1 when one is missing);
#   lib_setup TOOL...  checks the tools, makes the work directory $work, one bus log $work/dump
#                      (candump -L vcan0, started, options from the array dump_opts when set; its
#                      pid in dump_pid), and the cleanup of every process in pids;
#   fail MESSAGE       the reason on stderr, with every *.err of $work, the last ldmctl's output
#                      and the bus log's last frames; exit 1;
#   nap S              sleep S seconds (no /bin/sleep);
#   dump_lines, find_after MARK REGEX, wait_after MARK REGEX SECONDS: the bus log (array dump,
#                      ndump lines) searched after line MARK, the match's line number in found;
#   ctl NAME ARGS...   ldmctl --interface vcan0 --node $ctl_node (1 unless set; none: no --node) ARGS, output in
#                      $work/NAME.out / NAME.err, exit status in rc (one line printed); expect_rc N;
#                      bg_ctl NAME ARGS... and bg_wait PID NAME SECONDS: the same in the background;
#   jfield NAME KEY    v = KEY's value on NAME.out's first line (ldmctl --json);
#   expect_faulted NAME FAULT WHEN: NAME.out (ldmctl --json status) says state fault, fault FAULT
#                      and duty 0 (the bridge off), else fail naming WHEN;
#   start_node NAME ARGS..., stop_node: ldm-node in the background (node_pid), waited for until
#                      its first heartbeat (heartbeat id HB_ID, default 021), stopped by SIGTERM;
#   abs N              a = |N|;  move_frame NODE UM: mf = the Move frame as candump -L writes it.
# Every program started costs 0.1 .. 0.5 s of UML's one CPU under load, and the node's tick thread
# (SCHED_FIFO there: the test is root) wants it: these helpers are bash builtins and set globals
# rather than print (a $(...) is a process too).

declare -p dump_opts >/dev/null 2>&1 || dump_opts=()
lib_enter() {
  local seconds=$1 usage=$2 exe
  shift 2
  if [ "${LDM_UML:-}" != 1 ]; then
    local full=()
    [ $# -gt 0 ] || { echo "usage: $0 $usage" >&2; exit 2; }
    for exe in "$@"; do
      [ -x "$exe" ] || { echo "$prog: $exe is not an executable" >&2; exit 2; }
      full+=("$(readlink -f "$exe")")
    done
    exec "$here/uml-run.sh" --vcan 1 --timeout "$seconds" -- "$0" "${full[@]}"
  fi
  for exe in "$@"; do
    [ -x "$exe" ] || { echo "$prog: FAIL: $exe is not an executable (not built?)" >&2; exit 1; }
  done
}
lib_setup() {
  local tool
  for tool in candump cansend ip "$@"; do
    command -v "$tool" >/dev/null || {
      echo "$prog: FAIL: $tool not found: install can-utils, iproute2, python3-can (scripts/setup-debian.sh)" >&2
      exit 1
    }
  done
  work=$(mktemp -d "/tmp/ldm-$prog.XXXXXX")
  pids=()
  trap lib_cleanup EXIT
  mkfifo "$work/nap"
  exec 9<>"$work/nap"
  : >"$work/dump"
  candump -L "${dump_opts[@]}" vcan0 >>"$work/dump" &
  dump_pid=$!
  pids+=("$dump_pid")
}
lib_cleanup() {
  local p
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  rm -rf "$work"
}

fail() {
  local f
  echo "$prog: FAIL: $*" >&2
  for f in "$work"/*.err; do [ -s "$f" ] && tail -n 20 "$f" | sed "s|^|  ${f##*/}: |" >&2; done
  if [ -n "${last_ctl:-}" ]; then
    f=$work/$last_ctl.out
    if [ -s "$f" ]; then tail -n 5 "$f" | sed "s|^|  ${f##*/}: |" >&2; fi
  fi
  if [ -s "$work/dump" ]; then
    grep -Ev ' [0-7][0-9A-F]1#' "$work/dump" | tail -n 12 | sed 's|^|  dump (no heartbeats): |' >&2 || true
    tail -n 6 "$work/dump" | sed 's|^|  dump: |' >&2
  fi
  exit 1
}

nap() { read -r -t "$1" -u 9 _ || true; }

dump_lines() {
  mapfile -t dump <"$work/dump"
  ndump=${#dump[@]}
}
find_after() {
  local i
  dump_lines
  for ((i = $1; i < ndump; i++)); do
    if [[ ${dump[i]} =~ $2 ]]; then
      found=$((i + 1))
      return 0
    fi
  done
  found=""
  return 1
}
wait_after() {
  local until=$((SECONDS + $3))
  until find_after "$1" "$2"; do
    [ "$SECONDS" -lt "$until" ] || return 1
    nap 0.05
  done
}

json_outs=() # the outputs of ldmctl --json runs, for a parse at the end
ctl() {
  local name=$1 t0_us=${EPOCHREALTIME/[.,]/} o e node_opt=(--node "${ctl_node:-1}")
  shift
  [ "${ctl_node:-1}" != none ] || node_opt=()
  last_ctl=$name
  rc=0
  case " $* " in *" --json "*) json_outs+=("$work/$name.out") ;; esac
  "$ctl_exe" --interface vcan0 "${node_opt[@]}" "$@" >"$work/$name.out" 2>"$work/$name.err" || rc=$?
  mapfile -t o <"$work/$name.out"
  mapfile -t e <"$work/$name.err"
  echo "$prog: ldmctl ${node_opt[*]} $* -> exit $rc in $(((${EPOCHREALTIME/[.,]/} - t0_us) / 1000)) ms: ${o[*]:0:3} ${e[*]:0:3}"
}
# bg_ctl NAME ARGS...: ldmctl (--node $ctl_node, 1 unless set) in the background, its pid in
# bg_pid, output in NAME.out / NAME.err.
bg_ctl() {
  local name=$1
  shift
  case " $* " in *" --json "*) json_outs+=("$work/$name.out") ;; esac
  "$ctl_exe" --interface vcan0 --node "${ctl_node:-1}" "$@" >"$work/$name.out" 2>"$work/$name.err" &
  bg_pid=$!
  pids+=("$bg_pid")
}
# bg_wait PID NAME SECONDS [WHEN]: until that ldmctl ends (exit status in rc), at most SECONDS.
bg_wait() {
  local until=$((SECONDS + $3)) e
  while kill -0 "$1" 2>/dev/null; do
    [ "$SECONDS" -lt "$until" ] || fail "ldmctl ($2) still running $3 s ${4:-later}"
    nap 0.05
  done
  rc=0
  wait "$1" || rc=$?
  last_ctl=$2
  mapfile -t e <"$work/$2.err"
  echo "$prog: ldmctl ($2, in the background) -> exit $rc: ${e[*]:0:3}"
}
expect_rc() { [ "$rc" = "$1" ] || fail "ldmctl ($last_ctl) exited $rc, expected $1"; }
jfield() {
  local line=""
  read -r line <"$work/$1.out" || true
  v=""
  if [[ $line =~ .*\"$2\":(\"[^\"]*\"|true|false|[-0-9.eE+]+) ]]; then
    v=${BASH_REMATCH[1]}
    v=${v//\"/}
  fi
}

expect_faulted() {
  jfield "$1" state
  [ "$v" = fault ] || fail "ldmctl status $3: state '$v', not fault"
  jfield "$1" fault
  [ "$v" = "$2" ] || fail "ldmctl status $3: fault '$v', not $2"
  jfield "$1" duty_pct
  [ "$v" = 0.0 ] || fail "ldmctl status $3: duty '$v' %, not 0 (bridge off)"
}

start_node() {
  local name=$1 mark
  shift
  dump_lines
  mark=$ndump
  "$node_exe" "$@" --state-out "$work/$name.json" >"$work/$name.out" 2>"$work/$name.err" &
  node_pid=$!
  pids+=("$node_pid")
  wait_after "$mark" " ${HB_ID:-021}#" 30 || fail "no heartbeat (${HB_ID:-021}#) within 30 s of ldm-node's start ($name)"
}
stop_node() {
  local s=0
  kill -TERM "$node_pid"
  wait "$node_pid" || s=$?
  [ "$s" = 0 ] || fail "ldm-node exited $s after SIGTERM, expected 0"
}
abs() {
  a=$1
  [ "$a" -ge 0 ] || a=$((-a))
}
# The Move's target_um is an int32, little-endian, then the profile byte (00: optimal) and the
# robust profile's two uncertainty bytes (0 for the other profiles).
move_frame() {
  local x id
  printf -v id '%03X' $(($1 << 5 | 0x04))
  printf -v x '%08X' $(($2 & 0xFFFFFFFF))
  mf="$id#${x:6:2}${x:4:2}${x:2:2}${x:0:2}000000"
}
