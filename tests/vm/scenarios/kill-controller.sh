#!/usr/bin/env bash
# The controller dies mid-run: candump, srx-sim-ecu and srx-controller (both
# realtime: a lockstep ECU's time, and so its watchdog, moves only with Sync),
# then SIGKILL to the controller once it has driven the arm for AFTER_S seconds;
# the ECU runs on to the end of the experiment. See common.sh for what lands in OUT.
#
# usage: kill-controller.sh OUT EXPERIMENT [AFTER_S]   (AFTER_S default 1)
OUT="${1:?usage: kill-controller.sh OUT EXPERIMENT [AFTER_S]}"
exp="${2:?usage: kill-controller.sh OUT EXPERIMENT [AFTER_S]}"
after="${3:-1}"
. "$(dirname "${BASH_SOURCE[0]}")/common.sh"

prepare_out
start_capture
start_ecu "$exp" realtime
start_controller "$exp" realtime
wait_enabled
sleep "$after"
kill -KILL "$ctl_pid" 2>/dev/null || fail "the controller had already exited before SIGKILL"
step "controller sent SIGKILL"
finish_ctl 10
finish_ecu 60
stop_capture
