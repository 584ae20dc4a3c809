#!/usr/bin/env bash
# ldmd and the Unix frame socket on this host, without GPIO (the real gpiochip tests run in QEMU:
# tests/gpio/): ldmctl --socket against ldm-node --socket (a move to 3 mm on the ideal plant),
# ldmd with an in1_in2 bridge on two PWM channels of a directory tree shaped like
# /sys/class/pwm (no kernel PWM simulator exists: the tree's files are plain files, which record
# what ldmd writes), commanded through its socket (the robust profile among its moves); its errors: a malformed configuration (exit 2,
# one line with the file and line), a GPIO chip that does not exist (exit 1, one line naming it:
# this machine has no GPIO chip at all), a PWM channel whose export never appears, a second
# daemon on the same socket.
# Usage: test_ldmd_host.sh LDMD LDMCTL LDM_NODE
set -euo pipefail
prog=test_ldmd_host
[ $# -eq 3 ] || { echo "usage: $0 LDMD LDMCTL LDM_NODE" >&2; exit 2; }
ldmd=$1 ldmctl=$2 node=$3
for exe in "$ldmd" "$ldmctl" "$node"; do [ -x "$exe" ] || { echo "$prog: FAIL: $exe is not an executable" >&2; exit 1; }; done

work=$(mktemp -d "${TMPDIR:-/tmp}/ldm-$prog.XXXXXX")
pids=()
cleanup() {
  local p
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
fail() {
  local f
  echo "$prog: FAIL: $*" >&2
  for f in "$work"/*.err "$work"/*.out; do [ -s "$f" ] && tail -n 8 "$f" | sed "s|^|  ${f##*/}: |" >&2; done
  exit 1
}
wait_socket() { # wait_socket PATH PID: until the daemon listens (or it died)
  local until=$((SECONDS + 20))
  until [ -S "$1" ]; do
    kill -0 "$2" 2>/dev/null || fail "the daemon exited before listening on $1"
    [ "$SECONDS" -lt "$until" ] || fail "no socket $1 within 20 s"
    sleep 0.05
  done
}
first_line() { head -n 1 "$1"; } # the tree's files are plain: a shorter write leaves the old tail

# ---- 1. ldmctl --socket against ldm-node --socket
cat >"$work/ideal.toml" <<'EOF'
[plant]
inductance_h = 0
back_emf_v_s_per_m = 0
friction_n = 0
EOF
"$node" --socket "$work/node.sock" --node 1 --plant "$work/ideal.toml" --tick-us 1000 --duration-s 60 \
  --state-out "$work/node.json" --quiet >"$work/node.out" 2>"$work/node.err" &
node_pid=$!
pids+=("$node_pid")
wait_socket "$work/node.sock" "$node_pid"
"$ldmctl" --socket "$work/node.sock" move 3 --wait >"$work/ctl1.out" 2>"$work/ctl1.err" || fail "ldmctl move over the socket failed"
"$ldmctl" --socket "$work/node.sock" status --json >"$work/ctl2.out" 2>"$work/ctl2.err" || fail "ldmctl status failed"
grep -q '"state":"idle"' "$work/ctl2.out" || fail "status over the socket is not idle: $(cat "$work/ctl2.out")"
kill -TERM "$node_pid"
s=0
wait "$node_pid" || s=$?
[ "$s" = 0 ] || fail "ldm-node exited $s after SIGTERM"
x_m=$(sed -n 's/.*"x_m": *\([-0-9.eE+]*\).*/\1/p' "$work/node.json" | head -n 1)
[ -n "$x_m" ] || fail "no plant x_m in ldm-node's --state-out"
error_um=$(awk -v x="$x_m" 'BEGIN { e = (x - 0.003) * 1e6; if (e < 0) e = -e; printf "%.2f", e }')
echo "figure socket_move_end_error $error_um um (limit 5)"
awk -v e="$error_um" 'BEGIN { exit !(e <= 5) }' || fail "the plant ended at $x_m m, not 3 mm +- 5 um"
grep -q 'frames received [1-9]' "$work/node.err" || fail "ldm-node counted no frames received"
echo "ok 1: ldmctl --socket moved ldm-node --socket's plant to 3 mm"

"$ldmctl" --socket "$work/node.sock" status >"$work/ctl3.out" 2>"$work/ctl3.err" && fail "ldmctl reached a stopped daemon"
grep -q "is the daemon running" "$work/ctl3.err" || fail "ldmctl's message for a missing socket: $(cat "$work/ctl3.err")"
echo "ok 2: ldmctl --socket with no daemon: $(head -n 1 "$work/ctl3.err")"

# ---- 3. ldmd, in1_in2 on a PWM tree, commanded through its socket
pwm=$work/pwm
mkdir -p "$pwm/pwmchip0"
echo 2 >"$pwm/pwmchip0/npwm"
: >"$pwm/pwmchip0/export"
: >"$pwm/pwmchip0/unexport"
for ch in 0 1; do
  mkdir "$pwm/pwmchip0/pwm$ch"
  for f in period duty_cycle enable; do echo 0 >"$pwm/pwmchip0/pwm$ch/$f"; done
  echo inversed >"$pwm/pwmchip0/pwm$ch/polarity"
done
cat >"$work/ldmd.toml" <<EOF
consumer = "ldmd-test"
[bridge]
style = "in1_in2"
decay = "slow"
in1 = { kind = "sysfs", chip = "pwmchip0", channel = 0, period_ns = 40000 }
in2 = { kind = "sysfs", chip = 0, channel = 1, period_ns = 40000 }
pwm_root = "$pwm"
[tick]
us = 1000
priority = 0
[socket]
path = "$work/ldmd.sock"
[params]
file = "$work/params.toml"
EOF
"$ldmd" --config "$work/ldmd.toml" --check >"$work/check.out" 2>"$work/check.err" || fail "ldmd --check failed"
grep -q "IN1: kernel PWM pwmchip0 channel 0" "$work/check.out" || fail "--check does not describe IN1"
grep -q "warning: a kernel PWM keeps its last duty" "$work/check.out" || fail "--check does not warn of a PWM without an enable line"
[ "$(first_line "$pwm/pwmchip0/pwm0/enable")" = 0 ] || fail "--check left pwm0 enabled"
echo "ok 3: ldmd --check passes and releases the channels"

"$ldmd" --config "$work/ldmd.toml" --trace-out "$work/trace.txt" >"$work/ldmd.out" 2>"$work/ldmd.err" &
ldmd_pid=$!
pids+=("$ldmd_pid")
wait_socket "$work/ldmd.sock" "$ldmd_pid"
for ch in 0 1; do
  [ "$(first_line "$pwm/pwmchip0/pwm$ch/period")" = 40000 ] || fail "pwm$ch period not 40000"
  [ "$(first_line "$pwm/pwmchip0/pwm$ch/polarity")" = normal ] || fail "pwm$ch polarity not normal"
  [ "$(first_line "$pwm/pwmchip0/pwm$ch/enable")" = 1 ] || fail "pwm$ch not enabled"
  [ "$(first_line "$pwm/pwmchip0/pwm$ch/duty_cycle")" = 0 ] || fail "pwm$ch duty not 0 at start"
done
"$ldmctl" --socket "$work/ldmd.sock" move 3 --wait >"$work/m1.out" 2>"$work/m1.err" || fail "move 3 through ldmd failed"
in1=$(first_line "$pwm/pwmchip0/pwm0/duty_cycle")
in2=$(first_line "$pwm/pwmchip0/pwm1/duty_cycle")
# Holding forward, slow decay: IN1 always high, IN2 low for the hold duty (3 mm / 66.67 mm = 4.5 %).
echo "figure ldmd_hold_forward_in1 $in1 ns (limit 40000)"
echo "figure ldmd_hold_forward_in2 $in2 ns (limit 38000..38400)"
[ "$in1" = 40000 ] || fail "holding at 3 mm: IN1 duty $in1 ns, expected 40000 (always high)"
[ "$in2" -ge 38000 ] && [ "$in2" -le 38400 ] || fail "holding at 3 mm: IN2 duty $in2 ns, expected 40000 - 4.5 % = 38200"
"$ldmctl" --socket "$work/ldmd.sock" move -2 --wait >"$work/m2.out" 2>"$work/m2.err" || fail "move -2 through ldmd failed"
in1=$(first_line "$pwm/pwmchip0/pwm0/duty_cycle")
in2=$(first_line "$pwm/pwmchip0/pwm1/duty_cycle")
[ "$in2" = 40000 ] || fail "holding at -2 mm: IN2 duty $in2 ns, expected 40000"
[ "$in1" -ge 38600 ] && [ "$in1" -le 38900 ] || fail "holding at -2 mm: IN1 duty $in1 ns, expected 40000 - 3 % = 38800"
# The robust profile (Move profile 5), planned by ldmd on its host from the rest at -2 mm.
"$ldmctl" --socket "$work/ldmd.sock" --timeout-s 60 move 1 --profile robust --wait >"$work/m3.out" 2>"$work/m3.err" ||
  fail "move 1 --profile robust through ldmd failed"
in1=$(first_line "$pwm/pwmchip0/pwm0/duty_cycle")
in2=$(first_line "$pwm/pwmchip0/pwm1/duty_cycle")
echo "figure ldmd_robust_hold_in2 $in2 ns (limit 39300..39500)"
[ "$in1" = 40000 ] || fail "holding at 1 mm after the robust move: IN1 duty $in1 ns, expected 40000"
[ "$in2" -ge 39300 ] && [ "$in2" -le 39500 ] || fail "holding at 1 mm: IN2 duty $in2 ns, expected 40000 - 1.5 % = 39400"
grep -q '^ldmd: robust plan to 1.000 mm .*stages' "$work/ldmd.err" || fail "ldmd logged no robust plan to 1 mm"
"$ldmctl" --socket "$work/ldmd.sock" set heartbeat_ms 50 >"$work/set.out" 2>"$work/set.err" || fail "set heartbeat_ms failed"
"$ldmctl" --socket "$work/ldmd.sock" save >"$work/save.out" 2>"$work/save.err" || fail "save failed"
grep -q '^heartbeat_ms = 50' "$work/params.toml" || fail "SaveParams did not write heartbeat_ms = 50 to $work/params.toml"
[ ! -e "$work/params.toml.tmp" ] || fail "SaveParams left params.toml.tmp"
echo "ok 4: moves through ldmd's socket set IN1/IN2 (the last a robust one, holding 1 mm: $in1/$in2 ns), SaveParams wrote the file"

# A second daemon on the same socket: refused, and the first one untouched.
"$ldmd" --config "$work/ldmd.toml" >"$work/second.out" 2>"$work/second.err" && fail "a second ldmd started on the same socket"
kill -0 "$ldmd_pid" || fail "the first ldmd died when a second one started"
echo "ok 5: a second ldmd: $(tail -n 1 "$work/second.err")"

kill -TERM "$ldmd_pid"
s=0
wait "$ldmd_pid" || s=$?
[ "$s" = 0 ] || fail "ldmd exited $s after SIGTERM, expected 0"
grep -q '^ldmd: stopped (SIGTERM): bridge off' "$work/ldmd.err" || fail "no stop line from ldmd"
for ch in 0 1; do
  [ "$(first_line "$pwm/pwmchip0/pwm$ch/duty_cycle")" = 0 ] || fail "after SIGTERM pwm$ch duty is not 0"
  [ "$(first_line "$pwm/pwmchip0/pwm$ch/enable")" = 0 ] || fail "after SIGTERM pwm$ch is still enabled"
done
[ ! -e "$work/ldmd.sock" ] || fail "ldmd left its socket file"
events=$(grep -vc '^#' "$work/trace.txt" || true)
echo "figure ldmd_trace_events $events writes (limit >= 8)"
[ "$events" -ge 8 ] || fail "ldmd's trace has $events writes, expected the moves' >= 8"
tail -n 2 "$work/trace.txt" | grep -q ' 0 1$' || fail "the last writes of the trace are not the bridge off: $(tail -n 2 "$work/trace.txt")"
echo "ok 6: SIGTERM: exit 0, both channels at duty 0 and disabled, the socket removed; $events writes traced"

# With the params file saved, a restart takes its heartbeat_ms (50) over the configuration's.
"$ldmd" --config "$work/ldmd.toml" --check >"$work/check2.out" 2>&1 || fail "--check after the save failed"

# ---- 7. errors: one line each, the right exit status, nothing driven
expect_fail() { # expect_fail STATUS REGEX CONFIG: ldmd --check with CONFIG
  local s=0
  "$ldmd" --config "$3" --check >"$work/e.out" 2>"$work/e.err" || s=$?
  [ "$s" = "$1" ] || fail "ldmd --check $3 exited $s, expected $1: $(cat "$work/e.err")"
  [ "$(wc -l <"$work/e.err")" = 1 ] || fail "ldmd --check $3: not one line: $(cat "$work/e.err")"
  grep -Eq "$2" "$work/e.err" || fail "ldmd --check $3: '$(cat "$work/e.err")' does not match '$2'"
  echo "  exit $s: $(cat "$work/e.err")"
}
printf '[bridge]\nstyle = "pwm_dir"\npwm = { kind = "sysfs", chip = "pwmchip0" \n' >"$work/broken.toml"
expect_fail 2 "broken.toml: line [0-9]+" "$work/broken.toml"
sed 's/decay = "slow"/decay = "slowly"/' "$work/ldmd.toml" >"$work/bad_decay.toml"
expect_fail 2 "bad_decay.toml: line 4: bridge.decay: 'slowly' is not one of slow, fast" "$work/bad_decay.toml"
cat >"$work/nochip.toml" <<EOF
[bridge]
style = "pwm_dir"
pwm = { kind = "software", chip = "no-such-chip", line = "pwm" }
direction = { chip = "no-such-chip", line = "dir" }
[socket]
path = "$work/x.sock"
EOF
expect_fail 1 "no-such-chip" "$work/nochip.toml"
sed 's/channel = 1/channel = 2/' "$work/ldmd.toml" >"$work/nochannel.toml"
expect_fail 1 "pwmchip0.*(channel 2|npwm)" "$work/nochannel.toml"
rm -r "$pwm/pwmchip0/pwm1"
expect_fail 1 "pwm1" "$work/ldmd.toml"
[ "$(first_line "$pwm/pwmchip0/pwm0/enable")" = 0 ] || fail "a failed start left pwm0 enabled"
echo "ok 7: bad input exits 2, hardware errors exit 1, one line naming it, nothing left driven"
echo "$prog: PASS"
