#!/usr/bin/env bash
# Runs a command inside user-mode Linux (UML) with the kernel's CAN stack and virtual CAN buses,
# for tests of CAN programs on a host whose own kernel has no CAN (no root needed).
#
# Usage: uml-run.sh [--vcan N] [--timeout SECONDS] [--] COMMAND [ARGS...]
#
#   Boots Debian's UML kernel (package user-mode-linux) with the host's filesystem as its root
#   (hostfs, read-write: the guest sees every host file at the same path, so build-tree binaries
#   run inside as they are), loads the modules can-dev, can, can-raw, can-bcm and vcan from
#   /usr/lib/uml/modules/<kernel version>/, creates vcan0 .. vcan(N-1) and sets them up (and lo),
#   then runs COMMAND ARGS in the caller's working directory, as root inside the guest, with
#   stdin from /dev/null, and powers the guest off.
#   --vcan N           number of vcan interfaces, 0..16 (default 1: vcan0)
#   --timeout SECONDS  hard limit on the whole run, boot included (default 120); past it the UML
#                      process tree is killed (SIGKILL) and the run fails
#
#   Environment of COMMAND: only PATH (the caller's, with /usr/sbin and /sbin appended when
#   missing, for ip and modprobe), HOME, LANG, LC_ALL, TZ and every LDM_* variable of the caller,
#   plus LDM_UML=1 and LDM_UML_BOOT_TO_COMMAND_MS (host time from starting the UML process to
#   starting COMMAND, in ms). The host's /tmp is the guest's /tmp; the guest's /dev, /proc and
#   /sys are its own. Words NAME=VALUE before COMMAND set more variables (as with env(1)).
#   Notes for commands: Debian's python3-can is for /usr/bin/python3 (a python3 earlier on PATH,
#   such as a pyenv shim, may not have it); programs built with AddressSanitizer do not start in
#   UML (its processes' address space, below 0x7fc0000000, has no room for ASan's shadow).
#
#   Output: COMMAND's stdout and stderr, printed on this script's stdout and stderr once the
#   guest is off (they are written to files in the run's temporary directory: not live, and the
#   order between the two streams is not kept). The kernel's console (boot log) is shown only
#   when the run fails (harness error or timeout), as its last lines.
#
#   Exit status: COMMAND's exit status (bash's 128+N when a signal ended it, 127 when it was not
#   found); 124 when the timeout struck; 125 when the harness failed (UML or a tool missing, a
#   module that would not load, the guest ending before COMMAND did), with the reason on stderr.
#   Whenever 124 or 125 is returned, a line starting "uml-run: " says why.
#
#   Knobs (environment): LDM_UML_KERNEL, the UML kernel binary (default linux.uml);
#   LDM_UML_MEM, the guest's memory (default 256M); LDM_UML_KEEP=1 keeps the run's temporary
#   directory (its path is printed) for a look at init, console.log, stdout, stderr, result.
#
#   Several runs may go at once (ctest -j): each has its own temporary directory (mktemp under
#   $TMPDIR or /tmp), UML umid and uml_dir inside it, and nothing else is shared or left behind.
#   The guest's memory file goes to /dev/shm when it has room for it, else to $TMPDIR or /tmp.
#
# How it works: the guest's init is a bash script written into the temporary directory
# (init=...), which mounts /proc and /sys, loads the modules with modprobe, makes the vcan links
# with ip, runs COMMAND with its output redirected to files in that directory, writes
# "exit STATUS" (or "fail REASON") to its file result, syncs (hostfs writes go through the
# guest's page cache) and powers off through /proc/sysrq-trigger ("o"): the host process ends
# about 0.1 s later. The host reads result after the UML process has ended. A guest-side
# watchdog also powers the guest off a little after the timeout, should this script be killed.
#
# Measured on the shared 2-core development machine (Debian 12, UML 6.1.176, mem=256M), as
# LDM_UML_BOOT_TO_COMMAND_MS: boot to COMMAND 3.3 .. 4.1 s when the machine is otherwise lightly
# loaded (the kernel reaches init after about 2.3 s; the mounts, modprobe of the five modules and
# ip take about 0.5 s more); 4.7 .. 9.8 s alone while other builds kept both cores busy (load
# average 3.5 .. 4.6), 6.4 .. 13.4 s for each of two or three runs at once on top of that (load
# average up to 6). COMMAND's end to this script's exit: 0.4 .. 0.9 s (sync, power off, reading
# back). A run costs about 4 s of CPU (2.4 s user, 1.5 s system) besides COMMAND's own.
set -euo pipefail

prog=uml-run
die() { # die STATUS MESSAGE: a harness failure
  echo "$prog: $2" >&2
  exit "$1"
}
usage() { # usage STATUS: the interface part of the header above, on stdout for --help
  if [ "$1" -eq 0 ]; then exec 3>&1; else exec 3>&2; fi
  sed -n '/^# Usage:/,/^# How it works/p' "$0" | sed '$d; s/^# \{0,1\}//' >&3
  exit "$1"
}

nvcan=1
timeout_s=120
while [ $# -gt 0 ]; do
  case "$1" in
    --vcan) [ $# -ge 2 ] || usage 125; nvcan=$2; shift 2 ;;
    --vcan=*) nvcan=${1#*=}; shift ;;
    --timeout) [ $# -ge 2 ] || usage 125; timeout_s=$2; shift 2 ;;
    --timeout=*) timeout_s=${1#*=}; shift ;;
    -h | --help) usage 0 ;;
    --) shift; break ;;
    -*) echo "$prog: unknown option $1" >&2; usage 125 ;;
    *) break ;;
  esac
done
[ $# -ge 1 ] || usage 125
if ! [[ "$nvcan" =~ ^[0-9]+$ && "$nvcan" -le 16 ]]; then
  die 125 "--vcan wants 0..16, not '$nvcan'"
fi
if ! [[ "$timeout_s" =~ ^[0-9]+$ && "$timeout_s" -ge 1 ]]; then
  die 125 "--timeout wants a whole number of seconds >= 1, not '$timeout_s'"
fi

# What the guest needs, checked on the host: the guest's root is the host's filesystem.
kernel_name=${LDM_UML_KERNEL:-linux.uml}
kernel=$(command -v "$kernel_name" 2>/dev/null) ||
  die 125 "UML kernel '$kernel_name' not found: install user-mode-linux (scripts/setup-debian.sh does)"
kver=$("$kernel" --version 2>/dev/null | head -n 1) || kver=""
[ -n "$kver" ] || die 125 "'$kernel --version' printed no kernel version: is it a UML kernel?"
moddir=/usr/lib/uml/modules/$kver
if [ ! -d "$moddir" ]; then
  present=$(shopt -s nullglob; trees=(/usr/lib/uml/modules/*); echo "${trees[*]:-none}")
  die 125 "no module tree $moddir for UML kernel $kver (present: $present): install user-mode-linux (scripts/setup-debian.sh does)"
fi
sbin_path=/usr/sbin:/usr/bin:/sbin:/bin
for tool in modprobe:kmod ip:iproute2 bash:bash sync:coreutils; do
  PATH=$sbin_path command -v "${tool%%:*}" >/dev/null ||
    die 125 "'${tool%%:*}' not found (needed inside UML): install ${tool#*:} (scripts/setup-debian.sh does)"
done

mem=${LDM_UML_MEM:-256M}
[[ "$mem" =~ ^[0-9]+[kKmMgG]?$ ]] || die 125 "LDM_UML_MEM wants a size such as 256M, not '$mem'"
cwd=$(pwd -P)

# The run's directory: on a path the guest sees as the host does (not under /dev, /proc or /sys,
# which are the guest's own) and with no blank (it goes on the kernel's command line).
tmp_base=${TMPDIR:-/tmp}
case "$tmp_base" in /dev | /dev/* | /proc | /proc/* | /sys | /sys/* | *[[:space:]]*) tmp_base=/tmp ;; esac
run_dir=$(mktemp -d "$tmp_base/ldm-uml.XXXXXXXX") || die 125 "cannot make a temporary directory in $tmp_base"
run_dir=$(cd "$run_dir" && pwd -P)
case "$run_dir" in
  *[[:space:]]* | /dev/* | /proc/* | /sys/*) rm -rf "$run_dir"; die 125 "unusable temporary directory $run_dir" ;;
esac
uml_pid=""
watchdog_pid=""
# shellcheck disable=SC2317 # called by the trap
cleanup() {
  if [ -n "$watchdog_pid" ]; then kill "$watchdog_pid" 2>/dev/null || true; fi
  if [ -n "$uml_pid" ]; then kill -KILL -- "-$uml_pid" 2>/dev/null || true; fi
  if [ "${LDM_UML_KEEP:-0}" = 1 ]; then
    echo "$prog: kept $run_dir" >&2
  else
    rm -rf "$run_dir"
  fi
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM HUP

# Where UML keeps its memory file: /dev/shm (tmpfs) when it has room, else a disk directory.
mem_kib=${mem%[kKmMgG]}
case "$mem" in *[kK]) ;; *[mM]) mem_kib=$((mem_kib * 1024)) ;; *[gG]) mem_kib=$((mem_kib * 1048576)) ;;
  *) mem_kib=$((mem_kib / 1024)) ;; esac
mem_dir=$tmp_base
if [ -w /dev/shm ] && shm_kib=$(df -Pk /dev/shm 2>/dev/null | awk 'NR == 2 { print $4 }') &&
  [ -n "$shm_kib" ] && [ "$shm_kib" -gt $((mem_kib + 65536)) ]; then
  mem_dir=/dev/shm
fi

# COMMAND's environment and command line, quoted for the guest's bash.
q() { printf '%q ' "$@"; }
path=$PATH
for d in /usr/sbin /sbin; do
  case ":$path:" in *":$d:"*) ;; *) path=$path:$d ;; esac
done
cmd_env=("PATH=$path" LDM_UML=1)
for v in HOME LANG LC_ALL TZ; do
  if [ -n "${!v+set}" ]; then cmd_env+=("$v=${!v}"); fi
done
while IFS= read -r v; do
  case "$v" in LDM_UML | LDM_UML_BOOT_TO_COMMAND_MS) continue ;; esac
  cmd_env+=("$v=${!v}")
done < <(compgen -e | grep '^LDM_' || true)

# The guest's fstab, /dev links and ip commands, in the run's directory.
printf '%s\n' "sysfs /sys sysfs defaults 0 0" "devpts /dev/pts devpts defaults,X-mount.mkdir 0 0" \
  "tmpfs /dev/shm tmpfs defaults,X-mount.mkdir 0 0" >"$run_dir/fstab"
mkdir -p "$run_dir/dev" "$run_dir/modprobe.d" "$run_dir/modroot/lib/modules"
ln -s "$moddir" "$run_dir/modroot/lib/modules/$kver"
ln -s /proc/self/fd "$run_dir/dev/fd"
ln -s /proc/self/fd/0 "$run_dir/dev/stdin"
ln -s /proc/self/fd/1 "$run_dir/dev/stdout"
ln -s /proc/self/fd/2 "$run_dir/dev/stderr"
{
  echo "link set lo up"
  for ((i = 0; i < nvcan; i++)); do
    echo "link add dev vcan$i type vcan"
    echo "link set vcan$i up"
  done
} >"$run_dir/ip.batch"

start_us=${EPOCHREALTIME/[.,]/}
# The guest's init: everything here runs inside UML as PID 1. Its own output goes to the
# console (console.log on the host); COMMAND's goes to files.
cat >"$run_dir/init" <<EOF
#!/bin/bash
# Generated by uml-run.sh: the init of one UML run.
export PATH=$sbin_path
run_dir=$(q "$run_dir")
moddir=$(q "$moddir")
kver=$(q "$kver")
nvcan=$nvcan
modules="can-dev can can-raw can-bcm vcan"
start_us=$start_us
guard_s=$((timeout_s + 10))
cwd=$(q "$cwd")
cmd_env=($(q "${cmd_env[@]}"))
cmd=($(q "$@"))
EOF
cat >>"$run_dir/init" <<'EOF'
off() { # off: flush hostfs writes, then power off at once
  sync
  echo o >/proc/sysrq-trigger
  sleep 30
}
fail() { # fail REASON: the harness failed inside the guest
  local reason=$*
  printf 'fail %s\n' "${reason//$'\n'/; }" >"$run_dir/result"
  echo "uml-run init: $*"
  off
}
mount -t proc proc /proc || fail "cannot mount /proc"
# Should the host side die, the guest still ends: power off a little after the host's timeout.
(sleep "$guard_s"; echo "uml-run init: guard timeout"; off) </dev/null >/dev/null 2>&1 &
# Every program started costs about 50 ms in UML: few of them, and bash builtins where it can.
err=$(mount -a -T "$run_dir/fstab" 2>&1) || fail "cannot mount /sys, /dev/pts or /dev/shm: $err"
# /dev is the guest's devtmpfs: add the links programs expect besides the device nodes.
cp -a "$run_dir/dev/." /dev/ || fail "cannot add /dev/fd, /dev/stdin, /dev/stdout, /dev/stderr"
# Partial output reaches the host within about a second (what a timeout still shows).
echo 100 >/proc/sys/vm/dirty_writeback_centisecs
echo 100 >/proc/sys/vm/dirty_expire_centisecs
echo ldm-uml >/proc/sys/kernel/hostname

read -r release </proc/sys/kernel/osrelease
[ "$release" = "$kver" ] || fail "kernel says $release, expected $kver (module tree $moddir)"
# modprobe, one program for all (insmod each would cost 5 starts), with the UML tree as its
# modules directory (through a link, run_dir/modroot/lib/modules/VERSION) and no host config.
err=$(modprobe -C "$run_dir/modprobe.d" -d "$run_dir/modroot" -a $modules 2>&1) || {
  missing=""
  for m in $modules; do
    grep -q "^${m//-/_} " /proc/modules || missing+=" $m"
  done
  fail "CAN modules from $moddir would not load (not loaded:${missing:- none}): $err"
}
err=$(ip -batch "$run_dir/ip.batch" 2>&1) || fail "cannot set up lo and $nvcan vcan link(s) (ip -batch $run_dir/ip.batch): $err"

cd "$cwd" || fail "cannot enter the working directory $cwd inside UML (its /dev, /proc, /sys are its own)"
now_us=${EPOCHREALTIME/[.,]/}
boot_ms=$(((now_us - start_us) / 1000))
env -i "${cmd_env[@]}" LDM_UML_BOOT_TO_COMMAND_MS="$boot_ms" "${cmd[@]}" \
  </dev/null >"$run_dir/stdout" 2>"$run_dir/stderr"
echo "exit $?" >"$run_dir/result"
off
EOF
chmod +x "$run_dir/init"

# The UML process in a session (and process group) of its own: the timeout kills that group.
TMPDIR=$mem_dir setsid "$kernel" "mem=$mem" "umid=ldm-${run_dir##*.}" "uml_dir=$run_dir" \
  rootfstype=hostfs rootflags=/ rw "init=$run_dir/init" con0=null,fd:1 con=null ssl=null \
  printk.time=1 </dev/null >"$run_dir/console.log" 2>&1 &
uml_pid=$!
(
  trap 'kill "$sleep_pid" 2>/dev/null; exit 0' TERM
  sleep "$timeout_s" &
  sleep_pid=$!
  wait "$sleep_pid"
  touch "$run_dir/timed_out"
  kill -KILL -- "-$uml_pid" 2>/dev/null || kill -KILL "$uml_pid" 2>/dev/null
  if ! kill -0 "$$" 2>/dev/null; then rm -rf "$run_dir"; fi # this script was killed: clean up
) </dev/null >/dev/null 2>&1 &
watchdog_pid=$!
uml_status=0
{ wait "$uml_pid" || uml_status=$?; } 2>/dev/null # no "Killed" line from bash after a timeout
kill "$watchdog_pid" 2>/dev/null || true
wait "$watchdog_pid" 2>/dev/null || true
watchdog_pid=""
kill -KILL -- "-$uml_pid" 2>/dev/null || true # helpers left over (none when it powered off)
uml_pid=""
end_us=${EPOCHREALTIME/[.,]/}

show_output() {
  if [ -s "$run_dir/stdout" ]; then cat "$run_dir/stdout"; fi
  if [ -s "$run_dir/stderr" ]; then cat "$run_dir/stderr" >&2; fi
}
show_console() {
  echo "$prog: last lines of the UML console ($run_dir/console.log):" >&2
  tail -n 40 "$run_dir/console.log" | sed 's/^/  | /' >&2
}
result=""
if [ -f "$run_dir/result" ]; then result=$(head -n 1 "$run_dir/result"); fi
if [ -e "$run_dir/timed_out" ]; then
  show_output
  show_console
  die 124 "timeout: '$*' did not finish within ${timeout_s} s (boot included); UML process tree killed"
fi
case "$result" in
  "exit "*)
    show_output
    exit "${result#exit }"
    ;;
  "fail "*)
    show_output
    show_console
    die 125 "${result#fail }"
    ;;
  *)
    show_output
    show_console
    die 125 "UML (pid exit status $uml_status) ended after $(((end_us - start_us) / 1000)) ms without '$*' finishing"
    ;;
esac
