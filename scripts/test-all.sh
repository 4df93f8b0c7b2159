#!/usr/bin/env bash
# Runs every test of the project on a fresh Debian machine (as root) and installs
# what the tests need on the way:
#   0. in the background from the start, scripts/provision.sh: the VM harness
#      (qemu, busybox, can-utils, a stock Debian kernel), Debian's Chromium and
#      the pinned npm packages, tmux, and the Python peers' venv (cantools,
#      python-can, mcap, asammdf, cryptography) -- network-bound, so it overlaps
#      the CPU-bound steps 1 and 2;
#   1. formatting and lints (cargo fmt --check, clippy -D warnings), and
#      srx-protocol and srx-ecu-core built alone without std, and
#      srx-ecu-core's object code checked for panic entry points;
#   2. building every test binary and the release binaries the VM runs use;
#   3. the peer cross-checks (scripts/peers.sh: cantools, python-can, asammdf,
#      cryptography);
#   4. every workspace test, with the peer, browser and terminal tests required
#      (SRX_REQUIRE_PEERS=1); among them every fuzz target's checks over its
#      seeds and their mutations (fuzz-checks/; the coverage-guided engine is
#      scripts/fuzz.sh, not run here);
#   5. the tests that need a real vcan0, inside a qemu VM with a stock Debian
#      kernel (tests/vm/run-tests.sh).
# Usage: bash scripts/test-all.sh        (from anywhere; about 15 minutes cold)
set -euo pipefail
cd "$(dirname "$0")/.."
t0=$(date +%s)
step() { printf '\n== %s (%ss)\n' "$*" "$(($(date +%s) - t0))"; }

# A CI machine builds once from scratch: incremental compilation's records
# would cost time and disk for a second build that never comes.
if [ -n "${CI:-}" ]; then export CARGO_INCREMENTAL=0; fi

mkdir -p target
provision_log=target/provision.log
step "provisioning in the background (scripts/provision.sh > $provision_log)"
bash scripts/provision.sh >"$provision_log" 2>&1 &
provision_pid=$!
# Waits for the provisioning and shows its log; fails the run if it failed.
provisioned=0
wait_provision() {
    [ "$provisioned" = 0 ] || return 0
    provisioned=1
    local rc=0
    wait "$provision_pid" || rc=$?
    sed 's/^/  | /' "$provision_log"
    if [ "$rc" != 0 ]; then
        echo "test-all.sh: scripts/provision.sh failed (exit $rc); its log is above" >&2
        exit 1
    fi
}
# A failure before the wait leaves the installer to finish (killing apt or pip
# half-way would leave a broken install behind); say where its log is.
trap '[ "$provisioned" = 1 ] || echo "test-all.sh: scripts/provision.sh goes on in the background; its log: $provision_log" >&2' EXIT

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy -D warnings"
cargo clippy --workspace --all-targets -- -D warnings

# The protocol crate is what a board's firmware links: it must build alone,
# without its std and alloc features (the workspace build unifies features, so
# only a build of the crate by itself shows a std dependency creeping in).
step "srx-protocol without std (cargo build -p srx-protocol --no-default-features)"
cargo build -q -p srx-protocol --no-default-features

# The ECU's state machine is what a board's firmware links too: no std, and
# no panic entry point left in its object code (release, panic = "abort").
step "srx-ecu-core without std (cargo build -p srx-ecu-core --no-default-features)"
cargo build -q -p srx-ecu-core --no-default-features
step "srx-ecu-core cannot panic (scripts/check-no-panic.sh)"
bash scripts/check-no-panic.sh

step "building the test binaries and the VM runs' release binaries"
cargo test --workspace --no-run -q
cargo build --release -q -p srx-app -p srx-ecu-conformance

step "waiting for the provisioning"
wait_provision

step "Python peers: cantools, python-can, asammdf and cryptography cross-checks"
bash scripts/peers.sh

step "cargo test --workspace (peer, browser and terminal tests required)"
SRX_REQUIRE_PEERS=1 cargo test --workspace

step "tests on a real vcan0 (qemu VM)"
bash tests/vm/run-tests.sh

step "all tests passed"
