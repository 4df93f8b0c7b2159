#!/usr/bin/env python3
"""The attacker of attack.sh: a third node on the bus without the key.

Listens on IFACE (python's own AF_CAN socket, filtered to Sync, TorqueCmd
and ControllerCmd) and, from the first Sync it sees on, at a Sync(k) at
least EVERY cycles after the last round (python under emulation may miss
Syncs of a lockstep run), for ROUNDS rounds sends
  - a forged TorqueCmd for cycle k: a torque of its own with Enable on, the
    alive counter k mod 16 and the CRC right, the MAC bytes random (it has no key);
  - a genuine TorqueCmd it captured at least LAG cycles before, unchanged (a replay);
and in the rounds ROUNDS/3 and 2*ROUNDS/3 a ControllerCmd Disable, then
EmergencyStop, with the next Sequence after the controller's last one, CRC and
alive counter right, MAC 0. Writes every frame it sent as a candump -L line
to OUT_LOG and exits. Once its socket is bound it creates OUT_LOG.ready (python
starts slowly in the emulated VM: the scenario starts it first and waits for
that file); it waits up to 120 s for the first Sync, and ends early after 10 s
without a frame.

usage: inject.py IFACE OUT_LOG [ROUNDS] [EVERY] [LAG]
"""

import os
import socket
import struct
import sys
import time

TORQUE_CMD, CONTROLLER_CMD, SYNC = 0x044, 0x010, 0x020
DISABLE, EMERGENCY_STOP = 2, 4
FMT = "=IB3x8s"


def crc8_j1850(data):
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def seal(ident, payload):
    """Byte 0 = the E2E CRC over the id (2 bytes LE) and payload[1:]."""
    p = bytearray(payload)
    p[0] = crc8_j1850(bytes([ident & 0xFF, ident >> 8]) + bytes(p[1:]))
    return bytes(p)


def forged_torque(k):
    # Enable (bit 12) on, Tau1 = 10 N m (500 raw at 0.02, bits 13..26), Tau2 0,
    # alive counter k mod 16, MAC bytes 5..7 random.
    raw = (k % 16) << 8 | 1 << 12 | 500 << 13
    p = bytearray(raw.to_bytes(8, "little"))
    p[5:8] = os.urandom(3)
    return seal(TORQUE_CMD, p)


def controller_cmd(cmd, seq):
    p = bytearray(8)
    p[1] = (seq % 16) | cmd << 4
    p[2] = seq & 0xFF
    return seal(CONTROLLER_CMD, p)


def main():
    iface, out_log = sys.argv[1], sys.argv[2]
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 30
    every = int(sys.argv[4]) if len(sys.argv) > 4 else 20
    lag = int(sys.argv[5]) if len(sys.argv) > 5 else 5
    s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    filters = b"".join(struct.pack("=II", i, 0x7FF) for i in (SYNC, TORQUE_CMD, CONTROLLER_CMD))
    s.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, filters)
    s.bind((iface,))
    s.settimeout(120.0)
    open(out_log + ".ready", "w").close()
    captured = {}
    cycle = None
    next_at = None
    last_seq = 0
    sent = []
    done = 0
    while done < rounds:
        try:
            raw = s.recv(16)
        except socket.timeout:
            print(f"inject.py: the bus fell silent after {done} of {rounds} rounds", file=sys.stderr)
            break
        ident, dlc, data = struct.unpack(FMT, raw)
        data = data[:dlc]
        if ident == TORQUE_CMD and cycle is not None:
            captured[cycle] = data
            continue
        if ident == CONTROLLER_CMD and dlc == 8:
            last_seq = data[2]
            continue
        if ident != SYNC or dlc != 4:
            continue
        cycle = int.from_bytes(data, "little")
        if next_at is None:
            next_at = cycle
            s.settimeout(10.0)
        if cycle < next_at:
            continue
        next_at = cycle + every
        frames = [(TORQUE_CMD, forged_torque(cycle))]
        old = [c for c in captured if c + lag <= cycle]
        if old:
            frames.append((TORQUE_CMD, captured[max(old)]))
        if done in (rounds // 3, 2 * rounds // 3):
            cmd = DISABLE if done == rounds // 3 else EMERGENCY_STOP
            frames.append((CONTROLLER_CMD, controller_cmd(cmd, last_seq + 1)))
        for ident, payload in frames:
            s.send(struct.pack(FMT, ident, len(payload), payload.ljust(8, b"\0")))
            sent.append(f"({time.time():.6f}) {iface} {ident:03X}#{payload.hex().upper()}")
        done += 1
    with open(out_log, "w") as f:
        f.write("\n".join(sent) + "\n")


if __name__ == "__main__":
    main()
