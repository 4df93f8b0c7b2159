#!/usr/bin/env bash
# Issue #15's attack on vcan0: two authenticated lockstep runs of EXPERIMENT
# with the same key and seed, the first unattacked (OUT/clean), the second
# with a third process on the bus (inject.py: forged TorqueCmds, replays of
# captured genuine ones, keyless ControllerCmd Disable and EmergencyStop)
# started once the controller has enabled the arm (OUT/attacked). Each run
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
  start_ecu "$exp" lockstep --key "$key"
  start_controller "$exp" lockstep --key "$key"
  local inj=""
  if [ "$1" = 1 ]; then
    wait_enabled
    python3 "$here/inject.py" "$iface" "$OUT/inject.log" 30 20 5 2>"$OUT/inject.stderr" &
    inj=$!
    step "injector started (pid $inj)"
  fi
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
