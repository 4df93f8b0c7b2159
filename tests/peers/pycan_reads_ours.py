#!/usr/bin/env python3
"""Peer check: python-can's candump reader reads the logs our writer writes.

Usage: pycan_reads_ours.py --srxcan PATH [--frames N]

Writes a log with `srxcan gen-log` (our CandumpWriter), decodes it with
`srxcan decode --format jsonl`, reads it with python-can's CanutilsLogReader,
and compares frame by frame: count, timestamp (to the microsecond), id,
extended flag, length and data. Exits 1 on the first disagreement.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import can


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--srxcan", required=True)
    ap.add_argument("--frames", type=int, default=5000)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        log = os.path.join(d, "ours.log")
        subprocess.run([a.srxcan, "gen-log", "--frames", str(a.frames), log], check=True)
        out = subprocess.run([a.srxcan, "decode", "--format", "jsonl", log], check=True,
                             capture_output=True, text=True).stdout
        ours = [json.loads(line) for line in out.splitlines() if line.strip()]
        raw = [line.split() for line in open(log) if line.strip()]
        theirs = list(can.CanutilsLogReader(log))
        if not (len(ours) == len(raw) == len(theirs) == a.frames):
            print(f"frame counts differ: ours {len(ours)}, lines {len(raw)}, python-can {len(theirs)}, "
                  f"expected {a.frames}", file=sys.stderr)
            return 1
        for i, (o, r, m) in enumerate(zip(ours, raw, theirs)):
            data_hex = r[2].split("#", 1)[1]
            problems = []
            if abs(m.timestamp - o["t"]) > 1e-6:
                problems.append(f"timestamp {m.timestamp} vs {o['t']}")
            if m.arbitration_id != o["id"]:
                problems.append(f"id {m.arbitration_id:#x} vs {o['id']:#x}")
            if m.is_extended_id != (len(r[2].split("#", 1)[0]) == 8):
                problems.append("extended flag")
            if bytes(m.data).hex().upper() != data_hex.upper():
                problems.append(f"data {bytes(m.data).hex()} vs {data_hex}")
            if m.channel != r[1]:
                problems.append(f"channel {m.channel} vs {r[1]}")
            if problems:
                print(f"line {i + 1}: " + "; ".join(problems), file=sys.stderr)
                return 1
        print(f"python-can read all {len(theirs)} frames of our candump log as we did")
    return 0


if __name__ == "__main__":
    sys.exit(main())
