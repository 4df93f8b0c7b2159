#!/usr/bin/env bash
# Throughput of `srxcan decode` (JSON lines to /dev/null) and `srxcan convert`
# (MCAP, Parquet, and Vector BLF with decode and stats of the BLF) on a synthetic candump log of our protocol, against
# python-can's line format read and decoded by cantools on a slice of the same log. Prints frames/s and the ratio per
# CPU second of the whole process (user + system of all its threads, as `time` counts them; the figure to compare on a
# shared machine), by wall time, and both pinned to one core with taskset; decode --jobs N (JOBS, default: the number
# of cores); each convert beside the candump read alone (`srxcan stats`) in the same run, with its peak RSS; the load
# average. Asserts nothing.
#
#   scripts/bench-decode.sh            # 10 M frames, 200 k for cantools
#   FRAMES=1000000 SLICE=50000 BENCH_DIR=/tmp/b scripts/bench-decode.sh
#
# The log is kept in BENCH_DIR (default: a new temporary directory) and reused
# when it already has the right number of lines.
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${FRAMES:-10000000}
SLICE=${SLICE:-200000}
DIR=${BENCH_DIR:-$(mktemp -d)}
mkdir -p "$DIR"
BIN=target/release/srxcan
LOG=$DIR/bench-$FRAMES.log

# Runs a command, sets WALL and CPU (user + sys seconds, all threads) and
# RSS (peak resident set in MiB, when GNU time is installed; else "?").
timed() {
    if [ -x /usr/bin/time ]; then
        local t
        /usr/bin/time -f '%e %U %S %M' -o "$DIR/time.txt" "$@" > /dev/null 2>&1 || true
        t=$(tail -n 1 "$DIR/time.txt")
        WALL=$(echo "$t" | awk '{ print $1 }')
        CPU=$(echo "$t" | awk '{ print $2 + $3 }')
        RSS=$(echo "$t" | awk '{ printf "%.0f", $4 / 1024 }')
    else
        local TIMEFORMAT='%R %U %S' t
        t=$( { time "$@" > /dev/null 2>&1; } 2>&1 )
        WALL=$(echo "$t" | awk '{ print $1 }')
        CPU=$(echo "$t" | awk '{ print $2 + $3 }')
        RSS="?"
    fi
}
per() { awk -v n="$1" -v s="$2" 'BEGIN { printf "%.0f", n / s }'; }

echo "== building srxcan (release)"
cargo build --release -q -p srxcan --bin srxcan

if [ ! -f "$LOG" ] || [ "$(wc -l < "$LOG")" -ne "$FRAMES" ]; then
    echo "== generating $FRAMES frames into $LOG"
    "$BIN" gen-log --frames "$FRAMES" "$LOG"
fi
echo "log: $LOG, $(du -h "$LOG" | cut -f1), $FRAMES frames"
# Warm the page cache so that the first run is not a disk benchmark.
cat "$LOG" > /dev/null

echo "load average: $(cut -d' ' -f1-3 /proc/loadavg) on $(nproc) cores (wall rates suffer on a shared machine; CPU rates less)"
echo "== srxcan decode (jsonl to /dev/null)"
timed "$BIN" decode "$LOG"
DEC=$(per "$FRAMES" "$WALL")
DEC_CPU=$(per "$FRAMES" "$CPU")
echo "decode: $DEC frames/s wall ($WALL s), $DEC_CPU frames per CPU second ($CPU s user+sys); target >= 5000000"
# One core: both threads of decode (parse, format) on CPU 0, as cantools runs below.
ONE=""
if command -v taskset > /dev/null; then
    ONE="taskset -c 0"
    timed $ONE "$BIN" decode "$LOG"
    DEC_ONE=$(per "$FRAMES" "$WALL")
    echo "decode on one core (taskset -c 0): $DEC_ONE frames/s wall ($WALL s)"
fi
JOBS=${JOBS:-$(nproc)}
timed "$BIN" decode --jobs "$JOBS" "$LOG"
echo "decode --jobs $JOBS: $(per "$FRAMES" "$WALL") frames/s wall ($WALL s), $(per "$FRAMES" "$CPU") frames per CPU second ($CPU s user+sys)"

echo "== the candump read alone (srxcan stats), the floor of every convert"
timed "$BIN" stats "$LOG"
echo "candump read (stats): $(per "$FRAMES" "$WALL") frames/s wall ($WALL s), $(per "$FRAMES" "$CPU") per CPU second; peak RSS $RSS MiB"
echo "== srxcan convert (MCAP, raw + decoded channels)"
rm -f "$DIR/bench.mcap"
timed "$BIN" convert "$LOG" "$DIR/bench.mcap"
echo "convert to MCAP: $(per "$FRAMES" "$WALL") frames/s wall ($WALL s), $(per "$FRAMES" "$CPU") per CPU second; peak RSS $RSS MiB; $(du -h "$DIR/bench.mcap" | cut -f1) (target >= 1000000 frames/s)"
echo "== srxcan convert --to parquet (frames.parquet + one file per message)"
rm -rf "$DIR/bench.parquet"
timed "$BIN" convert "$LOG" "$DIR/bench.parquet" --to parquet
echo "convert to Parquet: $(per "$FRAMES" "$WALL") frames/s wall ($WALL s), $(per "$FRAMES" "$CPU") per CPU second; peak RSS $RSS MiB; $(du -sh "$DIR/bench.parquet" | cut -f1) (target >= 1000000 frames/s)"

echo "== srxcan convert (Vector BLF) and decode of the BLF"
rm -f "$DIR/bench.blf"
timed "$BIN" convert "$LOG" "$DIR/bench.blf"
echo "convert to BLF: $(per "$FRAMES" "$WALL") frames/s wall ($WALL s), $(per "$FRAMES" "$CPU") per CPU second; $(du -h "$DIR/bench.blf" | cut -f1)"
timed "$BIN" decode "$DIR/bench.blf"
echo "decode BLF: $(per "$FRAMES" "$WALL") frames/s wall ($WALL s), $(per "$FRAMES" "$CPU") frames per CPU second ($CPU s user+sys)"
timed "$BIN" stats "$DIR/bench.blf"
echo "stats BLF: $(per "$FRAMES" "$WALL") frames/s wall ($WALL s), $(per "$FRAMES" "$CPU") frames per CPU second; the BLF reader alone: cargo bench -p srx-log --bench blf"

echo "== cantools on the first $SLICE frames"
# PYTHON: an interpreter with cantools (default: .venv, made here when the
# system python3 has no cantools).
if [ -z "${PYTHON:-}" ]; then
    if [ -x .venv/bin/python ]; then
        PYTHON=.venv/bin/python
    elif python3 -c 'import cantools, can' 2> /dev/null; then
        PYTHON=python3
    else
        python3 -m venv .venv
        .venv/bin/pip install -q cantools python-can mcap
        PYTHON=.venv/bin/python
    fi
fi
head -n "$SLICE" "$LOG" > "$DIR/slice.log"
timed "$BIN" decode "$DIR/slice.log"
echo "srxcan decode on the slice: $(per "$SLICE" "$WALL") frames/s wall"
cat > "$DIR/cantools.py" <<'PY'
# The same work as `srxcan decode`: parse each candump -L line, decode it with
# cantools' decoder (choices as labels) and write one JSON line.
import json, sys, time, cantools
log, dbc = sys.argv[1], sys.argv[2]
db = cantools.database.load_file(dbc)
by_id = {m.frame_id: m for m in db.messages}
n = 0
with open(log) as f, open("/dev/null", "w") as out:
    t0, c0 = time.perf_counter(), time.process_time()
    for line in f:
        ts, iface, frame = line.split()
        ident, data = frame.split("#", 1)
        fid = int(ident, 16)
        payload = bytes.fromhex(data)
        m = by_id.get(fid)
        rec = {"t": float(ts[1:-1]), "iface": iface, "id": fid}
        if m is not None:
            rec["name"] = m.name
            rec["signals"] = {k: (str(v) if not isinstance(v, (int, float)) else v)
                              for k, v in m.decode(payload, decode_choices=True).items()}
        else:
            rec["data"] = data
        out.write(json.dumps(rec))
        out.write("\n")
        n += 1
    t1, c1 = time.perf_counter(), time.process_time()
print(f"{n / (t1 - t0):.0f} {n / (c1 - c0):.0f}")
PY
CT=$("$PYTHON" - "$DIR/slice.log" dbc/srx4ch.dbc < "$DIR/cantools.py")
read -r CT CT_CPU <<< "$CT"
echo "cantools: $CT frames/s wall, $CT_CPU frames per CPU second"
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.0f", a / b }'; }
echo "ratio srxcan decode / cantools: $(ratio "$DEC_CPU" "$CT_CPU")x per CPU second of the whole process (target >= 100x), $(ratio "$DEC" "$CT")x wall"
echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
if [ -n "$ONE" ]; then
    CT_ONE=$($ONE "$PYTHON" - "$DIR/slice.log" dbc/srx4ch.dbc < "$DIR/cantools.py")
    read -r CT_ONE _ <<< "$CT_ONE"
    echo "on one core (taskset -c 0, wall): srxcan $DEC_ONE, cantools $CT_ONE frames/s: $(ratio "$DEC_ONE" "$CT_ONE")x"
fi
