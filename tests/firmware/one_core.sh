#!/usr/bin/env bash
# Runs a program with every thread on one processor (the first this process may use): threads
# that outnumber the processors, as on a loaded CI machine, must still finish, since a wait that
# spins without yielding costs a whole time slice per hand-over there.
set -euo pipefail
if ! command -v taskset >/dev/null; then
  echo "one_core.sh: taskset not found: install Debian's util-linux" >&2
  exit 1
fi
allowed=$(taskset -pc $$ | sed 's/.*: *//')
first=${allowed%%[,-]*}
echo "one_core.sh: on processor $first (of $allowed): $*"
exec taskset -c "$first" "$@"
