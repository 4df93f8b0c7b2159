#!/usr/bin/env bash
# The conformance suite against the simulated ECU on vcan0: candump, then
# srx-sim-ecu (lockstep: its time moves with the suite's Syncs, so a stall of
# the emulated VM cannot fail a step), then srx-ecu-conformance as the bus master
# with a JSON report, until it exits; then the ECU and the capture are stopped.
# Besides what common.sh lists, OUT gets:
#   suite.stdout  the suite's table    suite.stderr  its log    suite.rc  its exit status
#   report.json   the suite's report (every step: name, result, detail)
#
#   key.hex       with CONFORMANCE_KEYED=1: the key both were given
#
# usage: [CONFORMANCE_KEYED=1] conformance.sh OUT EXPERIMENT [TIMEOUT_S [SUITE-ARGS...]]
#   TIMEOUT_S bounds the suite's run (default 240). CONFORMANCE_KEYED=1: a
#   fresh random key, given to both with --key (authenticated commands).
OUT="${1:?usage: conformance.sh OUT EXPERIMENT [TIMEOUT_S [SUITE-ARGS...]]}"
exp="${2:?usage: conformance.sh OUT EXPERIMENT [TIMEOUT_S [SUITE-ARGS...]]}"
limit="${3:-240}"
shift $(($# < 3 ? $# : 3))
. "$(dirname "${BASH_SOURCE[0]}")/common.sh"
suite_bin="$bin/srx-ecu-conformance"

prepare_out
rm -f "$OUT/report.json"
[ -x "$suite_bin" ] || fail "$suite_bin is missing (build it: cargo build -p srx-ecu-conformance)"
key_args=()
if [ "${CONFORMANCE_KEYED:-0}" = 1 ]; then
  key="$OUT/key.hex"
  (umask 077 && od -An -tx1 -N16 /dev/urandom | tr -d ' \n' >"$key") || fail "cannot write $key"
  chmod 600 "$key"
  key_args=(--key "$key")
  step "key written (both get --key)"
fi
start_capture
start_ecu "$exp" lockstep "${key_args[@]}"
# An answer under emulation can take long: wait up to 3 s for it (it costs time
# only when a frame is missing).
"$suite_bin" --bus "socketcan:$iface" --report "$OUT/report.json" --answer-timeout-ms 3000 "${key_args[@]}" "$@" \
  >"$OUT/suite.stdout" 2>"$OUT/suite.stderr" &
# The suite is this scenario's bus master: cleanup() ends it as it would the controller.
ctl_pid=$!
step "suite started (pid $ctl_pid)"
wait_exit "$ctl_pid" "$limit"
echo "$exit_status" >"$OUT/suite.rc"
step "suite exited ($exit_status)"
ctl_pid=""
kill -TERM "$ecu_pid" 2>/dev/null || true
step "ecu sent SIGTERM"
finish_ecu 30
stop_capture
