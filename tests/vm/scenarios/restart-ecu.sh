#!/usr/bin/env bash
# The ECU restarts mid-run (the fault campaign's "ECU restarts" row on a real
# vcan0): candump, srx-sim-ecu and srx-controller (both realtime), then SIGKILL
# to the ECU once the controller has driven the arm for AFTER_S seconds, and a
# new srx-sim-ecu OFF_S later, as after a power cycle. The restarted ECU powers
# up latched (Fault PowerUp); the controller, faulted by then, must not enable it
# again. See common.sh for what lands in OUT; the first ECU's log is ecu.stderr
# (ecu.rc: 137), the restarted one's ecu2.stderr (ecu2.rc).
#
# usage: restart-ecu.sh OUT EXPERIMENT [AFTER_S [OFF_S]]   (defaults 1 and 0.05)
OUT="${1:?usage: restart-ecu.sh OUT EXPERIMENT [AFTER_S [OFF_S]]}"
exp="${2:?usage: restart-ecu.sh OUT EXPERIMENT [AFTER_S [OFF_S]]}"
after="${3:-1}"
off="${4:-0.05}"
. "$(dirname "${BASH_SOURCE[0]}")/common.sh"

prepare_out
rm -f "$OUT/ecu2.stderr" "$OUT/ecu2.rc"
start_capture
start_ecu "$exp" realtime
start_controller "$exp" realtime
wait_enabled
sleep "$after"
kill -KILL "$ecu_pid" 2>/dev/null || fail "the ECU had already exited before SIGKILL"
step "ecu sent SIGKILL"
finish_ecu 10
sleep "$off"
"$ecu_bin" --bus "socketcan:$iface" --experiment "$exp" --clock realtime --seed 8 2>"$OUT/ecu2.stderr" &
ecu_pid=$!
step "ecu restarted (pid $ecu_pid)"
finish_ctl 60
# The restarted ECU reports for a while after the controller has gone: long
# enough for the test to see that it stays latched with the torque off.
sleep 1
kill -TERM "$ecu_pid" 2>/dev/null || true
step "restarted ecu sent SIGTERM"
wait_exit "$ecu_pid" 30
echo "$exit_status" >"$OUT/ecu2.rc"
step "restarted ecu exited ($exit_status)"
ecu_pid=""
stop_capture
