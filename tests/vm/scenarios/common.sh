# Shared steps of the vcan0 end-to-end scenarios (sourced by the scenario scripts,
# which run inside the VM through tests/vm/run-in-vm.sh; see tests/tests/it/vcan_e2e.rs).
#
# The scenario scripts take: OUT (a writable dir: the files below go there), then
# their own arguments. They read SRX_BIN_DIR (the dir holding srx-controller and
# srx-sim-ecu) and SRX_VCAN_IFACE (default vcan0).
#
# What a scenario leaves in OUT:
#   capture.log     candump -L of the interface: started before the ECU, stopped
#                   after everything else (the independent witness)
#   ecu.stderr      srx-sim-ecu's log;     ecu.rc  its exit status
#   ctl.stdout      srx-controller's summary (statistics, recording, outcome)
#   ctl.stderr      srx-controller's log;  ctl.rc  its exit status (137: SIGKILL)
#   rec/            the controller's --record dir (run.mcap, bus.log)
#   steps.log       what the scenario did, with the guest's uptime
# A scenario exits 0 when it could carry out its steps (the processes' own exit
# statuses are in the .rc files, for the test to judge) and non-zero, with a
# message on stderr, when it could not (a process did not start, a timeout).

set -u

iface="${SRX_VCAN_IFACE:-vcan0}"
bin="${SRX_BIN_DIR:?SRX_BIN_DIR must name the dir holding srx-controller and srx-sim-ecu}"
ctl_bin="$bin/srx-controller"
ecu_bin="$bin/srx-sim-ecu"
# A frame no node of the protocol sends: once candump has written it, it has
# written every frame before it.
sentinel_id="7FF"
sentinel="$sentinel_id#5E471E10"

capture_pid=""
ecu_pid=""
ctl_pid=""

uptime_s() {
  local up _
  read -r up _ </proc/uptime
  echo "$up"
}
step() { echo "$(uptime_s) $*" >>"$OUT/steps.log"; }
fail() {
  echo "scenario: $*" >&2
  step "FAILED: $*"
  cleanup
  [ -f "${capture_tmp:-}" ] && cp "$capture_tmp" "$OUT/capture.log" 2>/dev/null
  exit 1
}
cleanup() {
  for p in $ctl_pid $ecu_pid $capture_pid; do
    kill -KILL "$p" 2>/dev/null || true
  done
}

# Seconds since boot as whole centiseconds (for deadlines: a loop under emulation
# spends far more than its sleeps, so deadlines go by the clock, not by counts).
now_cs() {
  local up _
  read -r up _ </proc/uptime
  echo $((${up%.*} * 100 + 10#${up#*.}))
}

# Waits until COMMAND succeeds, polling every 0.1 s, for at most SECONDS.
wait_for() { # seconds command...
  local end=$(($(now_cs) + $1 * 100))
  shift
  while ! "$@"; do
    [ "$(now_cs)" -lt "$end" ] || return 1
    sleep 0.1
  done
  return 0
}

# Waits for process PID (a child of this shell) to exit, for at most SECONDS, and
# sets exit_status to its status: 124 if it was still running after that (it is
# then killed).
exit_status=""
wait_exit() { # pid seconds
  local pid="$1" end=$(($(now_cs) + $2 * 100))
  while kill -0 "$pid" 2>/dev/null; do
    if [ "$(now_cs)" -ge "$end" ]; then
      kill -KILL "$pid" 2>/dev/null || true
      wait "$pid" 2>/dev/null || true
      exit_status=124
      return
    fi
    sleep 0.1
  done
  exit_status=0
  wait "$pid" || exit_status=$?
}

prepare_out() {
  mkdir -p "$OUT" || {
    echo "scenario: cannot create $OUT" >&2
    exit 1
  }
  rm -rf "$OUT/rec" "$OUT"/*.log "$OUT"/*.rc "$OUT"/*.stdout "$OUT"/*.stderr
  : >"$OUT/steps.log"
  [ -x "$ctl_bin" ] || fail "$ctl_bin is missing (build it: cargo build -p srx-app)"
  [ -x "$ecu_bin" ] || fail "$ecu_bin is missing (build it: cargo build -p srx-app)"
  command -v candump >/dev/null || fail "candump is missing (can-utils; run bash tests/vm/setup.sh)"
  command -v cansend >/dev/null || fail "cansend is missing (can-utils; run bash tests/vm/setup.sh)"
  [ -d "/sys/class/net/$iface" ] || fail "no interface $iface"
  trap cleanup EXIT
}

# Whether a CAN_RAW socket is bound to the interface: candump's receive filter
# shows in /proc/net/can/rcvlist_all once it is (nothing else is on the bus yet).
capture_bound() {
  awk -v d="$iface" '$1 == d { found = 1 } END { exit !found }' /proc/net/can/rcvlist_all 2>/dev/null
}

# candump writes to the guest's tmpfs (a write per frame to the 9p-mounted OUT is
# slow enough under emulation to overflow its socket buffer) with a large receive
# buffer (-r), reports any frames the kernel dropped for it (-d: DROPCOUNT lines,
# which the capture check counts), and keeps going while the interface is down (-D).
capture_tmp="/tmp/srx-capture.$$.log"
start_capture() {
  candump -L -d -D -r 16777216 "$iface" >"$capture_tmp" 2>"$OUT/capture.stderr" &
  capture_pid=$!
  wait_for 20 capture_bound || fail "candump did not bind to $iface within 20 s"
  step "capture started (pid $capture_pid)"
}

# Stops candump after it has written everything: sends the sentinel frame and waits
# until it is in the capture. Where candump has already exited (the interface went
# down), keeps what it wrote.
stop_capture() {
  if ! kill -0 "$capture_pid" 2>/dev/null; then
    local rc=0
    wait "$capture_pid" 2>/dev/null || rc=$?
    step "capture had ended by itself (status $rc)"
    capture_pid=""
  else
    cansend "$iface" "$sentinel" || fail "cansend $iface $sentinel failed"
    wait_for 20 grep -q " $sentinel_id#" "$capture_tmp" ||
      fail "candump did not write the sentinel frame within 20 s"
    kill -INT "$capture_pid" 2>/dev/null || true
    wait "$capture_pid" 2>/dev/null || true
    capture_pid=""
  fi
  cp "$capture_tmp" "$OUT/capture.log" || fail "cannot copy the capture into $OUT"
  step "capture stopped ($(wc -l <"$OUT/capture.log") lines)"
}

ecu_listening_or_gone() {
  grep -q "waiting for Sync" "$OUT/ecu.stderr" 2>/dev/null || ! kill -0 "$ecu_pid" 2>/dev/null
}

start_ecu() { # experiment clock [extra args]
  local exp="$1" clock="$2"
  shift 2
  "$ecu_bin" --bus "socketcan:$iface" --experiment "$exp" --clock "$clock" --seed 7 "$@" 2>"$OUT/ecu.stderr" &
  ecu_pid=$!
  wait_for 60 ecu_listening_or_gone && grep -q "waiting for Sync" "$OUT/ecu.stderr" ||
    fail "srx-sim-ecu did not report 'waiting for Sync': $(tail -n 3 "$OUT/ecu.stderr")"
  step "ecu listening (pid $ecu_pid)"
}

start_controller() { # experiment clock [extra args]
  local exp="$1" clock="$2"
  shift 2
  # --confirm-enable: the scenario confirms enabling for the operator (the
  # arm is the simulated one in this VM, at rest, nobody touching it).
  "$ctl_bin" run --bus "socketcan:$iface" --experiment "$exp" --clock "$clock" --record "$OUT/rec" --confirm-enable "$@" \
    >"$OUT/ctl.stdout" 2>"$OUT/ctl.stderr" &
  ctl_pid=$!
  step "controller started (pid $ctl_pid)"
}

# Whether the controller has enabled the arm, or has exited (then wait_enabled fails).
ctl_enabled_or_gone() {
  grep -q "safety: arming -> enabled" "$OUT/ctl.stderr" 2>/dev/null || ! kill -0 "$ctl_pid" 2>/dev/null
}

wait_enabled() {
  wait_for 60 ctl_enabled_or_gone && grep -q "safety: arming -> enabled" "$OUT/ctl.stderr" ||
    fail "srx-controller did not enable the arm (log line 'safety: arming -> enabled'): $(tail -n 3 "$OUT/ctl.stderr")"
  step "controller enabled"
}

finish_ctl() { # seconds
  wait_exit "$ctl_pid" "$1"
  echo "$exit_status" >"$OUT/ctl.rc"
  step "controller exited ($exit_status)"
  ctl_pid=""
}

finish_ecu() { # seconds
  wait_exit "$ecu_pid" "$1"
  echo "$exit_status" >"$OUT/ecu.rc"
  step "ecu exited ($exit_status)"
  ecu_pid=""
}

# Ends the ECU after the controller has gone. It ends by itself once the
# experiment's time has passed (plus its grace): in realtime with wall time, in
# lockstep with the last Sync (cycle duration/T - 1). After a lockstep run, or
# when the controller ended early, it also gets SIGTERM after a second (a no-op
# if it has already gone).
stop_ecu() { # clock
  if [ "$1" = lockstep ] || [ "$(cat "$OUT/ctl.rc")" != 0 ]; then
    sleep 1
    kill -TERM "$ecu_pid" 2>/dev/null || true
    step "ecu sent SIGTERM"
  fi
  finish_ecu 30
}
