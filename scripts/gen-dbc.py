#!/usr/bin/env python3
"""A large valid DBC for measuring the DBC loader: N messages (extended ids),
two signals each, a GenMsgCycleTime attribute, a comment and a value table
per message.

    python3 scripts/gen-dbc.py 8000 > /tmp/big.dbc
    time target/release/srxcan busload --dbc /tmp/big.dbc --bitrate 1000000 | tail -1
"""
import sys

n = int(sys.argv[1]) if len(sys.argv) > 1 else 8000
out = sys.stdout
out.write('VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\n')
for i in range(n):
    raw = 0x80000000 | (0x100000 + i)
    out.write(f"BO_ {raw} M{i}: 8 ECU\n")
    out.write(f' SG_ A{i} : 0|16@1+ (0.01,0) [0|655.35] "V" ECU\n')
    out.write(f' SG_ B{i} : 16|8@1+ (1,0) [0|255] "" ECU\n\n')
for i in range(n):
    raw = 0x80000000 | (0x100000 + i)
    out.write(f'CM_ BO_ {raw} "message {i}";\n')
out.write('BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;\n')
out.write('BA_DEF_DEF_ "GenMsgCycleTime" 0;\n')
for i in range(n):
    raw = 0x80000000 | (0x100000 + i)
    out.write(f'BA_ "GenMsgCycleTime" BO_ {raw} {1000 + i % 100};\n')
for i in range(n):
    raw = 0x80000000 | (0x100000 + i)
    out.write(f'VAL_ {raw} B{i} 0 "off" 1 "on" ;\n')
