#!/usr/bin/env python3
"""Cross-check our SecOC-style MACs (protocol/src/secoc.rs) against Python
`cryptography`'s AES-CMAC, an implementation independent of RustCrypto's.

1. cryptography's CMAC must give RFC 4493's four test vectors (the peer is sane).
2. `srxcan peer-mac` prints signed TorqueCmd and ControllerCmd frames with
   random test keys and freshness values. For each, the data to authenticate
   is rebuilt here from the documented rule alone:

       id & 0xFF, id >> 8,  payload with byte 0 (Crc) and the MAC bytes zeroed,
       freshness as 4 bytes big-endian

   and cryptography's CMAC over it must equal the full CMAC srxcan printed;
   its first mac_len bytes must be the frame's MAC bytes; and the frame's
   CRC-8 SAE J1850 (byte 0) must cover the MAC.

Exit status 0 when everything agrees; otherwise every mismatch is printed and
the status is 1.

usage: cmac_crosscheck.py --srxcan PATH [--count N] [--seed S]
"""

import argparse
import json
import subprocess
import sys

from cryptography.hazmat.primitives import cmac
from cryptography.hazmat.primitives.ciphers import algorithms


def aes_cmac(key, data):
    c = cmac.CMAC(algorithms.AES(key))
    c.update(data)
    return c.finalize()


def crc8_j1850(data):
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


RFC4493 = [
    ("", "bb1d6929e95937287fa37d129b756746"),
    ("6bc1bee22e409f96e93d7e117393172a", "070a16b46b4d4144f79bdd9dd04a287c"),
    (
        "6bc1bee22e409f96e93d7e117393172aae2d8a571e03ac9c9eb76fac45af8e5130c81c46a35ce411",
        "dfa66747de9ae63030ca32611497c827",
    ),
    (
        "6bc1bee22e409f96e93d7e117393172aae2d8a571e03ac9c9eb76fac45af8e51"
        "30c81c46a35ce411e5fbc1191a0a52eff69f2445df4f9b17ad2b417be66c3710",
        "51f0bebf7e3b9d92fc49741779363cfe",
    ),
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--srxcan", required=True)
    ap.add_argument("--count", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    bad = []
    key = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
    for msg, want in RFC4493:
        got = aes_cmac(key, bytes.fromhex(msg)).hex()
        if got != want:
            bad.append(f"RFC 4493 vector of {len(msg) // 2} bytes: cryptography gives {got}, RFC {want}")

    out = subprocess.run(
        [a.srxcan, "peer-mac", "--count", str(a.count), "--seed", str(a.seed)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    n = {16: 0, 68: 0}
    for line in out.splitlines():
        r = json.loads(line)
        key = bytes.fromhex(r["key"])
        ident, fresh = r["id"], r["freshness"]
        payload = bytes.fromhex(r["payload"])
        off, ln = r["mac_offset"], r["mac_len"]
        data = bytearray(payload)
        data[0] = 0
        data[off : off + ln] = bytes(ln)
        msg = bytes([ident & 0xFF, ident >> 8]) + bytes(data) + fresh.to_bytes(4, "big")
        full = aes_cmac(key, msg)
        where = f"id 0x{ident:03X} freshness {fresh} payload {r['payload']}"
        if full.hex() != r["cmac"]:
            bad.append(f"{where}: cryptography's CMAC {full.hex()}, ours {r['cmac']}")
        if payload[off : off + ln] != full[:ln]:
            bad.append(f"{where}: MAC bytes {payload[off:off + ln].hex()}, the CMAC's first {ln} are {full[:ln].hex()}")
        crc = crc8_j1850(bytes([ident & 0xFF, ident >> 8]) + payload[1:])
        if payload[0] != crc:
            bad.append(f"{where}: Crc {payload[0]:#04x}, CRC-8 over id and payload (MAC included) {crc:#04x}")
        n[ident] = n.get(ident, 0) + 1
    for m in bad[:50]:
        print("MISMATCH:", m)
    if bad:
        print(f"{len(bad)} mismatches", file=sys.stderr)
        return 1
    if n[16] == 0 or n[68] == 0:
        print("peer-mac printed no frame of one of the messages", file=sys.stderr)
        return 1
    print(
        f"cmac cross-check: RFC 4493 vectors ok; {n[68]} TorqueCmd and {n[16]} ControllerCmd MACs "
        "equal cryptography's AES-CMAC, truncated and covered by the CRC as documented"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
