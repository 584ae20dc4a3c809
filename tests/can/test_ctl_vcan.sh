#!/usr/bin/env bash
# ldmctl commanding an ldm-node on a (virtual) CAN bus, inside user-mode Linux, one boot:
#   1. move --wait ends at the target (ldmctl status: within 5 um);
#   2. a retarget: a second move sent while the first (the paper's quadruple kind, 4 s) is under
#      way (the heartbeats between the two Move frames in the bus log say so: mid_move), then
#      --wait: it ends at the second target;
#   3. stop while a staged profile plays (its first stage 8 s): it ends at rest, strictly between
#      the start and the profile's target;
#   4. stages --wait: the profile plays and holds (status: the hold's duty);
#   5. estop (exit 0, the heartbeat says fault estop), then a move exits 1 saying "faulted";
#      clear --wait leaves the fault (state safe);
#   6. get / set of a parameter that applies at once (heartbeat_ms) and of one that applies at the
#      next start (duty_limit_pct_x100), save (the params file has them), a last move --wait:
#      the plant itself (--state-out after SIGTERM, taken back to when the bridge went off:
#      plant_at_stop.py) is within 5 um of its target;
#   7. ldm-node killed and started again with the same --params file: get shows the saved values;
#   8. heartbeat and status periods: set status_ms 50 and heartbeat_ms 100, save, start the node
#      again and `ldmctl monitor --duration-s 2 --json`: counts and mean periods of its frames;
# and every line ldmctl printed with --json parses as a JSON object (python3, json.loads).
#
# Usage: uml-run.sh --vcan 1 -- test_ctl_vcan.sh LDM_NODE LDMCTL   (as tests/can/CMakeLists.txt)
#    or: test_ctl_vcan.sh LDM_NODE LDMCTL                            (on the host: runs itself so)
#   Exit status 0 when all pass, 1 on a failure (the reason, ldm-node's stderr, ldmctl's output
#   and the last frames on stderr), uml-run.sh's 124/125 when the harness could not run it.
#
# The node runs a 1 ms tick on an ideal plant (no inductance, back-EMF, friction: the estimate the
# node reports and the plant agree to the micrometre), as in test_node_vcan.sh. The plant is slow
# (w 5.2 rad/s, zeta 1.45, inside the generator's documented 5..500 rad/s, 0..1.5) and the node's
# duty limit is 15.5 % (its params file): a time-optimal move to +-10 mm lasts about 2 s, the
# quadruple and staged profiles of steps 2 and 3 play 4 and 8 s before they hold. ldmctl starting
# in UML takes 0.1 .. 3 s under load, and the default plant's 25 ms moves would be over before a
# second command could be sent. The test does not assume the timing: it checks in the candump
# log that the second command came mid-move. In steps 1..7 the node runs at normal priority and
# nice 10 (setpriv drops CAP_SYS_NICE and CAP_IPC_LOCK): its SCHED_FIFO tick thread, behind under
# load, would otherwise take up to 95 % of UML's one CPU and each ldmctl would take seconds to
# start; in step 8 (periods) it runs at its real-time priority, as in test_node_vcan.sh.
#
# Tolerances: positions within 5 um (the ideal plant and its calibration agree far better; the
# Status rounds to 1 um); mean periods within +-20 % of the period set and counts over 2 s within
# +-40 %, on the node's own time: under UML, with the host's other jobs, the node's tick thread
# drops ticks and its periods, counted in ticks, stretch on the clock (step 8 says how).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd -P)
prog=test_ctl_vcan

# shellcheck source=vcan_lib.sh
. "$here/vcan_lib.sh"
[ $# -eq 2 ] || { echo "usage: $0 LDM_NODE LDMCTL" >&2; exit 2; }
lib_enter 150 "LDM_NODE LDMCTL" "$@"
node_exe=$1
ctl_exe=$2
lib_setup /usr/bin/python3 setpriv nice

cat >"$work/slow.toml" <<'EOF'
# A slow ideal plant: the default's stiffness and gain, mass 0.63 kg (w 5.2 rad/s) and damping
# 9.5 N s/m (zeta 1.45). No inductance, back-EMF or friction.
[plant]
mass_kg = 0.63
damping_ns_per_m = 9.5
inductance_h = 0
back_emf_v_s_per_m = 0
friction_n = 0
EOF
# The duty limit 15.5 %: the plant's rest at the limit is 10.33 mm.
printf 'duty_limit_pct_x100 = 1550\n' >"$work/params.toml"
node_args=(--interface vcan0 --node 1 --plant "$work/slow.toml" --tick-us 1000 --params "$work/params.toml")
node_exe_real=$node_exe
node_exe=$work/ldm-node-nice
printf '#!/bin/sh\nexec setpriv --inh-caps=-sys_nice,-ipc_lock --bounding-set=-sys_nice,-ipc_lock nice -n 10 %q "$@"\n' \
  "$node_exe_real" >"$node_exe"
chmod +x "$node_exe"

# status NAME: ldmctl --json status into NAME.out; sets pos, target, state, fault, done_, duty.
status() {
  ctl "$1" --json status
  expect_rc 0
  jfield "$1" position_um && pos=$v
  jfield "$1" target_um && target=$v
  jfield "$1" state && state=$v
  jfield "$1" fault && fault=$v
  jfield "$1" move_done && done_=$v
  jfield "$1" duty_pct && duty=$v
  [[ $pos =~ ^-?[0-9]+$ && $target =~ ^-?[0-9]+$ && -n $state ]] ||
    fail "ldmctl --json status printed no position, target or state"
}
# mid_move FIRST SECOND PLAY_MS: the command at bus log line SECOND reached the node while the one
# at line FIRST was still playing its first PLAY_MS (node time, before its hold). The heartbeats
# come every 100 ms of the node's time (heartbeat_ms, the default here): with H of them between
# the two lines, less than (H + 1) x 100 ms of node time passed, and when that is less than
# PLAY_MS the second came mid-profile whatever the heartbeats say (one sent just after FIRST may
# still describe the move before it); otherwise the last one before SECOND must say moving.
# Sets between (H) and last_state.
mid_move() {
  local i re='^\([0-9.]+\) vcan0 021#(0[0-3])'
  dump_lines
  between=0
  last_state=none
  for ((i = $1; i < $2 - 1; i++)); do
    if [[ ${dump[i]} =~ $re ]]; then
      between=$((between + 1))
      last_state=${BASH_REMATCH[1]}
    fi
  done
  echo "  $between heartbeats between bus log lines $1 and $2, the last one's state: $last_state (02: moving)"
  [ $(((between + 1) * 100)) -lt "$3" ] || [ "$last_state" = 02 ]
}

# wait_moving FIRST COUNT: until COUNT heartbeats after bus log line FIRST, the last saying moving
# (the profile plays: COUNT - 1 heartbeat periods of it, at least, have passed).
wait_moving() {
  local until=$((SECONDS + 30)) i n
  for (( ; ; )); do
    dump_lines
    n=0
    for ((i = $1; i < ndump; i++)); do
      [[ ${dump[i]} == *" 021#"* ]] || continue
      n=$((n + 1))
      if [ "$n" -ge "$2" ]; then
        [[ ${dump[i]} == *" 021#02"* ]] && return 0
        fail "heartbeat $n after bus log line $1 does not say moving: ${dump[i]}"
      fi
    done
    [ "$SECONDS" -lt "$until" ] || fail "no $2 heartbeats within 30 s after bus log line $1"
    nap 0.05
  done
}
t0=$SECONDS

# ---- 1. move --wait
start_node node1 "${node_args[@]}"
ctl move1 --json --wait --timeout-s 30 move 10
expect_rc 0
jfield move1 "done"
[ "$v" = true ] || fail "move --wait: the JSON answer does not say done"
jfield move1 elapsed_s
elapsed=$v
status status1
abs $((pos - 10000))
echo "figure ctl_move_end_error $a um (limit 5)"
[ "$a" -le 5 ] || fail "after move 10 --wait the node is at $pos um, not 10000 +- 5"
{ [ "$state" = idle ] && [ "$done_" = true ]; } || fail "after move --wait: state $state, move_done $done_ (expected idle, true)"
echo "$prog: 1. move 10 --wait: at $pos um, done in $elapsed s"

# ---- 2. retarget mid-move: a first move that plays for 4 s, the paper's quadruple kind toward
# -10 mm (t1 2 s at the duty limit, t2 one tick back, t3 2 s again, then the hold; the slow,
# overdamped plant goes no further than the limit's rest, -10.33 mm), in the background (no
# --wait: it returns once the node has it); once a heartbeat after it says moving, move 3 --wait.
dump_lines
mark=$ndump
bg_ctl move2a --timeout-s 30 move -10 --profile quadruple --t1-ms 2000 --t2-ms 1 --t3-ms 2000
printf -v mf '024#%s040000' F0D8FFFF # -10000 um, profile 4 (quadruple), no uncertainty
wait_after "$mark" " $mf\$" 30 || fail "the Move to -10 mm ($mf) is not on the bus within 30 s"
first=$found
wait_moving "$first" 2 # under way
ctl move2b --json --wait --timeout-s 30 move 3
expect_rc 0
bg_wait "$bg_pid" move2a 30
expect_rc 0
move_frame 1 3000
find_after "$first" " $mf\$" || fail "no Move to 3 mm ($mf) after the one to -10 mm in the bus log"
second=$found
mid_move "$first" "$second" 4000 ||
  fail "the second move did not land mid-move (bus log lines $first and $second)"
status status2
abs $((pos - 3000))
echo "figure ctl_retarget_end_error $a um (limit 5)"
{ [ "$a" -le 5 ] && [ "$target" = 3000 ]; } || fail "after the retarget the node is at $pos um, target $target (expected 3000 +- 5, 3000)"
echo "$prog: 2. retarget: move 3 sent mid-move (bus log lines $first, $second), ended at $pos um"

# ---- 3. stop mid-profile: from 3 mm, a staged profile toward 10 mm that first plays 9 % (whose
# rest is 6 mm) for 8 s, then holds 15 % (10 mm), in the background; from the fourth heartbeat
# after its last Stages frame (moving), stop --wait: the coil comes to rest where it is, between
# 3 and 6 mm.
start_um=$pos
dump_lines
mark=$ndump
bg_ctl move3 --timeout-s 30 stages 9:8000 15
wait_after "$mark" ' 026#21' 30 || fail "the last Stages frame (026#21..) is not on the bus within 30 s"
first=$found
wait_moving "$first" 4 # 300 ms of it at least: the coil has left 3 mm
ctl stop3 --json --wait --timeout-s 30 stop
expect_rc 0
bg_wait "$bg_pid" move3 30
expect_rc 0
find_after "$first" ' 027#$' || fail "no Stop frame (027#) after the Move in the bus log"
second=$found
mid_move "$first" "$second" 8000 || fail "the Stop did not land mid-profile (bus log lines $first, $second)"
status status3
# Strictly between the start and the target, beyond the 5 um tolerance of the start; no further
# than the first stage's rest (6 mm).
echo "figure ctl_stop_position $pos um (limit $((start_um + 5))..6000)"
{ [ "$pos" -gt $((start_um + 5)) ] && [ "$pos" -le 6000 ]; } ||
  fail "stopped at $pos um: not between the start $start_um um and the first stage's rest 6000 um (target 10000)"
abs $((pos - target))
[ "$a" -le 5 ] || fail "after stop the node is at $pos um but its target is $target um (not at rest there)"
{ [ "$state" = idle ] && [ "$done_" = true ]; } || fail "after stop --wait: state $state, move_done $done_"
echo "$prog: 3. stop mid-profile: at rest at $pos um (start $start_um, the profile's target 10000)"

# ---- 4. stages --wait: 12 % for 300 ms, then hold 7.5 %
ctl stages4 --json --wait --timeout-s 30 stages 12:300 7.5
expect_rc 0
jfield stages4 "done"
[ "$v" = true ] || fail "stages --wait: the JSON answer does not say done"
jfield stages4 stages
[ "$v" = 2 ] || fail "stages --wait: the JSON answer says $v stages, not 2"
status status4
[ "$duty" = 7.5 ] || fail "after stages the duty is $duty %, not the hold's 7.5 %"
echo "$prog: 4. stages 12:300 7.5 --wait: done, holding $duty %"

# ---- 5. estop, a refused move, clear
ctl estop5 --wait estop
expect_rc 0
grep -q 'state=fault fault=estop' "$work/estop5.out" || fail "estop --wait does not report state=fault fault=estop"
ctl move5 move 3
expect_rc 1
grep -q 'faulted' "$work/move5.err" || fail "the move after estop did not say 'faulted' on stderr"
ctl move5j --json move 3
expect_rc 1
jfield move5j reason
[ "$v" = faulted ] || fail "--json move after estop: reason '$v', not faulted"
jfield move5j ok
[ "$v" = false ] || fail "--json move after estop: ok is '$v', not false"
ctl clear5 --json --wait clear
expect_rc 0
status status5
{ [ "$state" = safe ] && [ "$fault" = none ]; } || fail "after clear: state $state, fault $fault (expected safe, none)"
echo "$prog: 5. estop (exit 0), move refused (exit 1, faulted), clear: state safe"

# ---- 6. get, set, save, and a last move checked on the plant itself
ctl get6 --json get heartbeat_ms
expect_rc 0
jfield get6 value
[ "$v" = 100 ] || fail "get heartbeat_ms: '$v', expected the default 100"
ctl set6 --json set heartbeat_ms 80
expect_rc 0
jfield set6 value
[ "$v" = 80 ] || fail "set heartbeat_ms 80: answered '$v'"
jfield set6 applies_now
[ "$v" = true ] || fail "set heartbeat_ms 80: applies_now is '$v', not true"
ctl set6b set duty_limit_pct_x100 1540
expect_rc 0
grep -q 'duty_limit_pct_x100 = 1540 0.01% (stored; takes effect at the next start' "$work/set6b.out" ||
  fail "set duty_limit_pct_x100 1540: not 'stored; takes effect at the next start'"
ctl get6b get heartbeat_ms
expect_rc 0
grep -qx 'node 1 heartbeat_ms = 80 ms' "$work/get6b.out" || fail "get heartbeat_ms after set: not 80 ms"
ctl save6 --json save
expect_rc 0
jfield save6 saved
[ "$v" = true ] || fail "save: the JSON answer does not say saved"
{ grep -q '^heartbeat_ms = 80\b' "$work/params.toml" && grep -q '^duty_limit_pct_x100 = 1540\b' "$work/params.toml"; } ||
  fail "the params file does not have heartbeat_ms = 80 and duty_limit_pct_x100 = 1540 after save"
ctl move6 --json --wait --timeout-s 30 move 10
expect_rc 0
status status6
stop_node
# The plant when the stop turned the bridge off (plant_at_stop.py: the ticks ldm-node may run with
# the bridge off before its tick thread stops, taken back).
/usr/bin/python3 -B "$here/plant_at_stop.py" "$work/node1.json" 0.63 9.5 17.028629 >"$work/at_stop" ||
  fail "plant_at_stop.py failed"
read -r x0_m free_ticks x_m _ <"$work/at_stop"
err=$(awk -v x="$x0_m" 'BEGIN { e = x * 1e6 - 10000; if (e < 0) e = -e; printf "%.3f", e }')
echo "figure ctl_move_plant_error $err um (limit 5)"
awk -v e="$err" 'BEGIN { exit !(e <= 5) }' ||
  fail "the plant was at $x0_m m when the bridge went off ($x_m m at exit, $free_ticks ticks later), not 10 mm +- 5 um"
echo "$prog: 6. get/set/save; move 10 --wait: the plant at $x0_m m ($free_ticks ticks free at the stop; the node's status said $pos um)"

# ---- 7. restart with the same params file: the saved values
start_node node2 "${node_args[@]}"
grep -q 'limit 15.40 %, heartbeat 80 ms' "$work/node2.out" || fail "the restarted node does not start with limit 15.40 %, heartbeat 80 ms"
ctl get7 --json get heartbeat_ms
expect_rc 0
jfield get7 value
[ "$v" = 80 ] || fail "after the restart get heartbeat_ms says '$v', not the saved 80"
ctl get7b --json get duty_limit_pct_x100
expect_rc 0
jfield get7b value
[ "$v" = 1540 ] || fail "after the restart get duty_limit_pct_x100 says '$v', not the saved 1540"
echo "$prog: 7. restarted with the same --params: heartbeat_ms 80, duty_limit_pct_x100 1540"

# ---- 8. periods: status every 50 ms, heartbeat every 100 ms (set and saved), then a node started
# for this alone (at its real-time priority) and two seconds of monitor --json.
ctl set8a --json set status_ms 50
expect_rc 0
ctl set8b --json set heartbeat_ms 100
expect_rc 0
ctl save8 --json save
expect_rc 0
stop_node
# This node runs as test_node_vcan.sh runs it, its tick thread at SCHED_FIFO: it drops ticks
# only when the host holds UML back, evenly over its run, so that its ticks run over the whole
# run give its pace during the monitor's two seconds too.
node_exe=$node_exe_real start_node node3 "${node_args[@]}"
ctl monitor8 --json monitor --duration-s 2
expect_rc 0
stop_node
# One python3 for the rest (it takes a second to start here): node 1's heartbeats and statuses
# in the monitor's output, counted, and their mean period from the first to the last (t_s); then
# every line of every --json run parsed as a JSON object.
# The node counts its periods in ticks, and under load in UML its tick thread drops ticks (it
# runs run of run + dropped grid ticks: node3.json), which stretches every period on the clock
# by (run + dropped) / run. Checked: the mean period on the node's own time (the clock's times
# run / (run + dropped)) within +-20 % of the period set, and the count within +-40 % of what the
# node's own time holds (2 s x run / (run + dropped) / period); printed as well: the mean on the
# clock (limit none).
/usr/bin/python3 - "$work/monitor8.out" "$work/node3.json" "${json_outs[@]}" <<'PY' || fail "periods or --json output (above)"
import json, sys
ok = True
ticks = json.load(open(sys.argv[2]))["ticks"]
pace = ticks["run"] / (ticks["run"] + ticks["dropped"])  # node time per clock time
print(f"  node3: {ticks['run']} ticks run, {ticks['dropped']} dropped: its time runs at {pace:.3f} of the clock")
t = {"Heartbeat": [], "Status": []}
for line in open(sys.argv[1]):
    j = json.loads(line)
    if j.get("node") == 1 and j.get("message") in t and not j.get("remote"):
        t[j["message"]].append(j["t_s"])
for name, period_ms in (("Heartbeat", 100), ("Status", 50)):
    ts = t[name]
    n = len(ts)
    expect = 2000 * pace / period_ms
    print(f"figure ctl_monitor_{name.lower()}_count {n} frames (limit {expect * 0.6:.1f}..{expect * 1.4:.1f})")
    ok &= expect * 0.6 <= n <= expect * 1.4
    mean = (ts[-1] - ts[0]) / (n - 1) * 1000 if n >= 2 else float("nan")
    print(f"figure ctl_monitor_{name.lower()}_period_mean_clock {mean:.1f} ms (limit none)")
    print(f"figure ctl_monitor_{name.lower()}_period_mean_node_time {mean * pace:.1f} ms "
          f"(limit {period_ms * 0.8:.0f}..{period_ms * 1.2:.0f})")
    ok &= period_ms * 0.8 <= mean * pace <= period_ms * 1.2
n = 0
for path in sys.argv[3:]:
    lines = open(path).read().splitlines()
    if not lines:
        print(f"FAIL {path}: ldmctl --json printed nothing")
        ok = False
    for i, line in enumerate(lines, 1):
        try:
            if not isinstance(json.loads(line), dict):
                raise ValueError("not a JSON object")
            n += 1
        except ValueError as e:
            print(f"FAIL {path}:{i}: {e}: {line[:120]}")
            ok = False
print(f"figure ctl_json_lines_parsed {n} lines (limit >= 60)")
ok &= n >= 60
sys.exit(0 if ok else 1)
PY
echo "$prog: 8. monitor --json 2 s: heartbeat and status periods within +-20 % (node time), counts within +-40 %; --json lines parse"
echo "$prog: all passed in $((SECONDS - t0)) s (after the boot)"
