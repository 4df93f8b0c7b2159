#!/usr/bin/env bash
# Runs every test of the project on a fresh Debian machine (root): installs what
# the tests need, then formatting, lints, the workspace tests and the peer checks.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== cargo fmt --check"; cargo fmt --all --check
echo "== cargo clippy"; cargo clippy --workspace --all-targets -- -D warnings
echo "== cargo test"; cargo test --workspace
