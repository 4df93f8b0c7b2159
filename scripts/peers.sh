#!/usr/bin/env bash
# Peer cross-check: our DBC codec against cantools, our candump reader against
# python-can's writer, our MF4 reader against what python-can and asammdf
# write (tests/peers/mf4_write.py), our AES-CMAC (SecOC-style authentication)
# against Python cryptography's. The venv also holds the mcap library, which the MCAP
# peer tests (SRX_REQUIRE_PEERS=1 cargo test) use (tests/peers/cantools_crosscheck.py),
# and DuckDB, which srxcan/tests/it/parquet_duckdb_peer.rs queries our Parquet archives with.
# Creates a virtual environment at .venv with cantools, python-can, mcap, asammdf
# (python-can's MF4 writer and reader need it), cryptography and duckdb on first use. Works on a
# fresh Debian machine as root (installs python3 and python3-venv with apt-get
# if they are missing).
# Usage: bash scripts/peers.sh [--install-only]   (--install-only: make the venv, run nothing)
set -euo pipefail
cd "$(dirname "$0")/.."

if ! python3 -c 'import venv, ensurepip' >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        echo "== installing python3 and python3-venv (apt-get)"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3 python3-venv >/dev/null
    else
        echo "peers.sh: python3 with the venv module is needed (Debian: apt-get install python3-venv)" >&2
        exit 1
    fi
fi

if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import cantools, can, mcap, asammdf, cryptography, duckdb' >/dev/null 2>&1; then
    echo "== creating .venv with cantools, python-can, mcap, asammdf, cryptography and duckdb"
    rm -rf .venv
    python3 -m venv .venv
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q cantools python-can mcap asammdf cryptography duckdb
fi
if [ "${1:-}" = "--install-only" ]; then
    exit 0
fi

echo "== building srxcan"
cargo build -q -p srxcan --bin srxcan
srxcan="${CARGO_TARGET_DIR:-target}/debug/srxcan"

echo "== cantools cross-check"
.venv/bin/python tests/peers/cantools_crosscheck.py --srxcan "$srxcan" --count "${PEER_FRAMES:-2000}" \
    dbc/srx4ch.dbc dbc/cubemars-mit.dbc dbc-tool/tests/data/motorola_float.dbc dbc-tool/tests/data/fd_cantools.dbc

echo "== cantools cross-check of a mixed bus (SRX-4CH sensor nodes beside MIT-mode drives)"
.venv/bin/python tests/peers/cantools_crosscheck.py --srxcan "$srxcan" --count "${PEER_FRAMES:-2000}" --mixed \
    dbc/srx4ch.dbc dbc/cubemars-mit.dbc

echo "== python-can reads our candump logs"
.venv/bin/python tests/peers/pycan_reads_ours.py --srxcan "$srxcan" --frames "${PEER_FRAMES:-2000}"

echo "== srxcan reads the MF4 that python-can and asammdf write"
.venv/bin/python tests/peers/mf4_write.py check --srxcan "$srxcan" --frames "${PEER_FRAMES:-2000}"

echo "== our AES-CMAC against cryptography's"
.venv/bin/python tests/peers/cmac_crosscheck.py --srxcan "$srxcan" --count "${PEER_FRAMES:-2000}"
