#!/usr/bin/env bash
# ldmd on a real kernel gpiochip (gpio-sim, inside the QEMU guest of qemu-run.sh), watched from
# outside through gpio-sim's sysfs values (ldm-line-sampler):
#   1. --check: passes, prints the wiring, releases every line;
#   2. moves commanded through the Unix socket and through vcan0 (ldmctl): the enable and DIR
#      lines change in the order the profiles ask: the sampler's view, ldmd's own trace of its
#      writes and the host trace of the same moves (ldm-bridge-replay: the App and the Linux
#      bridge on recording lines, in virtual time) are the same sequence;
#   3. the software PWM line's duty, measured from outside (the median pulse width over the tick,
#      from the sampler's edge times), follows holds at 20, 40 and 60 % in order, each within 15
#      points (TCG's timing is slow and uneven: order and ratio,
#      never microseconds; ldmd ends the fall's sleep early by the running mean of its wake-up
#      lateness, about 100 us in the guest and more when the host is loaded, so the pulse is the
#      on-time on average; above about 70 % the low part of a period is as short as the guest's
#      sampling and the sampler misses it);
#   4. SIGTERM: exit 0, the enable line low, every line released (gpio-sim returns it to its pull);
#   5. SIGKILL: the kernel releases the lines: each goes to its pull (down here: the driver off);
#   6. a line held by another consumer, a missing chip, a missing line, no permission on the chip
#      (as the user nobody), a malformed configuration: one line naming it, exit 1 (2 for the
#      configuration), nothing driven.
# Usage (inside the guest): test_ldmd_gpio.sh LDMD LDMCTL LINE_SAMPLER BRIDGE_REPLAY
set -euo pipefail
prog=test_ldmd_gpio
here=$(cd "$(dirname "$0")" && pwd -P)
[ $# -eq 4 ] || { echo "usage: $0 LDMD LDMCTL LINE_SAMPLER BRIDGE_REPLAY" >&2; exit 2; }
ldmd=$1 ldmctl=$2 sampler=$3 replay=$4
[ "${LDM_QEMU:-}" = 1 ] || { echo "$prog: FAIL: run it inside the guest: tests/gpio/qemu-run.sh -- $0 ..." >&2; exit 1; }
for exe in "$ldmd" "$ldmctl" "$sampler" "$replay"; do
  [ -x "$exe" ] || { echo "$prog: FAIL: $exe is not an executable (not built?)" >&2; exit 1; }
done
for tool in gpioinfo gpioset ip; do
  command -v "$tool" >/dev/null || { echo "$prog: FAIL: $tool not found: install gpiod, iproute2 (scripts/setup-debian.sh)" >&2; exit 1; }
done
# shellcheck source=gpio_sim_lib.sh
source "$here/gpio_sim_lib.sh"

work=$(mktemp -d "/tmp/ldm-$prog.XXXXXX")
# The socket on the guest's own tmpfs: the host's tree over 9p cannot hold a socket (ENXIO).
run=$(mktemp -d "/run/ldm-$prog.XXXXXX")
pids=()
cleanup() {
  local p
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  rm -rf "$work" "$run"
}
trap cleanup EXIT
fail() {
  local f
  echo "$prog: FAIL: $*" >&2
  for f in "$work"/*.err; do [ -s "$f" ] && tail -n 10 "$f" | sed "s|^|  ${f##*/}: |" >&2; done
  exit 1
}
wait_socket() { # PATH PID
  local until=$((SECONDS + 30))
  until [ -S "$1" ]; do
    kill -0 "$2" 2>/dev/null || fail "ldmd exited before listening on $1"
    [ "$SECONDS" -lt "$until" ] || fail "no socket $1 within 30 s"
    sim_nap 0.05
  done
}
used_by() { # used_by NAME CONSUMER: gpioinfo shows line NAME used by CONSUMER as an output
  gpioinfo ldm-sim 2>/dev/null | grep -Eq "\"$1\" +\"$2\" +output"
}
unused() { # unused NAME: gpioinfo shows line NAME unused
  gpioinfo ldm-sim 2>/dev/null | grep -Eq "\"$1\" +unused"
}

sim_chip_create ldm ldm-sim 6 en dir pwm in1 in2 spare || fail "cannot make the gpio-sim chip"
# Offsets: en 0, dir 1, pwm 2. Pulls down (gpio-sim's default): released lines read 0.
en_value=$sim_sysfs/sim_gpio0/value
dir_value=$sim_sysfs/sim_gpio1/value
pwm_value=$sim_sysfs/sim_gpio2/value

tick_us=1000
limit=90
write_config() { # write_config FILE [DIR_LINE [CHIP]]
  cat >"$1" <<EOF
consumer = "ldmd"
[bridge]
style = "pwm_dir"
pwm = { kind = "software", chip = "${3:-ldm-sim}", line = "pwm" }
direction = { chip = "${3:-ldm-sim}", line = "${2:-dir}" }
enable = { chip = "${3:-ldm-sim}", line = "en" }
[model]
duty_limit_pct = $limit
[tick]
us = $tick_us
priority = 40
[can]
interface = "vcan0"
node_id = 1
[socket]
path = "$run/ldmd.sock"
[params]
file = "$work/params.toml"
EOF
}
write_config "$work/ldmd.toml"
sock=(--socket "$run/ldmd.sock")

# ---- 1. --check
"$ldmd" --config "$work/ldmd.toml" --check >"$work/check.out" 2>"$work/check.err" || fail "ldmd --check failed"
grep -q "software PWM on gpiochip.* (ldm-sim) line 2 (pwm)" "$work/check.out" || fail "--check does not name the PWM line: $(cat "$work/check.out")"
for l in en dir pwm; do unused "$l" || fail "--check left line $l requested"; done
echo "ok 1: ldmd --check passes on the gpio-sim chip and releases the lines"

# ---- 2. moves through the socket and vcan0; the lines watched from outside
"$sampler" --out "$work/lines.log" "$en_value" "$dir_value" >"$work/sampler.out" 2>"$work/sampler.err" &
sampler_pid=$!
pids+=("$sampler_pid")
"$ldmd" --config "$work/ldmd.toml" --trace-out "$work/trace.txt" >"$work/ldmd.out" 2>"$work/ldmd.err" &
ldmd_pid=$!
pids+=("$ldmd_pid")
wait_socket "$run/ldmd.sock" "$ldmd_pid"
for l in en dir pwm; do used_by "$l" ldmd || fail "gpioinfo does not show line $l held by ldmd: $(gpioinfo ldm-sim)"; done
[ "$(<"$en_value")" = 0 ] || fail "the enable line is high before any command"
moves=(3 -2 1)
"$ldmctl" "${sock[@]}" move 3 --wait >"$work/m1.out" 2>"$work/m1.err" || fail "move 3 over the socket failed"
"$ldmctl" --interface vcan0 --node 1 move -2 --wait >"$work/m2.out" 2>"$work/m2.err" || fail "move -2 over vcan0 failed"
"$ldmctl" "${sock[@]}" move 1 --wait >"$work/m3.out" 2>"$work/m3.err" || fail "move 1 over the socket failed"
[ "$(<"$en_value")" = 1 ] || fail "the enable line is not high while holding"
sim_nap 0.3
kill -TERM "$sampler_pid"
wait "$sampler_pid" || fail "ldm-line-sampler failed: $(cat "$work/sampler.err")"
echo "ok 2: three moves over the socket and vcan0, done (ldmctl --wait)"

# ---- 3. the software PWM's duty
# The guest's time is the host's (TCG, no icount): a host that stalls QEMU for stretches of the
# 2 s (seen on an idle shared machine: medians of 47 % and 253 % for 20 %, 76 % for 60 %, in 3 of 6
# runs) stretches the pulses the sampler sees. Up to 3 samplings of each hold, each printed; the
# first within the limits counts. A software PWM that is wrong is wrong in all three.
duty_of() { # duty_of PCT: hold PCT %, sample the PWM line for 2 s; d = the median pulse over the tick, in %
  local attempt
  for attempt in 1 2 3; do
    measure_duty "$1" "$attempt"
    awk -v d="$d" -v w="$1" 'BEGIN { exit !(d != "none" && d >= w - 15 && d <= w + 15) }' && break
    [ "$attempt" -lt 3 ] && echo "  attempt $attempt at $1 %: the median pulse was $d % of the tick; sampling again"
  done
  echo "figure ldmd_soft_pwm_samplings_at_$1 $attempt samplings (limit 3)"
  [ "$d" != none ] || fail "hold at $1 %: no whole pulse seen on the line in 2 s, in 3 samplings"
  awk -v d="$d" -v w="$1" 'BEGIN { exit !(d >= w - 15 && d <= w + 15) }' ||
    fail "hold at $1 %: the median pulse was $d % of the tick, in 3 samplings"
}
measure_duty() { # measure_duty PCT ATTEMPT: one sampling (duty_of); sets d
  [ "$2" = 1 ] && { "$ldmctl" "${sock[@]}" stages "$1" >"$work/s$1.out" 2>"$work/s$1.err" || fail "stages $1 failed"; }
  sim_nap 0.3
  "$sampler" --duration-s 2 --out "$work/pwm$1.log" "$pwm_value" 2>"$work/pwm$1.err" ||
    fail "sampling the PWM line failed"
  # Each pulse's width (rise to fall, as the sampler saw the edges), the median over the pulses,
  # as a fraction of the tick: the software PWM's period is the tick, and ldmd times each pulse
  # from its rise. Not the fraction of samples high, nor of each period: under TCG the tick
  # thread falls behind now and then (late ticks stretch a period, a dropped backlog is a long
  # low gap; both counted and warned by ldmd), which says nothing of the pulse it was asked for.
  awk 'NF == 3 { if (seen && $3 != v) { if ($3 == 1) r = $1; else if (r) { print $1 - r; r = 0 } }
                 v = $3; seen = 1 }' "$work/pwm$1.log" | sort -g >"$work/pulses$1"
  d=$(awk -v tick_ns=$((tick_us * 1000)) '{ p[NR] = $1 }
          END { if (NR == 0) print "none"; else printf "%.1f", 100 * p[int((NR + 1) / 2)] / tick_ns }' "$work/pulses$1")
  periods=$(wc -l <"$work/pulses$1")
  frac=$(awk '/^summary/ { printf "%.1f", 100 * $6 / $4 }' "$work/pwm$1.log")
  edges=$(grep -vc '^summary' "$work/pwm$1.log" || true)
  echo "figure ldmd_soft_pwm_duty_at_$1 $d % (limit $(($1 - 15))..$(($1 + 15)))"
  echo "  ($edges edges, $periods whole pulses seen in 2 s; samples high $frac %; ldmctl: $(head -n 1 "$work/s$1.out"))"
}
duty_of 20
d20=$d
duty_of 40
d40=$d
duty_of 60
d60=$d
awk -v a="$d20" -v b="$d40" -v c="$d60" 'BEGIN { exit !(a < b && b < c) }' || fail "the measured duties $d20, $d40, $d60 % are not in the commanded order"
echo "ok 3: software PWM duty measured $d20 / $d40 / $d60 % for 20 / 40 / 60 %"

# ---- 4. SIGTERM
kill -TERM "$ldmd_pid"
s=0
wait "$ldmd_pid" || s=$?
[ "$s" = 0 ] || fail "ldmd exited $s after SIGTERM, expected 0"
for l in en dir pwm; do unused "$l" || fail "after SIGTERM line $l is still requested"; done
[ "$(<"$en_value")" = 0 ] || fail "after SIGTERM the enable line is high"
[ "$(<"$pwm_value")" = 0 ] || fail "after SIGTERM the PWM line is high"
grep -q '^ldmd: stopped (SIGTERM): bridge off' "$work/ldmd.err" || fail "no stop line from ldmd"
echo "ok 4: SIGTERM: exit 0, the bridge off, the lines released"

# The order of the enable and DIR changes: outside view, ldmd's trace, the host replay.
awk 'NF == 3 { if (($2 in last) && last[$2] != $3) print ($2 == 0 ? "en" : "dir"), $3; last[$2] = $3 }' \
  "$work/lines.log" >"$work/seen.txt"
awk '$2 == "enable" || $2 == "direction" { n = ($2 == "enable" ? "en" : "dir"); if ($4 == 1 && (n in last ? last[n] : "0") != $3) print n, $3; if ($4 == 1) last[n] = $3 }' \
  "$work/trace.txt" >"$work/traced.txt"
"$replay" --tick-us "$tick_us" --duty-limit-pct "$limit" "${moves[@]}" >"$work/replay.txt" 2>"$work/replay.err" ||
  fail "ldm-bridge-replay failed"
grep -v '^end$' "$work/replay.txt" >"$work/host.txt"
# The sampler stopped before the PWM holds and SIGTERM: its view is the moves' part of the others.
n_seen=$(wc -l <"$work/seen.txt")
head -n "$n_seen" "$work/host.txt" >"$work/host_moves.txt"
echo "figure ldmd_gpio_line_changes_seen $n_seen changes (limit >= 4)"
[ "$n_seen" -ge 4 ] || fail "the sampler saw $n_seen enable/DIR changes, expected the moves' >= 4: $(cat "$work/seen.txt")"
grep -q '^en 0$' "$work/host_moves.txt" && fail "the host trace turns the bridge off during the moves"
cmp -s "$work/traced.txt" "$work/host.txt" || {
  paste "$work/traced.txt" "$work/host.txt" | sed 's/^/  ldmd | host: /' >&2
  fail "ldmd's trace of its enable/DIR writes differs from the host trace of the same moves"
}
sed -n "1,${n_seen}p" "$work/traced.txt" | cmp -s - "$work/seen.txt" || {
  paste "$work/seen.txt" "$work/traced.txt" | sed 's/^/  seen | ldmd: /' >&2
  fail "the enable/DIR changes seen on the gpiochip differ from ldmd's trace"
}
echo "ok 5: enable/DIR order: $(tr '\n' ',' <"$work/host.txt") the same on the chip (first $n_seen), in ldmd's trace and in the host trace"

# ---- 6. a configured static curve, then SIGKILL: the kernel releases the lines, each to its pull
# This daemon has [model] curve: the node reports that table (ldmctl curve --show compares the count
# and CRC) over the socket and over vcan0, and the move is planned with it.
curve_toml="[[-40, -12.1], [0, 0], [40, 10.2]]"
curve_arg="-40:-12.1,0:0,40:10.2"
sed "/^duty_limit_pct/a curve = $curve_toml" "$work/ldmd.toml" >"$work/ldmd-curve.toml"
"$ldmd" --config "$work/ldmd-curve.toml" --quiet >"$work/ldmd2.out" 2>"$work/ldmd2.err" &
ldmd_pid=$!
pids+=("$ldmd_pid")
wait_socket "$run/ldmd.sock" "$ldmd_pid"
"$ldmctl" "${sock[@]}" curve --show "$curve_arg" >"$work/c1.out" 2>"$work/c1.err" ||
  fail "the configured curve is not the node's (socket): $(cat "$work/c1.err")"
"$ldmctl" --interface vcan0 --node 1 curve --show "$curve_arg" >"$work/c2.out" 2>"$work/c2.err" ||
  fail "the configured curve is not the node's (vcan0): $(cat "$work/c2.err")"
grep -q "node 1 curve: 3 points, checksum 0x[0-9A-F]*: the table given" "$work/c1.out" ||
  fail "ldmctl curve --show printed: $(cat "$work/c1.out")"
"$ldmctl" "${sock[@]}" move 2 --wait >"$work/m4.out" 2>"$work/m4.err" || fail "move 2 failed"
[ "$(<"$en_value")" = 1 ] || fail "the enable line is not high while holding at 2 mm"
# The table cleared and saved: the clear outlives the daemon (checked after the kill).
"$ldmctl" "${sock[@]}" curve --clear >"$work/c3.out" 2>"$work/c3.err" || fail "curve --clear failed: $(cat "$work/c3.err")"
"$ldmctl" "${sock[@]}" save >"$work/save.out" 2>"$work/save.err" || fail "save failed: $(cat "$work/save.err")"
grep -q '^curve_duty_q16 = \[\]$' "$work/params.toml" || fail "the saved parameters lack the clear: $(cat "$work/params.toml")"
kill -KILL "$ldmd_pid"
wait "$ldmd_pid" 2>/dev/null || true
for l in en dir pwm; do unused "$l" || fail "after SIGKILL line $l is still requested"; done
[ "$(<"$en_value")" = 0 ] || fail "after SIGKILL the enable line is high (its pull is down)"
echo "ok 6: [model] curve reported by the node ($(cat "$work/c1.out")); SIGKILL: the kernel released every line; enable at its pull-down (0): the driver off"
rm -f "$run/ldmd.sock"  # left by the killed daemon (the next one would replace it anyway)
"$ldmd" --config "$work/ldmd-curve.toml" --check >"$work/check3.out" 2>"$work/check3.err" ||
  fail "ldmd --check after the saved clear failed: $(cat "$work/check3.err")"
grep -q "static curve: none (cleared and saved in $work/params.toml)" "$work/check3.out" ||
  fail "ldmd --check does not say the saved clear: $(cat "$work/check3.out")"
"$ldmd" --config "$work/ldmd-curve.toml" --quiet >"$work/ldmd3.out" 2>"$work/ldmd3.err" &
ldmd_pid=$!
pids+=("$ldmd_pid")
wait_socket "$run/ldmd.sock" "$ldmd_pid"
"$ldmctl" "${sock[@]}" curve --show >"$work/c4.out" 2>"$work/c4.err" || fail "curve --show failed: $(cat "$work/c4.err")"
grep -q "node 1 curve: none" "$work/c4.out" || fail "the saved clear did not outlive the restart: $(cat "$work/c4.out")"
kill -TERM "$ldmd_pid"
wait "$ldmd_pid" || fail "ldmd exited $? after SIGTERM"
rm -f "$work/params.toml"
echo "ok 6b: the configured table cleared and saved: restarted with [model] curve, the node has none"

# ---- 7. errors: one line naming it, nothing driven
expect_fail() { # expect_fail STATUS REGEX CONFIG [--check]
  local s=0
  "$ldmd" --config "$3" ${4:-} >"$work/e.out" 2>"$work/e.err" || s=$?
  [ "$s" = "$1" ] || fail "ldmd ${4:-} with $3 exited $s, expected $1: $(cat "$work/e.err")"
  [ "$(wc -l <"$work/e.err")" = 1 ] || fail "ldmd with $3: not one line: $(cat "$work/e.err")"
  grep -Eq "$2" "$work/e.err" || fail "ldmd with $3: '$(cat "$work/e.err")' does not match '$2'"
  echo "  exit $s: $(cat "$work/e.err")"
}
gpioset --mode=signal ldm-sim 1=0 2>"$work/holder.err" &
holder=$!
pids+=("$holder")
until used_by dir gpioset; do sim_nap 0.05; done
expect_fail 1 "line .*dir.*(busy|used).*gpioset" "$work/ldmd.toml" --check
expect_fail 1 "line .*dir.*(busy|used).*gpioset" "$work/ldmd.toml"
unused en || fail "a failed start left the enable line requested"
[ "$(<"$en_value")" = 0 ] || fail "a failed start drove the enable line"
kill -TERM "$holder"
wait "$holder" 2>/dev/null || true
write_config "$work/nochip.toml" dir no-such-chip
expect_fail 1 "no-such-chip" "$work/nochip.toml" --check
write_config "$work/noline.toml" no-such-line
expect_fail 1 "no-such-line" "$work/noline.toml" --check
printf '[bridge]\nstyle = "pwm_dir"\npwm = { kind = "software", chip = "ldm-sim", line = 2 }\ndirection = 7\n[socket]\npath = "x"\n' >"$work/bad.toml"
expect_fail 2 "bad.toml: line 4: bridge.direction: must be a table" "$work/bad.toml"
# No permission on /dev/gpiochipN (root's only, 0600, in the guest): as the user nobody.
if command -v setpriv >/dev/null; then
  nobody_dir=$(mktemp -d "/run/ldm-nobody.XXXXXX")
  chmod 755 "$nobody_dir"
  # (without [params]: the parameter file is in the test's directory, which nobody cannot read)
  sed '/^\[params\]/,$d' "$work/ldmd.toml" >"$nobody_dir/ldmd.toml"
  chmod 644 "$nobody_dir/ldmd.toml"
  s=0
  setpriv --reuid=65534 --regid=65534 --clear-groups "$ldmd" --config "$nobody_dir/ldmd.toml" --check \
    >"$work/e.out" 2>"$work/e.err" || s=$?
  [ "$s" = 1 ] || fail "ldmd --check as nobody exited $s, expected 1: $(cat "$work/e.err")"
  grep -Eq "ldm-sim.*[Pp]ermission denied opening /dev/gpiochip0" "$work/e.err" ||
    fail "ldmd --check as nobody: '$(cat "$work/e.err")' does not say permission denied on /dev/gpiochip0"
  echo "  exit $s (as nobody): $(cat "$work/e.err")"
  rm -r "$nobody_dir"
else
  fail "setpriv not found: install util-linux"
fi
for l in en dir pwm; do unused "$l" || fail "line $l left requested after the failed starts"; done
echo "ok 7: a busy line (naming its holder), a missing chip or line, no permission: exit 1; a malformed configuration: exit 2; nothing driven"
echo "figure qemu_boot_to_command_ms ${LDM_QEMU_BOOT_TO_COMMAND_MS:-0} ms (limit 60000)"
echo "$prog: PASS"
