#!/usr/bin/env python3
"""Cross-check our DBC codec against cantools (and our candump reader against python-can).

For each DBC given:
  1. cantools loads it with strict=True (overlaps, signals past the payload end
     are errors there); srxcan loads it with can-dbc 10 in the same run.
  2. ours -> cantools: `srxcan peer-encode` prints random frames encoded by our
     codec with the values it put in; cantools decodes every frame and each
     signal must match within half a resolution step (floats: relative 1e-6).
  3. cantools -> ours: cantools encodes random values, python-can writes them as
     a candump -L log, `srxcan decode --format jsonl` decodes the log; each
     signal must equal cantools' own decoding and lie within half a step of the
     value given to cantools; value-table labels must match cantools' choices.

Exit status 0 when everything agrees; otherwise every mismatch is printed
(message, signal, values) and the status is 1.

With --mixed, the DBCs are one bus: cantools loads them into one database,
srxcan is given `--dbc` once per file, and the frames of every file are
interleaved in one log (a bus of drives beside the SRX-4CH sensor nodes).

CAN FD messages (cantools' is_fd, from VFrameFormat, or longer than 8
bytes: no classic frame holds them) must be FD frames of cantools' length
in ours -> cantools, with the DLC python-can gives that
length; cantools -> ours writes them as python-can FD messages (some with
the bit rate switch) in the candump log.

Multiplexed messages are checked cantools -> ours: a random multiplexer value
of those the DBC defines, the signals it selects; srxcan must decode exactly
those signals.

usage: cantools_crosscheck.py --srxcan PATH [--count N] [--seed S] [--mixed] DBC...
"""

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile

import can
import cantools


def tolerance(sig, value):
    """Half a resolution step for integer signals; relative 1e-6 for floats."""
    if sig.is_float:
        return abs(value) * 1e-6 + 1e-9
    # Plus the spacing of doubles at this magnitude (64-bit raw values do not fit 53 bits).
    return max(abs(sig.scale) / 2.0, abs(value) * 2.0**-52) + 1e-9 * max(1.0, abs(value))


def random_value(rng, sig):
    """A random physical value in the signal's range, off the raw grid by < 0.4 step."""
    lo = sig.minimum
    hi = sig.maximum
    if sig.is_float:
        if lo is None or hi is None or (lo == 0 and hi == 0):
            lo, hi = -1.0e6, 1.0e6
        return rng.uniform(lo, hi)
    if sig.is_signed:
        rmin, rmax = -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    else:
        rmin, rmax = 0, (1 << sig.length) - 1
    phys = sorted([rmin * sig.scale + sig.offset, rmax * sig.scale + sig.offset])
    if lo is None or (lo == 0 and hi == 0):
        lo, hi = phys
    lo, hi = max(lo, phys[0]), min(hi, phys[1])
    a = max(rmin, int(-(-(lo - sig.offset) // sig.scale)))
    b = min(rmax, int((hi - sig.offset) // sig.scale))
    if a > b:
        return lo
    raw = rng.randint(a, b)
    v = raw * sig.scale + sig.offset
    j = v + rng.uniform(-0.4, 0.4) * abs(sig.scale)
    return j if lo <= j <= hi else v


def dbc_args(dbcs):
    """`--dbc FILE` once per file."""
    return [a for d in dbcs for a in ("--dbc", d)]


def mux_choice(rng, msg):
    """For a multiplexed message: the multiplexer signal and one value it may take."""
    mux = next(s for s in msg.signals if s.is_multiplexer)
    ids = sorted({i for s in msg.signals for i in (s.multiplexer_ids or [])})
    return mux, rng.choice(ids)


def present(msg, mux, value):
    """The signals a frame with multiplexer `value` carries."""
    return [s for s in msg.signals
            if s is mux or s.multiplexer_ids is None or value in s.multiplexer_ids]


def check_ours_to_cantools(db, srxcan, dbcs, count, seed, errors):
    run = subprocess.run(
        [srxcan, "peer-encode", *dbc_args(dbcs), "--count", str(count), "--seed", str(seed)],
        capture_output=True, text=True,
    )
    if run.returncode != 0:
        errors.append(f"ours->cantools: srxcan peer-encode failed: {run.stderr.strip()}")
        return 0
    out = run.stdout
    by_id = {(m.frame_id, bool(m.is_extended_frame)): m for m in db.messages}
    n = 0
    for line in out.splitlines():
        rec = json.loads(line)
        msg = by_id.get((rec["id"], rec["extended"]))
        if msg is None:
            errors.append(f"ours->cantools: id {rec['id']} extended={rec['extended']} ({rec['name']}) unknown to cantools")
            continue
        data = bytes.fromhex(rec["data"])
        # cantools' is_fd is the VFrameFormat attribute alone; a message longer
        # than 8 bytes without it (an old DBC's) can only go on the bus as an
        # FD frame, which is what ours sends (and cantools -> ours below).
        want_fd = bool(msg.is_fd) or msg.length > 8
        if bool(rec.get("fd")) != want_fd:
            errors.append(f"ours->cantools {msg.name}: ours fd={rec.get('fd')}, cantools is_fd={msg.is_fd}, length {msg.length}")
        if msg.is_fd and len(data) != msg.length:
            errors.append(f"ours->cantools {msg.name}: an FD frame of {len(data)} bytes, cantools' length is {msg.length}")
        if rec.get("fd") and can.util.len2dlc(len(data)) != rec.get("dlc"):
            errors.append(f"ours->cantools {msg.name}: DLC {rec.get('dlc')} for {len(data)} bytes, python-can says {can.util.len2dlc(len(data))}")
        decoded = msg.decode(data, decode_choices=False, scaling=True)
        if set(decoded) != set(rec["signals"]):
            errors.append(f"{msg.name}: signals differ: cantools {sorted(decoded)} ours {sorted(rec['signals'])}")
            continue
        for sig in msg.signals:
            ours = rec["signals"][sig.name]
            theirs = float(decoded[sig.name])
            if abs(ours - theirs) > tolerance(sig, theirs):
                errors.append(f"ours->cantools {msg.name}.{sig.name}: data {rec['data']}: ours {ours!r} cantools {theirs!r}")
        n += 1
    return n


def check_cantools_to_ours(db, srxcan, dbcs, count, seed, errors, tmpdir):
    rng = random.Random(seed)
    msgs = list(db.messages)
    log = os.path.join(tmpdir, "cantools.log")
    expected = []
    writer = can.CanutilsLogWriter(log, channel="vcan0")
    try:
        for i in range(count):
            msg = msgs[i % len(msgs)]
            if msg.is_multiplexed():
                mux, value = mux_choice(rng, msg)
                given = {s.name: random_value(rng, s) for s in present(msg, mux, value) if s is not mux}
                given[mux.name] = value
            else:
                given = {s.name: random_value(rng, s) for s in msg.signals}
            data = msg.encode(given, scaling=True, padding=False, strict=True)
            writer.on_message_received(can.Message(
                timestamp=1_700_000_000 + i * 0.001,
                arbitration_id=msg.frame_id,
                is_extended_id=msg.is_extended_frame,
                is_fd=bool(msg.is_fd) or len(data) > 8,
                bitrate_switch=bool(msg.is_fd) and i % 3 != 0,
                data=data,
                channel="vcan0",
            ))
            expected.append((msg, given, data))
    finally:
        writer.stop()
    run = subprocess.run(
        [srxcan, "decode", *dbc_args(dbcs), "--format", "jsonl", log],
        capture_output=True, text=True,
    )
    if run.returncode != 0:
        errors.append(f"cantools->ours: srxcan decode failed: {run.stderr.strip()}")
        return 0
    out = run.stdout.splitlines()
    if len(out) != len(expected):
        errors.append(f"cantools->ours: {len(expected)} frames written, srxcan decoded {len(out)}")
        return 0
    for line, (msg, given, data) in zip(out, expected):
        rec = json.loads(line)
        if rec.get("name") != msg.name:
            errors.append(f"cantools->ours: frame {msg.frame_id:#x} {data.hex()}: srxcan says {rec.get('name')!r}")
            continue
        theirs = msg.decode(data, decode_choices=False, scaling=True)
        choices = msg.decode(data, decode_choices=True, scaling=True)
        labels = rec.get("labels", {})
        if set(rec["signals"]) != set(theirs):
            errors.append(f"cantools->ours {msg.name}: data {data.hex()}: signals ours {sorted(rec['signals'])} cantools {sorted(theirs)}")
            continue
        for sig in (s for s in msg.signals if s.name in given):
            ours = rec["signals"].get(sig.name)
            if ours is None:
                errors.append(f"cantools->ours {msg.name}.{sig.name}: missing in srxcan output")
                continue
            t = float(theirs[sig.name])
            if abs(ours - t) > tolerance(sig, t) / 1e3 + 1e-9 * max(1.0, abs(t)) and not (
                sig.is_float and abs(ours - t) <= tolerance(sig, t)
            ):
                errors.append(f"cantools->ours {msg.name}.{sig.name}: data {data.hex()}: ours {ours!r} cantools decodes {t!r}")
            if abs(ours - given[sig.name]) > tolerance(sig, given[sig.name]):
                errors.append(f"cantools->ours {msg.name}.{sig.name}: given {given[sig.name]!r}, ours decodes {ours!r}")
            c = choices[sig.name]
            want = None if isinstance(c, (int, float)) else str(c)
            if labels.get(sig.name) != want:
                errors.append(f"cantools->ours {msg.name}.{sig.name}: label ours {labels.get(sig.name)!r} cantools {want!r}")
    return len(expected)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--srxcan", required=True, help="path of the srxcan binary")
    ap.add_argument("--count", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mixed", action="store_true", help="the DBCs are one bus: check them together")
    ap.add_argument("dbc", nargs="+")
    args = ap.parse_args()
    failed = False
    runs = [args.dbc] if args.mixed else [[d] for d in args.dbc]
    with tempfile.TemporaryDirectory() as tmp:
        for dbcs in runs:
            errors = []
            db = cantools.database.load_file(dbcs[0], strict=True)
            for more in dbcs[1:]:
                db.add_dbc_file(more)
            dbc = " + ".join(dbcs)
            a = check_ours_to_cantools(db, args.srxcan, dbcs, args.count, args.seed, errors)
            b = check_cantools_to_ours(db, args.srxcan, dbcs, args.count, args.seed + 1, errors, tmp)
            if errors:
                failed = True
                print(f"FAIL {dbc}: {len(errors)} mismatches")
                for e in errors[:50]:
                    print("  " + e)
            else:
                print(f"ok   {dbc}: cantools strict load; {a} frames ours->cantools, "
                      f"{b} frames cantools->python-can log->ours agree")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
