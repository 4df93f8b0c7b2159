#!/usr/bin/env bash
# The browser person over two processes on vcan0: srx-sim-ecu --clock lockstep
# --person browser serves the person page, srx-controller run --clock paced runs
# the experiment at wall-clock pace; while it runs, the page's GET /state and
# GET /setup are fetched (bash's /dev/tcp, no client needed) into OUT/state.http
# and OUT/setup.http. Completion, not timing, is judged on the host.
#
# usage: browser.sh OUT EXPERIMENT [TIMEOUT_S]
OUT="${1:?usage: browser.sh OUT EXPERIMENT [TIMEOUT_S]}"
exp="${2:?usage: browser.sh OUT EXPERIMENT [TIMEOUT_S]}"
limit="${3:-240}"
. "$(dirname "${BASH_SOURCE[0]}")/common.sh"

http_get() { # path file
  local path="$1" file="$2"
  exec 3<>/dev/tcp/127.0.0.1/8080 || return 1
  printf 'GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n' "$path" >&3
  cat <&3 >"$file"
  exec 3<&-
  [ -s "$file" ]
}

prepare_out
start_capture
start_ecu "$exp" lockstep --person browser --http 127.0.0.1:8080
start_controller "$exp" paced
wait_enabled
http_get /setup "$OUT/setup.http" || fail "GET /setup on the person page failed"
http_get /state "$OUT/state.http" || fail "GET /state on the person page failed"
step "person page answered /setup and /state"
finish_ctl "$limit"
stop_ecu lockstep
stop_capture
