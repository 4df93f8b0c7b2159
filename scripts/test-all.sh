#!/usr/bin/env bash
# Runs every test of the project on a fresh Debian machine (as root) and installs
# what the tests need on the way:
#   1. formatting and lints (cargo fmt --check, clippy -D warnings);
#   2. the Python peers (.venv with cantools, python-can, mcap) and the cantools
#      / python-can cross-check (scripts/peers.sh);
#   3. Debian's Chromium and the pinned npm packages for the browser test of the
#      person page (tests/browser/setup.sh), and tmux for the terminal tests of
#      `srxcan monitor`, then every workspace test, with the peer, browser and
#      terminal tests required (SRX_REQUIRE_PEERS=1); among them every fuzz
#      target's checks over its seeds and their mutations (fuzz-checks/; the
#      coverage-guided engine is scripts/fuzz.sh, not run here);
#   4. the tests that need a real vcan0, inside a qemu VM with a stock Debian
#      kernel (tests/vm/run-tests.sh installs qemu, busybox, can-utils and the
#      kernel on first use).
# Usage: bash scripts/test-all.sh        (from anywhere; about 10 minutes cold)
set -euo pipefail
cd "$(dirname "$0")/.."
t0=$(date +%s)
step() { printf '\n== %s (%ss)\n' "$*" "$(($(date +%s) - t0))"; }

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy -D warnings"
cargo clippy --workspace --all-targets -- -D warnings

step "Python peers: cantools and python-can cross-check"
bash scripts/peers.sh

step "browser test set-up: chromium, playwright-core"
bash tests/browser/setup.sh

step "terminal test set-up: tmux"
if ! command -v tmux >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq tmux >/dev/null
    else
        echo "test-all.sh: tmux is needed for the srxcan monitor tests (apt-get install tmux)" >&2
        exit 1
    fi
fi

step "cargo test --workspace (peer, browser and terminal tests required)"
SRX_REQUIRE_PEERS=1 cargo test --workspace

step "tests on a real vcan0 (qemu VM)"
bash tests/vm/run-tests.sh

step "all tests passed"
