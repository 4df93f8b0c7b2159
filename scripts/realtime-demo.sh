#!/usr/bin/env bash
# Does real time hold in one process? Runs the realtime demo of experiment 2
# (setpoint, 25 s of wall time each) N times and prints how many completed and
# why the others stopped, with each run's worst stalls by thread (summary.json's
# `stalls`). Not part of CI: it takes N x 25 s and its result depends on the
# machine (an idle one should complete at least 19 of 20).
#
#   scripts/realtime-demo.sh                 # 20 runs, release build
#   N=5 scripts/realtime-demo.sh
#   BIN=target/debug/srx-controller N=3 scripts/realtime-demo.sh
#
# The runs' folders stay in OUT (default: a new temporary directory).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${N:-20}
OUT=${OUT:-$(mktemp -d)}
mkdir -p "$OUT"
if [ -z "${BIN:-}" ]; then
    cargo build --release -q -p srx-app --bin srx-controller
    BIN=target/release/srx-controller
fi
completed=0
declare -A why
for i in $(seq 1 "$N"); do
    dir="$OUT/run-$i"
    "$BIN" demo --clock realtime --only setpoint --seed "$i" --out "$dir" >"$dir.stdout" 2>"$dir.stderr" || true
    summary="$dir/setpoint/summary.json"
    if [ ! -f "$summary" ]; then
        outcome="no summary.json: $(tail -n 1 "$dir.stderr")"
    else
        outcome=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["outcome"])' "$summary")
    fi
    stalls=""
    if [ -f "$summary" ]; then
        stalls=$(python3 - "$summary" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
parts = [f"{t['thread']} {t['what'].split(':')[0]}: max {t['max_ms']:.2f} ms, {t['at_least_1_ms']} >= 1 ms"
         for t in s.get("stalls", [])]
parts.append(f"missed {s['missed_cycles']}, late {s['late_cycles']}")
print("; ".join(parts))
EOF
)
    fi
    echo "run $i: $outcome ($stalls)"
    if [ "$outcome" = "completed" ]; then
        completed=$((completed + 1))
    else
        why["$outcome"]=$(( ${why["$outcome"]:-0} + 1 ))
    fi
done
echo "completed $completed of $N realtime runs of experiment 2 (load average: $(cut -d' ' -f1-3 /proc/loadavg))"
for w in "${!why[@]}"; do
    echo "  ${why[$w]} x $w"
done
echo "runs in $OUT"
