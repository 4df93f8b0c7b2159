#!/usr/bin/env bash
# The interface goes away under the controller: candump, srx-sim-ecu,
# srx-controller (recording), then `ip link set IFACE down` once the controller
# has driven the arm for AFTER_S seconds; the interface comes back up after both
# processes have exited, so that the capture can be closed. See common.sh for what
# lands in OUT.
#
# usage: iface-down.sh OUT EXPERIMENT CLOCK [AFTER_S]   (AFTER_S default 0.5)
OUT="${1:?usage: iface-down.sh OUT EXPERIMENT CLOCK [AFTER_S]}"
exp="${2:?usage: iface-down.sh OUT EXPERIMENT CLOCK [AFTER_S]}"
clock="${3:?usage: iface-down.sh OUT EXPERIMENT CLOCK [AFTER_S]}"
after="${4:-0.5}"
. "$(dirname "${BASH_SOURCE[0]}")/common.sh"

prepare_out
start_capture
start_ecu "$exp" "$clock"
start_controller "$exp" "$clock"
wait_enabled
sleep "$after"
kill -0 "$ctl_pid" 2>/dev/null || fail "the controller had already exited before the interface went down"
ip link set "$iface" down || fail "ip link set $iface down failed"
step "interface down"
finish_ctl 60
kill -TERM "$ecu_pid" 2>/dev/null || true
finish_ecu 30
ip link set "$iface" up || fail "ip link set $iface up failed"
step "interface up"
stop_capture
