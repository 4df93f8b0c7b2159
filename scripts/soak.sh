#!/usr/bin/env bash
# The soak (issue #15): one long in-process run of the controller and the
# simulated ECU on the memory bus with recording on, printing RSS (start, end,
# max), the cycle clock against k T, the recorder's queue depth and, in
# realtime, the loop's period jitter beside a bare sleep loop's floor measured
# in the same run. Manual: it is not part of scripts/test-all.sh.
#
#   bash scripts/soak.sh                  # 10 million lockstep cycles (~5.5 h of experiment time)
#   bash scripts/soak.sh lockstep 100000  # a shorter lockstep run
#   bash scripts/soak.sh realtime 1800    # 30 minutes at wall-clock pace
#
# The recording goes to target/soak/<mode>/ and is deleted at the end unless
# SOAK_KEEP=1 (10 M cycles write several GB). Runs at nice 10.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-lockstep}
case "$mode" in
    lockstep) arg=(--cycles "${2:-10000000}") ;;
    realtime) arg=(--seconds "${2:-1800}") ;;
    *) echo "soak.sh: mode must be lockstep or realtime, not '$mode'" >&2; exit 1 ;;
esac
target=${CARGO_TARGET_DIR:-target}
cargo build --release -q -p srx-tests --bin srx-soak
out="$target/soak/$mode"
rm -rf "$out"
status=0
nice -n 10 "$target/release/srx-soak" "$mode" "${arg[@]}" --out "$out" || status=$?
du -sh "$out" 2>/dev/null || true
if [ "${SOAK_KEEP:-0}" != 1 ]; then rm -rf "$out"; fi
exit "$status"
