#!/usr/bin/env bash
# Runs cargo test binaries the way `cargo test` would (working dir = the package's
# dir, CARGO_MANIFEST_DIR and CARGO_PKG_NAME set), one after the other, and fails if
# any failed. run-tests.sh uses it on the host and, through run-in-vm.sh, inside
# the VM.
#
# usage: run-test-binaries.sh LIST [-- TEST-BINARY-ARGS...]
#   LIST: one binary a line, tab-separated: label, executable, package dir, package name
#         and, optionally, test-name filters (space-separated) that go to the binary
#         before ARGS
set -euo pipefail

[ "$#" -ge 1 ] || {
  echo "run-test-binaries: usage: run-test-binaries.sh LIST [-- ARGS...]" >&2
  exit 2
}
list="$1"
shift
if [ "${1:-}" = "--" ]; then shift; fi
[ -r "$list" ] || {
  echo "run-test-binaries: cannot read the list $list" >&2
  exit 2
}

failed=()
passed=()
while IFS=$'\t' read -r label exe dir pkg filter; do
  [ -n "$label" ] || continue
  read -ra filters <<<"${filter:-}"
  echo "== $label ($exe ${filters[*]+${filters[*]} }$*)"
  if [ ! -x "$exe" ]; then
    echo "run-test-binaries: $label: $exe is not an executable (was it built?)" >&2
    failed+=("$label")
    continue
  fi
  set +e
  (cd "$dir" && CARGO_MANIFEST_DIR="$dir" CARGO_PKG_NAME="$pkg" "$exe" ${filters[@]+"${filters[@]}"} "$@")
  rc=$?
  set -e
  if [ "$rc" = 0 ]; then passed+=("$label"); else
    echo "run-test-binaries: $label failed (exit $rc)" >&2
    failed+=("$label")
  fi
done <"$list"

echo "== test binaries: ${#passed[@]} ok${passed[*]:+ (${passed[*]})}, ${#failed[@]} failed${failed[*]:+ (${failed[*]})}"
[ "${#failed[@]}" = 0 ]
