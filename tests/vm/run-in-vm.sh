#!/usr/bin/env bash
# Runs one command on a real vcan0: boots a stock Debian kernel in qemu (software
# emulation), loads the CAN modules, creates vcan0, and runs CMD chrooted into the
# host's root (read-only) in the same working directory, with the host's binaries.
# CMD's stdout and stderr come back to this script's stdout and stderr, and this
# script exits with CMD's exit status.
#
# usage: run-in-vm.sh [options] -- CMD [ARGS...]
#   --timeout S          whole VM run, boot included (default 300)
#   --mem M              guest memory in MiB (default 1024)
#   --cpus N             guest CPUs (default 2)
#   --out DIR            writable host dir, mounted at the same path inside (repeatable;
#                        created if missing). Everything else of the host is read-only;
#                        /tmp, /run, /var/tmp and /dev/shm are the guest's own tmpfs.
#   --share DIR          host dir under /tmp to keep visible (read-only) despite the
#                        guest's tmpfs on /tmp (repeatable; the working dir always is)
#   --env NAME[=VALUE]   pass NAME (from here, or with VALUE) into CMD's environment
#   --results DIR        keep the run's files in DIR (stdout, stderr, status, timing,
#                        console.log, harness_error); default: a temp dir, removed
#   --quiet              don't copy CMD's output here (read it from --results)
#   --direct-if-possible if this host can create vcan devices (a developer's laptop),
#                        run CMD here directly on vcan0 (created if missing) instead
# Passed into CMD's environment: PATH (the host's, then the system dirs), HOME, USER,
# LANG, LC_ALL, TZ, TERM, NO_COLOR, RUST_*, CARGO_*, SRX_*, and the --env ones.
#
# Exit status: CMD's status; 124 if the VM did not finish within --timeout; 125 if
# the harness failed (not set up: run tests/vm/setup.sh; a module, mount or vcan0
# failed in the guest; qemu failed) -- with a message and the guest console's tail.
# Environment: SRX_VM_CACHE (default tests/vm/cache beside this script);
# SRX_VM_APPEND replaces "quiet loglevel=4" on the kernel command line (e.g.
# SRX_VM_APPEND=loglevel=7 to see every kernel message in console.log).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cache="${SRX_VM_CACHE:-$here/cache}"
prog="run-in-vm"

timeout_s=300
mem=1024
cpus=2
outs=()
shares=()
envs=()
results=""
quiet=0
direct=0

die() { # message; harness failure
  echo "$prog: error: $*" >&2
  if [ -n "${rdir:-}" ] && [ -d "$rdir" ]; then echo "$*" >"$rdir/harness_error" 2>/dev/null || true; fi
  exit 125
}
usage() {
  awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"
}
need_arg() { [ "$#" -ge 2 ] || die "$1 needs a value (see --help)"; }
while [ "$#" -gt 0 ]; do
  case "$1" in
    --timeout) need_arg "$@"; timeout_s="$2"; shift 2 ;;
    --mem) need_arg "$@"; mem="$2"; shift 2 ;;
    --cpus) need_arg "$@"; cpus="$2"; shift 2 ;;
    --out) need_arg "$@"; outs+=("$2"); shift 2 ;;
    --share) need_arg "$@"; shares+=("$2"); shift 2 ;;
    --env) need_arg "$@"; envs+=("$2"); shift 2 ;;
    --results) need_arg "$@"; results="$2"; shift 2 ;;
    --quiet) quiet=1; shift ;;
    --direct-if-possible) direct=1; shift ;;
    -h | --help) usage; exit 0 ;;
    --) shift; break ;;
    *) die "unknown argument '$1' (the command goes after --; see --help)" ;;
  esac
done
[ "$#" -gt 0 ] || die "no command given (usage: run-in-vm.sh [options] -- CMD [ARGS...])"
[[ "$timeout_s" =~ ^[0-9]+$ ]] && [ "$timeout_s" -gt 0 ] || die "--timeout wants whole seconds > 0, got '$timeout_s'"
[[ "$mem" =~ ^[0-9]+$ ]] && [ "$mem" -ge 128 ] || die "--mem wants MiB >= 128, got '$mem'"
[[ "$cpus" =~ ^[0-9]+$ ]] && [ "$cpus" -ge 1 ] || die "--cpus wants a count >= 1, got '$cpus'"

# Paths the guest's shell handles: absolute, no spaces or shell specials.
safe_path() { # path what
  [[ "$1" =~ ^/[A-Za-z0-9._/@+=,:~-]*$ ]] ||
    die "$2 '$1': the VM harness needs an absolute path of letters, digits and ._/@+=,:~- only"
}

# ------------------------------------------------------------- results dir
if [ -n "$results" ]; then
  mkdir -p "$results" || die "cannot create --results $results"
  rdir="$(cd "$results" && pwd -P)"
  rm -f "$rdir"/{stdout,stderr,status,status.tmp,timing,harness_error,console.log,job.sh,vm.conf}
  keep_results=1
else
  rdir="$(mktemp -d "${TMPDIR:-/tmp}/srx-vm-run.XXXXXX")" || die "cannot create a temp dir"
  keep_results=0
fi
safe_path "$rdir" "results dir"
: >"$rdir/stdout"
: >"$rdir/stderr"

declare -a outs_abs=()
for o in "${outs[@]+"${outs[@]}"}"; do
  mkdir -p "$o" || die "cannot create --out $o"
  a="$(cd "$o" && pwd -P)"
  safe_path "$a" "--out"
  outs_abs+=("$a")
done

cwd="$(pwd -P)"
tmp_shares=()
for s in "$cwd" "${shares[@]+"${shares[@]}"}"; do
  a="$(cd "$s" 2>/dev/null && pwd -P)" || die "--share $s: no such dir"
  case "$a" in
    /tmp | /tmp/*) safe_path "$a" "dir under /tmp to keep visible"; tmp_shares+=("$a") ;;
  esac
done

# ------------------------------------------------------------- the job
# A bash script run inside the chroot (or here, with --direct-if-possible) with an
# empty environment: it sets the environment, enters the working dir, runs CMD.
{
  echo "# written by run-in-vm.sh"
  sys_path="/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
  printf 'export PATH=%q\n' "${PATH:+$PATH:}$sys_path"
  while IFS= read -r name; do
    case "$name" in
      HOME | USER | LOGNAME | LANG | LC_ALL | TZ | TERM | NO_COLOR | RUST_* | CARGO_* | SRX_*)
        [ "$name" = SRX_VM_CACHE ] && continue
        printf 'export %s=%q\n' "$name" "${!name}"
        ;;
    esac
  done < <(compgen -e | sort)
  for e in "${envs[@]+"${envs[@]}"}"; do
    name="${e%%=*}"
    [[ "$name" =~ ^[A-Za-z_][A-Za-z0-9_]*$ ]] || die "--env '$e': not a variable name"
    if [[ "$e" == *=* ]]; then
      printf 'export %s=%q\n' "$name" "${e#*=}"
    elif [ -n "${!name+x}" ]; then
      printf 'export %s=%q\n' "$name" "${!name}"
    fi
  done
  printf 'export SRX_VCAN_IFACE=vcan0\n'
  printf 'cd %q || { echo %q >&2; echo %q >%q; exit 125; }\n' "$cwd" \
    "$prog: the working dir $cwd is not visible in the VM" \
    "the working dir $cwd is not visible in the VM" "$rdir/harness_error"
  printf 'exec'
  printf ' %q' "$@"
  printf '\n'
} >"$rdir/job.sh"

# ------------------------------------------------------------- output
copy_pids=()
start_copy() { # pid to follow
  if [ "$quiet" = 0 ]; then
    tail -n +1 -s 0.2 --pid="$1" -f "$rdir/stdout" &
    copy_pids+=("$!")
    tail -n +1 -s 0.2 --pid="$1" -f "$rdir/stderr" >&2 &
    copy_pids+=("$!")
  fi
}
wait_copy() {
  for p in "${copy_pids[@]+"${copy_pids[@]}"}"; do wait "$p" || true; done
}
cleanup() {
  if [ "$keep_results" = 0 ] && [ -n "${rdir:-}" ]; then rm -rf "$rdir"; fi
}
trap cleanup EXIT
on_signal() {
  echo "$prog: interrupted" >&2
  for p in ${jpid:-} ${qpid:-} "${copy_pids[@]+"${copy_pids[@]}"}"; do kill "$p" 2>/dev/null || true; done
  exit 130
}
trap on_signal INT TERM

report_status() { # how it ran; exits
  if [ -s "$rdir/status" ]; then
    rc="$(cat "$rdir/status")"
    if [ -s "$rdir/harness_error" ]; then
      echo "$prog: error: $(cat "$rdir/harness_error")" >&2
      exit 125
    fi
    exit "$rc"
  fi
  return 0
}

# ------------------------------------------------------------- direct mode
host_has_vcan() {
  local probe="vcanprobe$$"
  ip link add dev "$probe" type vcan >/dev/null 2>&1 || return 1
  ip link delete dev "$probe" >/dev/null 2>&1 || true
  return 0
}
if [ "$direct" = 1 ] && command -v ip >/dev/null 2>&1 && host_has_vcan; then
  if ! ip link show dev vcan0 >/dev/null 2>&1; then
    ip link add dev vcan0 type vcan || die "cannot create vcan0 on this host"
  fi
  ip link set up vcan0 || die "cannot bring up vcan0 on this host"
  echo "$prog: this host has vcan: running directly on its vcan0" >&2
  started=$(date +%s%N)
  set +e
  timeout --kill-after=5 "$timeout_s" env -i /bin/bash --noprofile --norc "$rdir/job.sh" \
    </dev/null >>"$rdir/stdout" 2>>"$rdir/stderr" &
  jpid=$!
  start_copy "$jpid"
  wait "$jpid"
  rc=$?
  set -e
  wait_copy
  echo "mode=direct wall_ms=$((($(date +%s%N) - started) / 1000000))" >"$rdir/timing"
  if [ "$rc" = 124 ]; then
    echo "$prog: error: the command did not finish within $timeout_s s" >&2
    exit 124
  fi
  [ -s "$rdir/harness_error" ] && die "$(cat "$rdir/harness_error")"
  exit "$rc"
fi

# ------------------------------------------------------------- VM mode
kernel="$cache/kernel/vmlinuz"
# the uncompressed kernel boots faster (PVH entry: no decompression under emulation)
[ -s "$cache/kernel/vmlinux" ] && kernel="$cache/kernel/vmlinux"
initrd="$cache/initramfs.cpio"
for f in "$kernel" "$initrd"; do
  [ -s "$f" ] || die "the VM harness is not set up ($f missing): run bash tests/vm/setup.sh"
done
command -v qemu-system-x86_64 >/dev/null 2>&1 ||
  die "qemu-system-x86_64 not found: run bash tests/vm/setup.sh"

{
  echo "RESULTS_PATH=$rdir"
  echo "OUT_PATHS='${outs_abs[*]+"${outs_abs[*]}"}'"
  echo "TMP_SHARES='${tmp_shares[*]+"${tmp_shares[*]}"}'"
} >"$rdir/vm.conf"

qemu=(qemu-system-x86_64
  -accel tcg -cpu max -smp "$cpus" -m "$mem"
  -nodefaults -no-user-config -display none -no-reboot
  -kernel "$kernel" -initrd "$initrd"
  -append "console=ttyS0 panic=-1 ${SRX_VM_APPEND:-quiet loglevel=4} 8250.nr_uarts=1 mitigations=off"
  -serial "file:$rdir/console.log"
  -virtfs "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap"
  -virtfs "local,path=$rdir,mount_tag=results,security_model=none")
i=0
for o in "${outs_abs[@]+"${outs_abs[@]}"}"; do
  qemu+=(-virtfs "local,path=$o,mount_tag=out$i,security_model=none")
  i=$((i + 1))
done

console_tail() {
  if [ -s "$rdir/console.log" ]; then
    echo "$prog: last lines of the guest console:" >&2
    tail -n 25 "$rdir/console.log" | sed 's/^/  | /' >&2
  else
    echo "$prog: the guest console printed nothing" >&2
  fi
}

started=$(date +%s%N)
set +e
timeout --kill-after=5 "$timeout_s" "${qemu[@]}" </dev/null >"$rdir/qemu.log" 2>&1 &
qpid=$!
start_copy "$qpid"
wait "$qpid"
qrc=$?
set -e
wait_copy
wall_ms=$((($(date +%s%N) - started) / 1000000))
echo "mode=vm wall_ms=$wall_ms $(cat "$rdir/timing" 2>/dev/null || true)" >"$rdir/timing"

if [ "$qrc" = 124 ] || [ "$qrc" = 137 ]; then
  echo "$prog: error: the VM did not finish within $timeout_s s (boot + command); the command's output so far is above" >&2
  console_tail
  echo "timeout after $timeout_s s" >"$rdir/harness_error"
  exit 124
fi
report_status
# no status: the guest never reported
if [ -s "$rdir/harness_error" ]; then
  echo "$prog: error: in the guest: $(cat "$rdir/harness_error")" >&2
else
  msg="the VM stopped (qemu exit $qrc) without reporting the command's exit status"
  echo "$prog: error: $msg" >&2
  echo "$msg" >"$rdir/harness_error"
fi
if [ -s "$rdir/qemu.log" ]; then
  echo "$prog: qemu said:" >&2
  sed 's/^/  | /' "$rdir/qemu.log" | tail -n 10 >&2
fi
console_tail
exit 125
