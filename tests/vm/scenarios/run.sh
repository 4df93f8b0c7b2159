#!/usr/bin/env bash
# A whole experiment on vcan0: candump, then srx-sim-ecu, then srx-controller
# (recording), until the controller exits and the ECU after it; then the capture
# is stopped. See common.sh for what lands in OUT.
#
# usage: run.sh OUT EXPERIMENT CLOCK [TIMEOUT_S]
#   CLOCK: lockstep or realtime (both processes); TIMEOUT_S bounds the controller's
#   run (default 240).
OUT="${1:?usage: run.sh OUT EXPERIMENT CLOCK [TIMEOUT_S]}"
exp="${2:?usage: run.sh OUT EXPERIMENT CLOCK [TIMEOUT_S]}"
clock="${3:?usage: run.sh OUT EXPERIMENT CLOCK [TIMEOUT_S]}"
limit="${4:-240}"
. "$(dirname "${BASH_SOURCE[0]}")/common.sh"

prepare_out
start_capture
start_ecu "$exp" "$clock"
start_controller "$exp" "$clock"
finish_ctl "$limit"
stop_ecu "$clock"
stop_capture
