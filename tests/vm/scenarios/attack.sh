#!/usr/bin/env bash
# Issue #15's attack on vcan0: two authenticated lockstep runs of EXPERIMENT
# with the same key and seed, the first unattacked (OUT/clean), the second
# with a third process on the bus (inject.py: forged TorqueCmds, replays of
# captured genuine ones, keyless ControllerCmd Disable and EmergencyStop)
# listening before the ECU starts and attacking from the first Sync on
# (OUT/attacked). Each run
# dir holds what common.sh describes, plus inject.log (the frames the
# attacker sent) in the attacked one.
#
# usage: attack.sh OUT EXPERIMENT [TIMEOUT_S]
ROOT="${1:?usage: attack.sh OUT EXPERIMENT [TIMEOUT_S]}"
exp="${2:?usage: attack.sh OUT EXPERIMENT [TIMEOUT_S]}"
limit="${3:-240}"
here="$(dirname "${BASH_SOURCE[0]}")"
OUT="$ROOT/clean"
. "$here/common.sh"

mkdir -p "$ROOT" || exit 1
key="$ROOT/key.hex"
(umask 077 && od -An -tx1 -N16 /dev/urandom | tr -d ' \n' >"$key") || exit 1
chmod 600 "$key"

one_run() { # attacked: 0 or 1
  prepare_out
  start_capture
  local inj=""
  if [ "$1" = 1 ]; then
    # First, and waited for: python starts slowly under emulation. It
    # attacks from the first Sync on (arming included).
    rm -f "$OUT/inject.log.ready"
    python3 "$here/inject.py" "$iface" "$OUT/inject.log" 20 20 5 2>"$OUT/inject.stderr" &
    inj=$!
    wait_for 120 test -f "$OUT/inject.log.ready" ||
      fail "inject.py did not bind to $iface within 120 s: $(tail -n 3 "$OUT/inject.stderr")"
    step "injector listening (pid $inj)"
  fi
  start_ecu "$exp" lockstep --key "$key"
  start_controller "$exp" lockstep --key "$key"
  finish_ctl "$limit"
  if [ -n "$inj" ]; then
    wait "$inj"
    echo $? >"$OUT/inject.rc"
    step "injector exited ($(cat "$OUT/inject.rc"))"
  fi
  stop_ecu lockstep
  stop_capture
}

one_run 0
OUT="$ROOT/attacked"
one_run 1
