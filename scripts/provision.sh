#!/usr/bin/env bash
# Installs everything the tests need that is not a crate, one step after the
# other (they share apt's lock): the VM harness (qemu, busybox, can-utils, a
# Debian kernel: tests/vm/setup.sh), Debian's Chromium and the pinned npm
# packages (tests/browser/setup.sh), tmux (for the `srxcan monitor` terminal
# tests), and the Python peers' venv (scripts/peers.sh --install-only).
# Idempotent: what is in place is left alone. scripts/test-all.sh runs it in the
# background while the workspace compiles, since it waits on the network and the
# compiler waits on the CPU.
# Usage: bash scripts/provision.sh     (as root on a fresh Debian machine)
set -euo pipefail
cd "$(dirname "$0")/.."
t0=$(date +%s)
step() { printf '== provision: %s (%ss)\n' "$*" "$(($(date +%s) - t0))"; }

step "VM harness (tests/vm/setup.sh)"
bash tests/vm/setup.sh

step "browser test (tests/browser/setup.sh)"
bash tests/browser/setup.sh

step "tmux"
if ! command -v tmux >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq -o DPkg::Lock::Timeout=600 tmux >/dev/null
    else
        echo "provision.sh: tmux is needed for the srxcan monitor tests (apt-get install tmux)" >&2
        exit 1
    fi
fi

step "Python peers' venv (scripts/peers.sh --install-only)"
bash scripts/peers.sh --install-only

step "done"
