#!/usr/bin/env bash
# The robust profile (Move profile 5) end to end, without a kernel: `ldmctl --socket PATH move T
# --profile robust` against `ldm-node --socket PATH` (the ideal plant, 1 ms ticks), the node
# planning it on its host (host/robust's LP on the planner's worker thread):
#   1. a robust move from the safe state at 0 to 3 mm, --wait: done; ldmctl status: idle, move
#      done, at 3 mm within 5 um, target 3 mm;
#   2. --robust-omega-pct 60: exit 2 with one line on stderr before anything is sent, nothing on
#      stdout (likewise --robust-zeta-pct 51, and --robust-omega-pct with the optimal profile);
#      the node still at rest at 3 mm, target 3 mm (status);
#   3. a robust move from that rest to -2 mm with omega +-20 % and zeta +-10 %, without --wait:
#      exit 0 once the node's heartbeat says the profile plays (or has played); then the node at
#      rest at -2 mm within 5 um (status, until done);
#   4. SIGTERM: exit 0; the plant itself (--state-out) at -2 mm within 5 um; the node's log has a
#      line per robust plan, with the time its LP took.
# Usage: test_robust_socket.sh LDMCTL LDM_NODE
set -euo pipefail
prog=test_robust_socket
[ $# -eq 2 ] || { echo "usage: $0 LDMCTL LDM_NODE" >&2; exit 2; }
ldmctl=$1 node=$2
for exe in "$ldmctl" "$node"; do [ -x "$exe" ] || { echo "$prog: FAIL: $exe is not an executable" >&2; exit 1; }; done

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
sock=$work/node.sock
ctl() { # ctl NAME ARGS...: ldmctl --socket, output in NAME.out / NAME.err, exit status in rc
  local name=$1
  shift
  rc=0
  "$ldmctl" --socket "$sock" "$@" >"$work/$name.out" 2>"$work/$name.err" || rc=$?
}
jnum() { # jnum NAME KEY: v = KEY's number on NAME.out's first line (ldmctl --json)
  v=$(head -n 1 "$work/$1.out" | sed -n "s/.*\"$2\":\(-\{0,1\}[0-9.eE+-]*\).*/\1/p")
  [ -n "$v" ] || fail "no $2 in $1.out: $(head -n 1 "$work/$1.out")"
}
jstr() { # jstr NAME KEY: v = KEY's string (or bare value) on NAME.out's first line
  v=$(head -n 1 "$work/$1.out" | sed -n "s/.*\"$2\":\"\{0,1\}\([a-z_0-9]*\).*/\1/p")
  [ -n "$v" ] || fail "no $2 in $1.out: $(head -n 1 "$work/$1.out")"
}
abs() { a=$1; [ "$a" -ge 0 ] || a=$((-a)); }
# status NAME: ldmctl status --json; pos, target, state, done_ set from it
status() {
  ctl "$1" --json status
  [ "$rc" = 0 ] || fail "ldmctl status exited $rc"
  jnum "$1" position_um; pos=$v
  jnum "$1" target_um; target=$v
  jstr "$1" state; state=$v
  jstr "$1" move_done; done_=$v
}
# at_rest NAME UM SECONDS: status until done and within 5 um of UM (the robust profile's hold
# starts once the set is inside the 2 % band: the coil comes to rest in it after), or fail;
# waited = the seconds it took
at_rest() {
  local start=$SECONDS
  local until=$((SECONDS + $3))
  while :; do
    status "$1"
    abs $((pos - $2))
    [ "$state" = idle ] && [ "$done_" = true ] && [ "$a" -le 5 ] && break
    [ "$SECONDS" -lt "$until" ] ||
      fail "not at rest at $2 um within $3 s (state $state, move_done $done_, at $pos um, target $target um)"
    sleep 0.05
  done
  waited=$((SECONDS - start))
}

cat >"$work/ideal.toml" <<'EOF'
[plant]
inductance_h = 0
back_emf_v_s_per_m = 0
friction_n = 0
EOF
"$node" --socket "$sock" --node 1 --plant "$work/ideal.toml" --tick-us 1000 --duration-s 300 \
  --state-out "$work/node.json" >"$work/node.out" 2>"$work/node.err" &
node_pid=$!
pids+=("$node_pid")
until=$((SECONDS + 20))
until [ -S "$sock" ]; do
  kill -0 "$node_pid" 2>/dev/null || fail "ldm-node exited before listening on $sock"
  [ "$SECONDS" -lt "$until" ] || fail "no socket $sock within 20 s"
  sleep 0.05
done

# ---- 1. from the safe state at 0 to 3 mm, --wait
ctl move1 --json --timeout-s 120 move 3 --profile robust --wait
[ "$rc" = 0 ] || fail "move 3 --profile robust --wait exited $rc: $(cat "$work/move1.err")"
jnum move1 elapsed_s
echo "figure robust_socket_move_from_safe_s $v s (limit 120)"
done_s=$v
status status1
abs $((pos - 3000))
echo "figure robust_socket_error_when_done $a um (limit 60)"
[ "$a" -le 60 ] || fail "when the robust move to 3 mm was done the node was at $pos um, outside the 2 % band"
at_rest status1b 3000 5
echo "figure robust_socket_status_error_from_safe $a um (limit 5)"
[ "$target" = 3000 ] || fail "after the robust move to 3 mm the target is $target um"
echo "$prog: 1. move 3 --profile robust --wait: done in $done_s s, then at rest at $pos um"

# ---- 2. an uncertainty outside 0..50 %: exit 2, one line, nothing sent
ctl bad --timeout-s 5 move 1 --profile robust --robust-omega-pct 60
[ "$rc" = 2 ] || fail "--robust-omega-pct 60 exited $rc, expected 2"
[ "$(wc -l <"$work/bad.err")" = 1 ] || fail "--robust-omega-pct 60: not one line on stderr: $(cat "$work/bad.err")"
grep -q 'robust-omega-pct 60 % is outside Move.robust_omega_pct' "$work/bad.err" ||
  fail "--robust-omega-pct 60 said: $(cat "$work/bad.err")"
[ ! -s "$work/bad.out" ] || fail "--robust-omega-pct 60 printed on stdout: $(cat "$work/bad.out")"
ctl bad2 --timeout-s 5 move 1 --profile robust --robust-zeta-pct 51
[ "$rc" = 2 ] || fail "--robust-zeta-pct 51 exited $rc, expected 2"
ctl bad3 --timeout-s 5 move 1 --robust-omega-pct 10
[ "$rc" = 2 ] || fail "--robust-omega-pct with the optimal profile exited $rc, expected 2"
sleep 0.3
status status2
abs $((pos - 3000))
echo "figure robust_socket_moved_by_bad_input $a um (limit 5)"
{ [ "$a" -le 5 ] && [ "$target" = 3000 ] && [ "$state" = idle ]; } ||
  fail "after the refused inputs: at $pos um, target $target, state $state (expected 3000, 3000, idle)"
echo "$prog: 2. --robust-omega-pct 60: exit 2 ($(cat "$work/bad.err")); the node still at $pos um"

# ---- 3. from that rest to -2 mm, omega +-20 %, zeta +-10 %, without --wait
ctl move2 --json --timeout-s 120 move -2 --profile robust --robust-omega-pct 20 --robust-zeta-pct 10
[ "$rc" = 0 ] || fail "move -2 --profile robust (no --wait) exited $rc: $(cat "$work/move2.err")"
grep -q '"ok":true' "$work/move2.out" || fail "move -2 --profile robust: $(cat "$work/move2.out")"
at_rest status3 -2000 30
echo "figure robust_socket_status_error_from_hold $a um (limit 5)"
[ "$target" = -2000 ] || fail "after the robust move to -2 mm: at $pos um, target $target"
echo "$prog: 3. move -2 --profile robust --robust-omega-pct 20 --robust-zeta-pct 10: $(head -c 200 "$work/move2.out")"

# ---- 4. the plant itself, and the node's log
kill -TERM "$node_pid"
s=0
wait "$node_pid" || s=$?
[ "$s" = 0 ] || fail "ldm-node exited $s after SIGTERM"
x_m=$(sed -n 's/.*"x_m": *\([-0-9.eE+]*\).*/\1/p' "$work/node.json" | head -n 1)
[ -n "$x_m" ] || fail "no plant x_m in ldm-node's --state-out"
error_um=$(awk -v x="$x_m" 'BEGIN { e = (x + 0.002) * 1e6; if (e < 0) e = -e; printf "%.2f", e }')
echo "figure robust_socket_plant_end_error $error_um um (limit 5)"
awk -v e="$error_um" 'BEGIN { exit !(e <= 5) }' || fail "the plant ended at $x_m m, not -2 mm +- 5 um"
plans=$(grep -c 'ldm-node: robust plan to .*stages, settles in' "$work/node.err" || true)
[ "$plans" = 2 ] || fail "ldm-node logged $plans robust plans, expected 2"
while read -r t; do
  echo "figure robust_socket_lp_time $t s (limit 60)"
done < <(sed -n 's/.*solved in \([0-9.]*\) s.*/\1/p' "$work/node.err")
echo "$prog: 4. the plant at $x_m m; $(grep -m 1 'robust plan to' "$work/node.err")"
echo "$prog: PASS"
