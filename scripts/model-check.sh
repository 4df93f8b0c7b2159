#!/usr/bin/env bash
# The deep run of srx-ecu-core's model checker (ecu-core/tests/it/model.rs):
# the same exploration the test command runs at a bounded depth, here deeper
# and in release. Every invariant of the ECU contract must hold in every state
# reachable within the depth, without a key and with one; the broken variants
# are checked too. Prints the unique states explored and the depth.
#
# Usage: SRX_MODEL_DEPTH=5 bash scripts/model-check.sh
#   SRX_MODEL_DEPTH: actions explored from each of the four start states
#   (power-up, Enabled with a torque, the watchdog's quick stop, Enabled with
#   every counter one below saturation); default 5. Each action more is about
#   eight times the states and the time.
set -euo pipefail
cd "$(dirname "$0")/.."
export SRX_MODEL_DEPTH=${SRX_MODEL_DEPTH:-5}
echo "model check: ${SRX_MODEL_DEPTH} actions from each start state"
cargo test --release -p srx-ecu-core --test it model:: -- --nocapture --test-threads 1 2>&1 |
    grep -E '^(model check|test |test result)|panicked|Unexpected|^- '
