#!/usr/bin/env bash
# Third-party tools against ldm-node on a (virtual) CAN bus, inside user-mode Linux, one boot:
#   1. can-utils' cansend: frames computed here by hand from docs/can/protocol.md's layout (ids
#      node << 5 | command, little-endian signals) are understood: a Move to 5 mm (the document's
#      example 024#88130000000000), a remote Status frame answered with the document's example Status,
#      a SetParam heartbeat_ms 50 answered with its ParamValue;
#   2. a python-can client written from protocol.md alone (python_client.py): moves node 1 to
#      3 mm, waits for a heartbeat "idle, move done", reads the Status by a remote frame (within
#      5 um of 3000), gets a parameter (tick_us: 1000);
#   3. the whole bus log (candump -L) decodes by the DBC (docs/can/ldm.dbc) in an independent
#      decoder (ldm-dbc-decode-check, tests/common/dbc_reader.hpp): no id outside the DBC, no
#      wrong length, no signal outside its range; the heartbeats' fields are in range, the
#      ParamValue answers decode to the values set and read; and the decoder fails on a log with a
#      frame the DBC does not have (it can fail).
#   The plant (--state-out, taken back to when the bridge went off: plant_at_stop.py) is within
#   5 um of 3 mm.
#
# Usage: uml-run.sh --vcan 1 -- test_thirdparty_vcan.sh LDM_NODE DECODE_CHECK   (as CMakeLists.txt)
#    or: test_thirdparty_vcan.sh LDM_NODE DECODE_CHECK          (on the host: runs itself that way)
#   DECODE_CHECK: ldm-dbc-decode-check (tests/can/dbc_decode_check.cpp). Exit status 0 when all
#   pass, 1 on a failure, uml-run.sh's 124/125 when the harness could not run it.
#
# The node: 1 ms tick, the default plant's ideal model (no inductance, back-EMF or friction), as in
# test_node_vcan.sh: its estimate and the plant agree within the 5 um checked (Status rounds to 1 um).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd -P)
prog=test_thirdparty_vcan

# shellcheck source=vcan_lib.sh
. "$here/vcan_lib.sh"
[ $# -eq 2 ] || { echo "usage: $0 LDM_NODE DECODE_CHECK" >&2; exit 2; }
lib_enter 120 "LDM_NODE DECODE_CHECK" "$@"
node_exe=$1
decode_exe=$2
dbc=$here/../../docs/can/ldm.dbc
[ -f "$dbc" ] || { echo "$prog: FAIL: no DBC at $dbc" >&2; exit 1; }
[ -f "$here/python_client.py" ] || { echo "$prog: FAIL: no $here/python_client.py" >&2; exit 1; }
lib_setup /usr/bin/python3
t0=$SECONDS

cat >"$work/ideal.toml" <<'EOF'
# The default plant's ideal model.
[plant]
inductance_h = 0
back_emf_v_s_per_m = 0
friction_n = 0
EOF
start_node node1 --interface vcan0 --node 1 --plant "$work/ideal.toml" --tick-us 1000 --duration-s 100

# Frames by hand, from protocol.md: the id is node << 5 | command (3 hex digits), every signal an
# integer, least significant byte first.
node=1
le() { # le BYTES VALUE: hex = VALUE as BYTES little-endian bytes (two's complement)
  local i out="" b
  for ((i = 0; i < $1; i++)); do
    printf -v b '%02X' $((($2 >> (8 * i)) & 0xFF))
    out+=$b
  done
  hex=$out
}
ident() { printf -v id '%03X' $((node << 5 | $1)); } # ident COMMAND: id

# ---- 1. cansend
# Move (0x04), 7 bytes: target_um int32 = 5000, profile uint8 = 0 (optimal), robust_omega_pct and
# robust_zeta_pct uint8 = 0.
ident 0x04
le 4 5000
move="$id#${hex}000000"
[ "$move" = 024#88130000000000 ] || fail "the Move computed from the layout is $move, protocol.md's example says 024#88130000000000"
dump_lines
mark=$ndump
cansend vcan0 "$move"
find_after "$mark" " $move\$" || fail "cansend's Move is not in the bus log"
mark=$found
# Heartbeat (0x01) after it: state 1 (idle), fault 0, move_done 1 (byte 2, bit 0), any seq.
wait_after "$mark" ' 021#010001[0-9A-F]{2}$' 20 || fail "no heartbeat 'idle, move done' within 20 s of cansend's Move"
echo "$prog: 1. cansend $move: the node moved and its heartbeat says idle, move done"
# A remote frame for Status (0x0D): position 5000 (int24 88 13 00), target 5000, duty 750 (EE 02)
# as protocol.md shows it.
ident 0x0D
dump_lines
mark=$ndump
cansend vcan0 "$id#R"
le 3 5000
status_frame="$id#$hex$hex"
le 2 750
status_frame+=$hex
wait_after "$mark" " 02D#[0-9A-F]{16}\$" 20 || fail "no Status answer to cansend $id#R"
[[ ${dump[found - 1]} == *" $status_frame" ]] ||
  fail "the Status answer is '${dump[found - 1]}', expected $status_frame (at 5 mm, target 5 mm, duty 7.50 %)"
echo "$prog: 1. cansend $id#R: answered $status_frame"
# SetParam (0x0A), 6 bytes: param uint16 = 7 (heartbeat_ms), value int32 = 50; the answer is
# ParamValue (0x0B) with the same bytes.
ident 0x0A
le 2 7
set_frame="$id#$hex"
le 4 50
set_frame+=$hex
ident 0x0B
answer="$id#${set_frame#*#}"
dump_lines
mark=$ndump
cansend vcan0 "$set_frame"
wait_after "$mark" " $answer\$" 20 || fail "no ParamValue $answer answering cansend $set_frame"
echo "$prog: 1. cansend $set_frame (heartbeat_ms 50): answered $answer"

# ---- 2. the python-can client: node 1 to 3 mm, its Status, GetParam 5 (tick_us) = 1000
/usr/bin/python3 -B "$here/python_client.py" vcan0 1 3000 5 1000 20 >"$work/python.out" 2>"$work/python.err" ||
  { cat "$work/python.out"; fail "python_client.py failed (above)"; }
cat "$work/python.out"
echo "$prog: 2. python_client.py (python-can, from protocol.md alone): moved to 3 mm, Status and GetParam checked"

nap 0.3 # a few more heartbeats in the log
stop_node
kill "$dump_pid" 2>/dev/null || true
# The plant when the stop turned the bridge off (plant_at_stop.py, the default plant).
/usr/bin/python3 -B "$here/plant_at_stop.py" "$work/node1.json" >"$work/at_stop" || fail "plant_at_stop.py failed"
read -r x0_m free_ticks x_m _ <"$work/at_stop"
err=$(awk -v x="$x0_m" 'BEGIN { e = x * 1e6 - 3000; if (e < 0) e = -e; printf "%.3f", e }')
echo "figure thirdparty_plant_end_error $err um (limit 5)"
awk -v e="$err" 'BEGIN { exit !(e <= 5) }' ||
  fail "the plant was at $x0_m m when the bridge went off ($x_m m at exit, $free_ticks ticks later), not 3 mm +- 5 um"

# ---- 3. the bus log by the DBC
dstatus=0
"$decode_exe" "$dbc" "$work/dump" >"$work/decoded" 2>"$work/decode.err" || dstatus=$?
mapfile -t decoded <"$work/decoded"
printf '  %s\n' "${decoded[@]:0:4}" "..." "${decoded[@]: -14}"
[ "$dstatus" = 0 ] || { grep '^FAIL' "$work/decoded" >&2 || true; fail "the bus log does not decode by $dbc (exit $dstatus)"; }
heartbeats=0
bad=0
param7=0
param5=0
status_ok=0
re_hb='node 1 Heartbeat state=([0-9]+) fault=([0-9]+) move_done=([0-9]+) seq=([0-9]+)$'
for l in "${decoded[@]}"; do
  if [[ $l =~ $re_hb ]]; then
    heartbeats=$((heartbeats + 1))
    # protocol.md's ranges: state 0..3, fault 0..7 and 0 unless the state is fault (3), move_done
    # 0..1, seq 0..255.
    s=${BASH_REMATCH[1]} f=${BASH_REMATCH[2]} d=${BASH_REMATCH[3]} q=${BASH_REMATCH[4]}
    if ((s > 3 || f > 7 || d > 1 || q > 255 || (s != 3 && f != 0))); then
      bad=$((bad + 1))
      echo "  out of range: $l" >&2
    fi
  fi
  [[ $l == *" node 1 ParamValue param=7 value=50" ]] && param7=$((param7 + 1))
  [[ $l == *" node 1 ParamValue param=5 value=1000" ]] && param5=$((param5 + 1))
  [[ $l == *" node 1 Status position_um=5000 target_um=5000 duty_pct_x100=750" ]] && status_ok=$((status_ok + 1))
done
frames=$(sed -n 's/^dbc_decode_check: \([0-9]*\) frames.*/\1/p' "$work/decoded")
echo "figure thirdparty_dbc_frames_decoded $frames frames (limit >= 20)"
echo "figure thirdparty_heartbeats_out_of_range $bad frames (limit 0)"
[ "$frames" -ge 20 ] || fail "only $frames frames in the bus log"
[ "$heartbeats" -ge 5 ] || fail "only $heartbeats heartbeats of node 1 decoded"
[ "$bad" = 0 ] || fail "$bad heartbeats with a field out of its range"
[ "$param7" -ge 1 ] || fail "no ParamValue decoding to param=7 value=50 (the SetParam's answer)"
[ "$param5" -ge 1 ] || fail "no ParamValue decoding to param=5 value=1000 (the python client's GetParam)"
[ "$status_ok" -ge 1 ] || fail "no Status decoding to position_um=5000 target_um=5000 duty_pct_x100=750"
for m in Move GetParam SetParam ParamValue Status Heartbeat Status_remote Heartbeat_remote; do
  grep -q "^count $m [1-9]" "$work/decoded" || fail "no $m in the decoded bus log"
done
echo "$prog: 3. the bus log decodes by the DBC: $frames frames, $heartbeats heartbeats in range, ParamValue 7 = 50, 5 = 1000"

# The decoder can fail: the same log with a frame of command 0x1F (not in the DBC), one with a
# wrong length, and an error frame.
cp "$work/dump" "$work/dump.bad"
printf '(0.000000) vcan0 03F#\n(0.000001) vcan0 021#010001\n(0.000002) vcan0 20000040#0000000000000000\n' >>"$work/dump.bad"
dstatus=0
"$decode_exe" "$dbc" "$work/dump.bad" >"$work/decoded.bad" 2>&1 || dstatus=$?
nfail=$(grep -c '^FAIL' "$work/decoded.bad" || true)
{ [ "$dstatus" = 1 ] && [ "$nfail" = 3 ]; } || fail "the decoder exited $dstatus with $nfail failures on a log with 3 bad frames (expected 1, 3)"
echo "$prog: 3. the decoder refuses a log with an unknown id, a wrong length and an error frame (exit 1, 3 failures)"
echo "$prog: all passed in $((SECONDS - t0)) s (after the boot)"
