#!/usr/bin/env bash
# Proves that srx-ecu-core's own object code cannot panic: builds the crate
# alone (no std, the `no-panic` profile of the workspace Cargo.toml: release,
# panic = "abort", one codegen unit) and lists the symbols its rlib's object
# files reference but do not define (nm -u). A reference to a panic entry
# point (core::panicking::*, panic_bounds_check, unwrap_failed, expect_failed,
# the slice and str index failures, panic_fmt, begin_panic) means some line
# of the crate -- or a generic of a dependency instantiated in it -- can still
# panic: the script fails naming the symbol.
#
# The rlib holds every non-generic function of the crate; srx-ecu-core's API
# (Ecu, EcuConfig) is not generic, so all of it is compiled here.
#
# Usage: bash scripts/check-no-panic.sh [--target TRIPLE]
#   (a board's firmware author: --target thumbv7em-none-eabihf, with that
#    target's rustup component and, if the host's nm cannot read its objects,
#    NM=arm-none-eabi-nm or NM=llvm-nm)
set -euo pipefail
cd "$(dirname "$0")/.."
NM=${NM:-nm}
target_args=()
if [ "${1:-}" = "--target" ] && [ -n "${2:-}" ]; then
    target_args=(--target "$2")
fi

json=$(cargo build -p srx-ecu-core --no-default-features --profile no-panic "${target_args[@]}" \
    --message-format=json 2>/dev/null)
rlib=$(printf '%s\n' "$json" | grep '"compiler-artifact"' | grep '"name":"srx_ecu_core"' |
    grep -o '"[^"]*libsrx_ecu_core[^"]*\.rlib"' | tr -d '"' | tail -n 1 || true)
if [ -z "$rlib" ] || [ ! -f "$rlib" ]; then
    echo "check-no-panic.sh: could not build srx-ecu-core or find its rlib" >&2
    cargo build -p srx-ecu-core --no-default-features --profile no-panic "${target_args[@]}" >&2
    exit 1
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && ar x "$rlib")
objects=("$work"/*.o)
if [ ! -e "${objects[0]}" ]; then
    echo "check-no-panic.sh: $rlib holds no object files" >&2
    exit 1
fi
defined=$("$NM" --defined-only "${objects[@]}" 2>/dev/null | awk 'NF >= 3 { print $3 }' | grep -c . || true)
undefined=$("$NM" -u "${objects[@]}" 2>/dev/null | awk '{ print $NF }' | grep -v ':$' | sort -u)

pattern='panic|unwrap_failed|expect_failed|slice_(start_|end_)?index|index_order_fail|str_index_overflow|begin_unwind|assert_failed'
bad=$(printf '%s\n' "$undefined" | grep -E "$pattern" || true)
if [ -n "$bad" ]; then
    echo "check-no-panic.sh: srx-ecu-core's object code references panic entry points:" >&2
    while IFS= read -r sym; do
        printf '  %s\n' "$sym" >&2
        if command -v c++filt >/dev/null; then
            printf '    = %s\n' "$(printf '%s\n' "$sym" | c++filt)" >&2
        fi
    done <<<"$bad"
    exit 1
fi
echo "check-no-panic.sh: srx-ecu-core: $defined symbols defined in ${#objects[@]} object file(s), $(printf '%s\n' "$undefined" | grep -c .) referenced, no panic entry point"
