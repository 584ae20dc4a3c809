#!/usr/bin/env bash
# Sixteen ldm-node processes (nodes 1..16, each its own plant) on one (virtual) CAN bus, inside
# user-mode Linux, commanded together by ldmctl:
#   1. every node starts (its heartbeat on its own id);
#   2. the 16 moves are sent at once (16 `ldmctl --node N move T_N` in parallel, without --wait),
#      then each node's heartbeat says "idle, move done" (in the bus log, after its Move), and
#      `ldmctl scan` lists the 16 nodes, idle with their move done;
#   3. after SIGTERM, every plant (--state-out, taken back to when the bridge went off:
#      plant_at_stop.py) is within 5 um of its target, and the bus log
#      (candump -L over the whole run) against each node's own counts (bus16_check.py): no frame
#      lost either way (frames_sent all in the log, every frame for it received), heartbeat seq
#      continuous from 0, every GetParam and remote Status answered, no Error frame; the bus load
#      for a 500 kbit/s bus, each frame's bits counted with its stuff bits.
#
# Usage: uml-run.sh --vcan 1 -- test_bus16_vcan.sh LDM_NODE LDMCTL   (as tests/can/CMakeLists.txt)
#    or: test_bus16_vcan.sh LDM_NODE LDMCTL                            (on the host: runs itself so)
#
# Plants: the default plant's ideal model with the moving mass 6 g + 1 g x (N - 1), 6 .. 21 g
# (w 53.3 .. 28.5 rad/s, zeta 1.02 .. 0.55, inside the generator's documented 5..500 rad/s, 0..1.5;
# the calibration each node derives from its own plant). Targets (N - 8.5) mm, -7.5 .. 7.5 mm.
# Ticks: 1 ms, the longest ldm-node takes (--tick-us 20..1000, the protocol's tick_us range): 16
# nodes cannot run a longer tick to spare UML's one CPU, and at 1 ms they need more than all of it
# (each node's tick thread and main loop wake every millisecond, and a system call or a switch
# between processes is slow in UML). Their tick threads would take SCHED_FIFO (the test is root in
# UML) and, always behind, hold 95 % of the CPU (the kernel's RT throttling), starving the nodes'
# main loops, ldmctl and candump: the nodes run at normal priority here, at nice 10, without
# locking their memory (setpriv drops CAP_SYS_NICE and CAP_IPC_LOCK; each says "running without
# real-time guarantees"; mlockall makes a start in UML take seconds more). They fall
# behind and drop ticks (printed per node). A dropped tick is run by neither the plant nor the
# application, so the moves still end on target, later in wall time; the checks count frames and
# positions, not times, and the nodes' periodic frames come slower than on a real bus: the load is
# also given per second of the nodes' own time (ticks run).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd -P)
prog=test_bus16_vcan
nodes=16

if [ "${LDM_UML:-}" != 1 ]; then
  [ $# -eq 2 ] || { echo "usage: $0 LDM_NODE LDMCTL" >&2; exit 2; }
  node_exe=$(readlink -f "$1")
  ctl_exe=$(readlink -f "$2")
  [ -x "$node_exe" ] || { echo "$prog: $1 is not an executable" >&2; exit 2; }
  [ -x "$ctl_exe" ] || { echo "$prog: $2 is not an executable" >&2; exit 2; }
  exec "$here/uml-run.sh" --vcan 1 --timeout 140 -- "$here/test_bus16_vcan.sh" "$node_exe" "$ctl_exe"
fi

[ $# -eq 2 ] || { echo "usage: $0 LDM_NODE LDMCTL" >&2; exit 1; }
node_exe=$1
ctl_exe=$2
for exe in "$node_exe" "$ctl_exe"; do
  [ -x "$exe" ] || { echo "$prog: FAIL: $exe is not an executable (not built?)" >&2; exit 1; }
done
[ -f "$here/bus16_check.py" ] || { echo "$prog: FAIL: no $here/bus16_check.py" >&2; exit 1; }
# The bus log: a 4 MiB socket buffer, and candump's own drops reported (DROPCOUNT lines).
dump_opts=(-r 4194304 -d)
# shellcheck source=vcan_lib.sh
. "$here/vcan_lib.sh"
lib_setup /usr/bin/python3 setpriv nice
t0=$SECONDS

# scan_new: the bus log's lines since the last call, into the array new (pos: lines read so far).
pos=0
scan_new() {
  mapfile -t -s "$pos" new <"$work/dump"
  pos=$((pos + ${#new[@]}))
}
re_frame='^\([0-9.]+\) vcan0 ([0-9A-F]{3})#([0-9A-F]*)$'

node_pids=()
targets=()
masses=()
for ((n = 1; n <= nodes; n++)); do
  mass_g=$((5 + n))
  printf -v mass '0.%03d' "$mass_g"
  masses+=("$mass")
  cat >"$work/plant$n.toml" <<EOF
# The default plant's ideal model, moving mass $mass_g g.
[plant]
mass_kg = $mass
inductance_h = 0
back_emf_v_s_per_m = 0
friction_n = 0
EOF
  targets+=($((n * 1000 - 8500)))
  # Normal priority, no memory lock (setpriv), and nice 10: ldmctl, candump and this script,
  # mostly waiting, get the CPU at once when they need it.
  setpriv --inh-caps=-sys_nice,-ipc_lock --bounding-set=-sys_nice,-ipc_lock nice -n 10 \
    "$node_exe" --interface vcan0 --node "$n" --plant "$work/plant$n.toml" --tick-us 1000 --quiet \
    --duration-s 300 --state-out "$work/node$n.json" >"$work/node$n.out" 2>"$work/node$n.err" &
  node_pids+=("$!")
  pids+=("$!")
done
# ---- 1. every node's heartbeat (id N << 5 | 1)
declare -A up=()
until=$((SECONDS + 60))
while [ "${#up[@]}" -lt "$nodes" ]; do
  [ "$SECONDS" -lt "$until" ] || fail "only ${#up[@]} of $nodes nodes sent a heartbeat within 60 s (up: ${!up[*]})"
  nap 0.2
  scan_new
  for l in "${new[@]}"; do
    [[ $l =~ $re_frame ]] || continue
    id=$((16#${BASH_REMATCH[1]}))
    ((id & 0x1F)) || continue
    [ $((id & 0x1F)) = 1 ] && up[$((id >> 5))]=1
  done
done
echo "$prog: 1. $nodes nodes up (a heartbeat from each) after $((SECONDS - t0)) s"

# ---- 2. the moves, together
t_move=$SECONDS
scan_new
move_pids=()
for ((n = 1; n <= nodes; n++)); do
  t=${targets[n - 1]} sign=""
  [ "$t" -ge 0 ] || { sign=-; t=$((-t)); }
  printf -v mm '%s%d.%03d' "$sign" $((t / 1000)) $((t % 1000))
  "$ctl_exe" --interface vcan0 --node "$n" --timeout-s 60 move "$mm" >"$work/move$n.out" 2>"$work/move$n.err" &
  move_pids+=("$!")
  pids+=("$!")
done
# Each node's heartbeat "idle, move done" after its Move frame (the nodes start safe, move_done 0).
declare -A moved=() arrived=()
until=$((SECONDS + 90))
while [ "${#arrived[@]}" -lt "$nodes" ]; do
  [ "$SECONDS" -lt "$until" ] ||
    fail "only ${#arrived[@]} of $nodes nodes said 'idle, move done' within 90 s of the moves (moved: ${!moved[*]}; arrived: ${!arrived[*]})"
  nap 0.2
  scan_new
  for l in "${new[@]}"; do
    [[ $l =~ $re_frame ]] || continue
    id=$((16#${BASH_REMATCH[1]}))
    data=${BASH_REMATCH[2]}
    n=$((id >> 5))
    case $((id & 0x1F)) in
      4) moved[$n]=1 ;;
      1) [[ -n ${moved[$n]:-} && $data == 010001* ]] && arrived[$n]=1 ;;
    esac
  done
done
echo "$prog: 2. every node's heartbeat says idle, move done, $((SECONDS - t_move)) s after the moves were started together"
for ((n = 1; n <= nodes; n++)); do
  s=0
  wait "${move_pids[n - 1]}" || s=$?
  [ "$s" = 0 ] || { last_ctl=move$n; fail "ldmctl --node $n move exited $s"; }
  grep -q ': accepted$' "$work/move$n.out" || { last_ctl=move$n; fail "ldmctl --node $n move: not accepted"; }
done
echo "$prog: 2. the $nodes ldmctl moves exited 0 (accepted)"
ctl_node=none ctl scan2 --json --timeout-s 30 scan --timeout-ms 3000
expect_rc 0
mapfile -t scan <"$work/scan2.out"
idle=0
for l in "${scan[@]}"; do [[ $l == *'"move_done":true'*'"state":"idle"'* ]] && idle=$((idle + 1)); done
[ "$idle" = "$nodes" ] || fail "ldmctl scan lists $idle nodes idle with their move done, not $nodes"
echo "$prog: 2. ldmctl scan: $idle nodes idle, move done"

# ---- 3. stop every node, then the bus log against their counts
for ((n = 1; n <= nodes; n++)); do kill -TERM "${node_pids[n - 1]}"; done
for ((n = 1; n <= nodes; n++)); do
  s=0
  wait "${node_pids[n - 1]}" || s=$?
  [ "$s" = 0 ] || fail "ldm-node --node $n exited $s after SIGTERM, expected 0"
done
nap 0.5 # the last frames into the log
kill "$dump_pid"
wait "$dump_pid" 2>/dev/null || true
targets_csv=$(IFS=,; echo "${targets[*]}")
masses_csv=$(IFS=,; echo "${masses[*]}")
/usr/bin/python3 -B "$here/bus16_check.py" "$work/dump" "$work" "$nodes" "$targets_csv" "$masses_csv" >"$work/check.out" ||
  { cat "$work/check.out"; fail "the bus log or a node's counts (above)"; }
cat "$work/check.out"
echo "$prog: 3. no frame lost, every request answered, every plant on target"
echo "$prog: all passed in $((SECONDS - t0)) s (after the boot)"
