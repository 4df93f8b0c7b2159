#!/usr/bin/env python3
"""ASAM MDF 4 bus logging written by the real tools, read back by srxcan.

    mf4_write.py write SRC.log OUTDIR   writes the variants below from the
                                        candump log SRC.log into OUTDIR and
                                        prints one line per file:
                                        `NAME FRAMES`
    mf4_write.py mixed OUT.log          writes the demo log of every frame
                                        kind that `check` uses
    mf4_write.py check --srxcan BIN     the peer check: makes two demo logs
                                        (srxcan gen-log, and one of every
                                        frame kind), writes the variants of
                                        each, converts every file with
                                        `srxcan convert X.mf4 X.log`, and
                                        compares that frame for frame with
                                        what python-can's MF4Reader (asammdf)
                                        reads of the same file and with the
                                        source log; prints the counts, exits 1
                                        on a difference.

The variants (every frame whose index is a multiple of 5 is written as sent,
Tx; the others as received):

- pycan-c0, pycan-c1, pycan-c2: python-can's MF4Writer with compression_level
  0 (DT blocks), 1 (DZ, deflate) and 2 (DZ, transposed deflate; its default);
- asammdf-list: the pycan-c0 file loaded and saved again by asammdf with a
  4 KiB write fragment and compression 1, so that the data is an HL list of
  DL entries of several DZ blocks;
- asammdf-own: the frames written by asammdf's own API as MDF 4.20 with the
  bus-logging channel group of its own layout (the fields in another order,
  so at other byte offsets), transposed-deflate compressed, data frames only.

Times are compared to 1 us (python-can computes them in floating point).
"""
import argparse
import os
import subprocess
import sys
import tempfile

import can
import numpy as np
from asammdf import MDF, Signal
from asammdf.blocks.v4_blocks import SourceInformation
from asammdf.blocks.v4_constants import BUS_TYPE_CAN, SOURCE_BUS


def messages(log):
    """The messages of a candump log, every fifth marked as sent (Tx)."""
    out = []
    for i, m in enumerate(can.CanutilsLogReader(log)):
        m.is_rx = i % 5 != 0
        out.append(m)
    return out


def write_pycan(msgs, path, level):
    w = can.MF4Writer(path, compression_level=level)
    for m in msgs:
        w.on_message_received(m)
    w.stop()


def write_asammdf_list(src, path):
    mdf = MDF(src)
    mdf.configure(write_fragment_size=4096)
    mdf.save(path, overwrite=True, compression=1)
    mdf.close()


OWN_DTYPE = np.dtype(
    [
        ("CAN_DataFrame.ID", "<u4"),
        ("CAN_DataFrame.IDE", "<u1"),
        ("CAN_DataFrame.DLC", "<u1"),
        ("CAN_DataFrame.DataLength", "<u1"),
        ("CAN_DataFrame.BusChannel", "<u1"),
        ("CAN_DataFrame.Dir", "<u1"),
        ("CAN_DataFrame.EDL", "<u1"),
        ("CAN_DataFrame.BRS", "<u1"),
        ("CAN_DataFrame.ESI", "<u1"),
        ("CAN_DataFrame.DataBytes", "(64,)u1"),
    ]
)


def own_frames(msgs):
    return [m for m in msgs if not m.is_error_frame and not m.is_remote_frame]


def write_asammdf_own(msgs, path):
    data = own_frames(msgs)
    start = data[0].timestamp if data else 0.0
    rec = np.zeros(len(data), dtype=OWN_DTYPE)
    ts = np.zeros(len(data), dtype="<f8")
    for i, m in enumerate(data):
        rec[i]["CAN_DataFrame.ID"] = m.arbitration_id
        rec[i]["CAN_DataFrame.IDE"] = int(m.is_extended_id)
        rec[i]["CAN_DataFrame.DLC"] = can.util.len2dlc(len(m.data)) if m.is_fd else m.dlc
        rec[i]["CAN_DataFrame.DataLength"] = len(m.data)
        rec[i]["CAN_DataFrame.BusChannel"] = can.util.channel2int(m.channel) or 0
        rec[i]["CAN_DataFrame.Dir"] = 0 if m.is_rx else 1
        rec[i]["CAN_DataFrame.EDL"] = int(m.is_fd)
        rec[i]["CAN_DataFrame.BRS"] = int(m.bitrate_switch)
        rec[i]["CAN_DataFrame.ESI"] = int(m.error_state_indicator)
        rec[i]["CAN_DataFrame.DataBytes"][: len(m.data)] = list(m.data)
        ts[i] = m.timestamp - start
    from datetime import datetime, timezone

    mdf = MDF(version="4.20")
    mdf.header.start_time = datetime.fromtimestamp(start, timezone.utc)
    mdf.append(
        Signal(
            name="CAN_DataFrame",
            samples=rec,
            timestamps=ts,
            source=SourceInformation(source_type=SOURCE_BUS, bus_type=BUS_TYPE_CAN),
        )
    )
    # asammdf marks a group of CAN_DataFrame samples as bus logging itself.
    mdf.save(path, overwrite=True, compression=2)
    mdf.close()
    return len(data)


def write_all(log, outdir):
    msgs = messages(log)
    os.makedirs(outdir, exist_ok=True)
    made = []
    for level in (0, 1, 2):
        p = os.path.join(outdir, f"pycan-c{level}.mf4")
        write_pycan(msgs, p, level)
        made.append((p, len(msgs)))
    p = os.path.join(outdir, "asammdf-list.mf4")
    write_asammdf_list(made[0][0], p)
    made.append((p, len(msgs)))
    p = os.path.join(outdir, "asammdf-own.mf4")
    n = write_asammdf_own(msgs, p)
    made.append((p, n))
    return msgs, made


def key(m, channel):
    """What must agree: time in us, channel, flags, id, length, data."""
    data = b"" if m.is_remote_frame else bytes(m.data)
    if m.is_error_frame:
        # python-can's candump reader keeps only that it is an error frame.
        return (round(m.timestamp * 1e6), channel, "error")
    return (
        round(m.timestamp * 1e6),
        channel,
        m.arbitration_id,
        m.is_extended_id,
        m.is_remote_frame,
        m.is_fd,
        m.bitrate_switch if m.is_fd else False,
        m.error_state_indicator if m.is_fd else False,
        m.dlc if m.is_remote_frame else len(data),
        data.hex(),
    )


def ours(path):
    """srxcan's candump output as keys (parsed here: python-can's candump
    reader does not take an error frame whose class is 0)."""
    out = []
    with open(path) as f:
        for line in f:
            t, iface, frame = line.split()
            us = int(t.strip("()").replace(".", ""))
            ident, _, rest = frame.partition("#")
            raw = int(ident, 16)
            if raw & 0x20000000:
                out.append((us, iface, "error"))
                continue
            ext = len(ident) == 8
            if rest.startswith("#"):
                flags, data = int(rest[1], 16), bytes.fromhex(rest[2:])
                out.append((us, iface, raw, ext, False, True, bool(flags & 1), bool(flags & 2), len(data), data.hex()))
            elif rest.startswith("R"):
                dlc = int(rest[1:] or "0")
                out.append((us, iface, raw, ext, True, False, False, False, dlc, ""))
            else:
                data = bytes.fromhex(rest.split("_")[0])
                out.append((us, iface, raw, ext, False, False, False, False, len(data), data.hex()))
    return out


def close(a, b):
    return abs(a[0] - b[0]) <= 1 and a[1:] == b[1:]


def write_mixed(path, frames):
    """A candump log of every frame kind on two interfaces, 1-3 ms apart."""
    with open(path, "w") as f:
        t = 1765972800.123456
        for i in range(frames):
            b = (i * 37) & 0xFF
            k = i % 10
            if k == 3:
                line = f"18FF{i & 0xFFFF:04X}#{b:02X}0102"
            elif k == 4:
                line = f"321#R{i % 9}"
            elif k == 5:
                line = "20000080#0000000000000000"
            elif k == 6:
                line = f"123##{i % 2}" + f"{b:02X}" * 16
            elif k == 7:
                line = "00000055#"
            elif k == 8:
                line = "00001234##3" + f"{b:02X}" * 64
            else:
                n = i % 9
                line = f"{0x100 + i % 7:03X}#" + bytes([b, b ^ 1, b ^ 2, b ^ 3, 4, 5, 6, 7][:n]).hex().upper()
            f.write(f"({t:.6f}) vcan{1 if i % 3 == 0 else 0} {line}\n")
            t += 0.001 + (i % 3) * 0.001 + (i * 7919 % 1000) * 1e-6


def check(srxcan, frames):
    bad = 0
    with tempfile.TemporaryDirectory() as d:
        gen = os.path.join(d, "gen.log")
        subprocess.run([srxcan, "gen-log", "--frames", str(frames), gen], check=True, capture_output=True)
        mixed = os.path.join(d, "mixed.log")
        write_mixed(mixed, 300)
        for log in (gen, mixed):
            name = os.path.basename(log)
            msgs, made = write_all(log, os.path.join(d, name + ".mf4s"))
            for path, n in made:
                variant = os.path.basename(path)
                back = path + ".log"
                r = subprocess.run([srxcan, "convert", path, back], capture_output=True, text=True)
                if r.returncode != 0:
                    print(f"{name} {variant}: srxcan convert failed: {r.stderr.strip()}")
                    bad += 1
                    continue
                mine = ours(back)
                theirs = [key(m, f"can{m.channel}") for m in can.MF4Reader(path)]
                src = msgs if not variant.startswith("asammdf-own") else own_frames(msgs)
                want = [key(m, "can" + (m.channel or "0").lstrip("vcan")) for m in src]
                diffs = []
                if not (len(mine) == len(theirs) == len(want) == n):
                    diffs.append(f"{len(mine)} frames read by srxcan, {len(theirs)} by python-can, {len(want)} written")
                for i, (o, t, w) in enumerate(zip(mine, theirs, want)):
                    if not close(o, t):
                        diffs.append(f"frame {i}: srxcan {o}, python-can {t}")
                    if not close(o, w):
                        diffs.append(f"frame {i}: srxcan {o}, source log {w}")
                if diffs:
                    bad += 1
                    print(f"{name} {variant}: " + "; ".join(diffs[:5]))
                else:
                    print(f"{name} {variant}: {len(mine)} frames, same as python-can's MF4Reader and the source log")
    if bad:
        print(f"{bad} MF4 files differ")
        sys.exit(1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("log")
    w.add_argument("outdir")
    m = sub.add_parser("mixed")
    m.add_argument("out")
    m.add_argument("--frames", type=int, default=300)
    c = sub.add_parser("check")
    c.add_argument("--srxcan", required=True)
    c.add_argument("--frames", type=int, default=2000)
    a = ap.parse_args()
    if a.cmd == "mixed":
        write_mixed(a.out, a.frames)
    elif a.cmd == "write":
        _, made = write_all(a.log, a.outdir)
        for p, n in made:
            print(os.path.basename(p), n)
    else:
        check(a.srxcan, a.frames)


if __name__ == "__main__":
    main()
