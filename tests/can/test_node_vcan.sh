#!/usr/bin/env bash
# ldm-node on a (virtual) CAN bus, inside user-mode Linux (this machine's kernel has no CAN):
#   1. a Move sent with cansend moves the plant to 5 mm (within 5 um, --state-out), heartbeats
#      (id 0x021) arrive and end up "idle, move done", SaveParams writes the params file, and
#      SIGTERM stops the node with its summary line and status 0;
#   2. nothing moves for a Move to another node, an extended-id frame, a Move on the broadcast
#      id and a target the limit cannot hold; the last two are answered by Error frames (0x023);
#      SIGINT stops it as SIGTERM does;
#   3. error frames as a controller sends them (injected on the vcan): error passive is reported;
#      bus-off trips the node (bridge off, fault bus_off) and it runs on, and once a frame flows
#      again its heartbeats say "fault, bus_off";
#   4. --duration-s: it stops by itself, status 0;
#   5. the interface deleted under the node: exit 1, "interface gone; bridge off (fault bus_off)".
#
# Usage: uml-run.sh --vcan 1 -- test_node_vcan.sh LDM_NODE   (as tests/can/CMakeLists.txt runs it)
#    or: test_node_vcan.sh LDM_NODE                            (on the host: runs itself that way)
#   Inside UML (LDM_UML=1) it runs the scenarios, in one boot, on vcan0 (deleted by the last).
#   LDM_NODE: an absolute path (the guest sees the host's files at the same paths). Exit status 0
#   when all pass, 1 on a failure (the reason, the node's stderr and the last frames on stderr),
#   uml-run.sh's 124/125 when the harness could not run it. Needs can-utils (cansend, candump).
#
# The node runs a 1 ms tick here: in user-mode Linux every system call costs about 100 us, and a
# tick makes a few (the sleep, the clock), so a 100 us tick cannot keep up (ldm-node says so and
# drops ticks) while a 1 ms tick runs with a few per cent late. The plant is the default plant's
# ideal model: the full model's Coulomb friction may hold the coil up to 0.12 mm from its rest
# point, beyond the 5 um this checks.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd -P)
prog=test_node_vcan

if [ "${LDM_UML:-}" != 1 ]; then
  [ $# -eq 1 ] || { echo "usage: $0 LDM_NODE" >&2; exit 2; }
  node_exe=$(readlink -f "$1")
  [ -x "$node_exe" ] || { echo "$prog: $1 is not an executable" >&2; exit 2; }
  exec "$here/uml-run.sh" --vcan 1 --timeout 150 -- "$here/test_node_vcan.sh" "$node_exe"
fi

node_exe=$1
for tool in cansend candump ip; do
  command -v "$tool" >/dev/null || { echo "$prog: $tool not found: install can-utils / iproute2" >&2; exit 1; }
done
work=$(mktemp -d /tmp/ldm-node-vcan.XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

fail() {
  echo "$prog: FAIL: $*" >&2
  for f in "$work"/err*; do [ -s "$f" ] && sed "s|^|  ${f##*/}: |" "$f" >&2; done
  for f in "$work"/dump*; do [ -s "$f" ] && tail -n 8 "$f" | sed "s|^|  ${f##*/}: |" >&2; done
  exit 1
}
# wait_for FILE REGEX SECONDS: until a line of FILE matches.
wait_for() {
  local until=$((SECONDS + $3))
  until grep -Eq "$2" "$1" 2>/dev/null; do
    [ "$SECONDS" -lt "$until" ] || return 1
    sleep 0.05
  done
}
# json FILE KEY: the first value of KEY in ldm-node's --state-out (keys sorted: "app" before
# "app_at_exit").
json() { sed -n "s/^ *\"$2\": \(.*\)$/\1/p" "$1" | head -n 1 | sed 's/,$//; s/^"//; s/"$//'; }
start_dump() { # start_dump FILE
  candump -L vcan0 >"$1" &
  dump_pid=$!
  pids+=("$dump_pid")
}
stop_dump() { kill "$dump_pid" 2>/dev/null || true; wait "$dump_pid" 2>/dev/null || true; }

cat >"$work/ideal.toml" <<'EOF'
# The default plant's ideal model.
[plant]
inductance_h = 0
back_emf_v_s_per_m = 0
friction_n = 0
EOF
common=(--interface vcan0 --node 1 --plant "$work/ideal.toml" --tick-us 1000)

# ---- 1. a move, heartbeats, SaveParams, SIGTERM
start_dump "$work/dump1"
"$node_exe" "${common[@]}" --params "$work/params.toml" --duration-s 60 --state-out "$work/state1.json" \
  >"$work/out1" 2>"$work/err1" &
node_pid=$!
pids+=("$node_pid")
wait_for "$work/dump1" ' 021#' 20 || fail "no heartbeat (021#) within 20 s of the start"
cansend vcan0 024#88130000000000 # Move node 1 to 5000 um, profile optimal (7 bytes)
# Heartbeat: state 1 (idle), fault 0, move_done 1.
wait_for "$work/dump1" ' 021#010001' 20 || fail "no heartbeat 'idle, move done' within 20 s of the Move"
cansend vcan0 02C# # SaveParams
wait_for "$work/dump1" ' 02B#000000000000' 20 || fail "SaveParams not acknowledged (ParamValue param 0)"
kill -TERM "$node_pid"
status=0
wait "$node_pid" || status=$?
stop_dump
[ "$status" = 0 ] || fail "scenario 1: ldm-node exited $status after SIGTERM, expected 0"
grep -q '^ldm-node: node 1 on vcan0, tick 1000 us' "$work/out1" || fail "no start line on stdout"
grep -q '^ldm-node: stopped (SIGTERM): ' "$work/err1" || fail "no summary line after SIGTERM"
[ -s "$work/state1.json" ] || fail "no --state-out file"
x_m=$(json "$work/state1.json" x_m)
error_um=$(awk -v x="$x_m" 'BEGIN { e = (x - 0.005) * 1e6; if (e < 0) e = -e; printf "%.3f", e }')
echo "figure node_vcan_move_end_error $error_um um (limit 5)"
awk -v e="$error_um" 'BEGIN { exit !(e <= 5) }' || fail "the plant ended at $x_m m, not 5 mm +- 5 um"
[ "$(json "$work/state1.json" move_done)" = true ] || fail "the app's move_done is not true at the stop"
[ "$(json "$work/state1.json" fault)" = none ] || fail "the app had a fault before the stop"
heartbeats=$(grep -c ' 021#' "$work/dump1" || true)
echo "figure node_vcan_heartbeats $heartbeats frames (limit >= 3)"
[ "$heartbeats" -ge 3 ] || fail "only $heartbeats heartbeats"
grep -q '^node_id = 1$' "$work/params.toml" 2>/dev/null || fail "SaveParams did not write node_id = 1 to the params file"
[ ! -e "$work/params.toml.tmp" ] || fail "SaveParams left params.toml.tmp behind"
echo "$prog: 1. moved to $x_m m, $heartbeats heartbeats, params saved; $(sed -n 's/^ldm-node: stopped (SIGTERM): //p' "$work/err1" | cut -d';' -f1)"

# ---- 2. nothing moves
start_dump "$work/dump2"
"$node_exe" "${common[@]}" --quiet --duration-s 60 --state-out "$work/state2.json" >"$work/out2" 2>"$work/err2" &
node_pid=$!
pids+=("$node_pid")
wait_for "$work/dump2" ' 021#' 20 || fail "no heartbeat (021#) within 20 s of the start (scenario 2)"
cansend vcan0 044#88130000000000      # Move for node 2: the kernel's filter keeps it from node 1
cansend vcan0 00000024#88130000000000 # the same id as a 29-bit frame: not passed either
cansend vcan0 004#88130000000000      # Move on the broadcast id: Error reason 11 (not_broadcast)
cansend vcan0 024#60EA0000000000      # Move to 60 mm: beyond the limit's hold, Error reason 4
wait_for "$work/dump2" ' 023#040B' 20 || fail "no Error (not_broadcast) for a broadcast Move"
wait_for "$work/dump2" ' 023#0404' 20 || fail "no Error (not_holdable) for a Move to 60 mm"
sleep 0.5 # time to plan and play, had anything been taken
kill -INT "$node_pid"
status=0
wait "$node_pid" || status=$?
stop_dump
[ "$status" = 0 ] || fail "scenario 2: ldm-node exited $status after SIGINT, expected 0"
grep -q '^ldm-node: stopped (SIGINT): ' "$work/err2" || fail "no summary line after SIGINT"
[ ! -s "$work/out2" ] || fail "--quiet printed on stdout"
x_m=$(json "$work/state2.json" x_m)
[ "$(json "$work/state2.json" plans)" = 0 ] || fail "a refused or foreign command was planned"
awk -v x="$x_m" 'BEGIN { exit !(x == 0) }' || fail "the plant moved to $x_m m on commands that were refused"
received=$(json "$work/state2.json" frames_received)
[ "$received" = 2 ] || fail "node 1 received $received frames, expected 2 (the broadcast Move and its own)"
echo "$prog: 2. nothing moved (x $x_m m), 2 of 4 frames passed the filters, both answered by Error frames"

# ---- 3. error passive, bus-off (error frames injected on the vcan, as a controller sends them)
start_dump "$work/dump3"
"$node_exe" "${common[@]}" --quiet --duration-s 60 --state-out "$work/state3.json" >"$work/out3" 2>"$work/err3" &
node_pid=$!
pids+=("$node_pid")
wait_for "$work/dump3" ' 021#' 20 || fail "no heartbeat (021#) within 20 s of the start (scenario 3)"
cansend vcan0 024#88130000000000
wait_for "$work/dump3" ' 021#010001' 20 || fail "no heartbeat 'idle, move done' (scenario 3)"
cansend vcan0 20000004#0010000000000000 # CAN_ERR_CRTL, RX passive
wait_for "$work/err3" '^ldm-node: vcan0: error passive$' 20 || fail "error passive not seen"
cansend vcan0 20000040#0000000000000000 # CAN_ERR_BUSOFF
wait_for "$work/err3" '^ldm-node: vcan0: bus-off; bridge off \(fault bus_off\), running on$' 20 ||
  fail "bus-off not seen"
sleep 0.5
cansend vcan0 029#0900 # GetParam node_id: a frame flows, the bus works again
# Heartbeat: state 3 (fault), fault 7 (bus_off): those queued while the bus was off go first.
wait_for "$work/dump3" ' 021#0307' 20 || fail "no heartbeat 'fault bus_off' once frames flowed again"
# (The first GetParam's answer may have been dropped: the node's transmit queue fills up with
# heartbeats while the bus is off. Asked again, it answers.)
cansend vcan0 029#0900
wait_for "$work/dump3" ' 02B#090001000000' 20 || fail "no ParamValue once the bus works again"
kill -TERM "$node_pid"
status=0
wait "$node_pid" || status=$?
stop_dump
[ "$status" = 0 ] || fail "scenario 3: ldm-node exited $status after SIGTERM, expected 0"
[ "$(json "$work/state3.json" fault)" = bus_off ] || fail "the app's fault is not bus_off"
grep -q '^ldm-node: vcan0: error active$' "$work/err3" || fail "the return to error active was not reported"
echo "$prog: 3. error passive, bus-off: bridge off (fault bus_off), running on; heartbeats again once frames flowed"

# ---- 4. --duration-s: the node stops by itself, status 0
status=0
"$node_exe" "${common[@]}" --quiet --duration-s 1 >"$work/out4" 2>"$work/err4" || status=$?
[ "$status" = 0 ] || fail "scenario 4: ldm-node exited $status at the end of --duration-s 1, expected 0"
grep -q '^ldm-node: stopped (duration): ' "$work/err4" || fail "no summary line after --duration-s"
echo "$prog: 4. --duration-s 1: stopped by itself, status 0"

# ---- 5. the interface vanishes
start_dump "$work/dump5"
"$node_exe" "${common[@]}" --quiet --duration-s 60 >"$work/out5" 2>"$work/err5" &
node_pid=$!
pids+=("$node_pid")
wait_for "$work/dump5" ' 021#' 20 || fail "no heartbeat (021#) within 20 s of the start (scenario 5)"
stop_dump
ip link del dev vcan0
status=0
wait "$node_pid" || status=$?
[ "$status" = 1 ] || fail "scenario 5: ldm-node exited $status when the interface went, expected 1"
grep -qx 'ldm-node: vcan0: interface gone; bridge off (fault bus_off)' "$work/err5" ||
  fail "no 'interface gone; bridge off (fault bus_off)' line"
echo "$prog: 5. interface deleted: exit 1, bridge off (fault bus_off)"
echo "$prog: all passed"
