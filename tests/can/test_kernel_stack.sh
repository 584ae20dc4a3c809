#!/usr/bin/env bash
# The kernel's CAN stack on vcan0, inside user-mode Linux (run it through uml-run.sh): a data
# frame and a remote frame from cansend seen by candump (its log format, -L), then a python-can
# round trip between two sockets (python_roundtrip.py). Prints the harness's boot-to-command
# time as a figure. Exit status 0 when every check passed.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
if [ "${LDM_UML:-}" != 1 ]; then
  echo "test_kernel_stack: run me inside UML: tests/can/uml-run.sh $0" >&2
  exit 2
fi
echo "figure uml_boot_to_command_ms ${LDM_UML_BOOT_TO_COMMAND_MS:?} ms (limit 20000)"
checks=0
failures=0
check() { # check NAME CONDITION...: one line per check, and count the failures
  local name=$1
  shift
  checks=$((checks + 1))
  if "$@"; then echo "ok   $name"; else echo "FAIL $name"; failures=$((failures + 1)); fi
}

# candump until it has seen two frames (or 10 s), its receiver registered before cansend sends:
# a receiver on vcan0 is a line "   vcan0     000    00000000 ..." of rcvlist_all (with none,
# the list says "(vcan0: no entry)").
log=$(mktemp)
trap 'rm -f "$log"' EXIT
timeout 10 candump -L -n 2 vcan0 >"$log" &
dump_pid=$!
receiving() { grep -Eq '^ +vcan0 +[0-9A-Fa-f]+ ' /proc/net/can/rcvlist_all; }
for ((i = 0; i < 200; i++)); do
  receiving && break
  sleep 0.05
done
check "candump listening on vcan0" receiving
check "cansend 123#DEADBEEF" cansend vcan0 123#DEADBEEF
check "cansend 123#R" cansend vcan0 123#R
dump_status=0
wait "$dump_pid" || dump_status=$?
echo "candump -L vcan0 (exit status $dump_status):"
sed 's/^/  /' "$log"
check "candump ended after two frames" test "$dump_status" -eq 0
check "data frame 123#DEADBEEF" grep -Eq '^\([0-9]+\.[0-9]+\) vcan0 123#DEADBEEF$' "$log"
check "remote frame 123#R" grep -Eq '^\([0-9]+\.[0-9]+\) vcan0 123#R$' "$log"

# python-can (Debian's python3-can is for /usr/bin/python3).
check "python-can round trip" /usr/bin/python3 "$here/python_roundtrip.py" vcan0

echo "test_kernel_stack: $checks checks, $failures failed"
[ "$failures" -eq 0 ]
