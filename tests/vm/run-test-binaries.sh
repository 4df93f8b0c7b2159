#!/usr/bin/env bash
# Runs cargo test binaries the way `cargo test` would (working dir = the package's
# dir, CARGO_MANIFEST_DIR and CARGO_PKG_NAME set), one after the other, and fails if
# any failed. run-tests.sh uses it on the host and, through run-in-vm.sh, inside
# the VM.
#
# usage: run-test-binaries.sh LIST [-- TEST-BINARY-ARGS...]
#   LIST: one binary a line, tab-separated: label, executable, package dir, package
#   name and, optionally, a module: then only the tests under MODULE:: of that binary
#   run (a crate's tests are modules of one binary, tests/it/main.rs). The other
#   top-level modules are left out with --skip, so a name filter among the ARGS still
#   narrows the module's tests instead of adding others.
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

# The test names of a binary, one a line (its --list, in its package's dir).
names() { # exe dir [args...]
  local exe="$1" dir="$2"
  shift 2
  (cd "$dir" && "$exe" --list "$@") | sed -n 's/: test$//p' | sort
}

# Sets `only` to the --skip arguments that leave exactly the tests under
# MODULE:: of the binary, or fails saying why.
only_module() { # exe dir module
  local exe="$1" dir="$2" module="$3" all want others got m
  all="$(names "$exe" "$dir")" || return 1
  want="$(grep "^$module::" <<<"$all" || true)"
  if [ -z "$want" ]; then
    echo "run-test-binaries: $exe has no tests under $module::" >&2
    return 1
  fi
  if grep -qv "::" <<<"$all"; then
    echo "run-test-binaries: $exe has tests outside modules: cannot run $module:: alone" >&2
    return 1
  fi
  others="$(sed 's/::.*//' <<<"$all" | sort -u | grep -vx "$module" || true)"
  only=()
  for m in $others; do only+=(--skip "$m::"); done
  got="$(names "$exe" "$dir" "${only[@]+"${only[@]}"}")" || return 1
  if [ "$got" != "$want" ]; then
    echo "run-test-binaries: skipping the other modules of $exe does not leave exactly $module::'s tests" >&2
    return 1
  fi
}

failed=()
passed=()
while IFS=$'\t' read -r label exe dir pkg module; do
  [ -n "$label" ] || continue
  echo "== $label ($exe $*)"
  if [ ! -x "$exe" ]; then
    echo "run-test-binaries: $label: $exe is not an executable (was it built?)" >&2
    failed+=("$label")
    continue
  fi
  only=()
  if [ -n "${module:-}" ] && ! only_module "$exe" "$dir" "$module"; then
    failed+=("$label")
    continue
  fi
  set +e
  (cd "$dir" && CARGO_MANIFEST_DIR="$dir" CARGO_PKG_NAME="$pkg" "$exe" "$@" "${only[@]+"${only[@]}"}")
  rc=$?
  set -e
  if [ "$rc" = 0 ]; then passed+=("$label"); else
    echo "run-test-binaries: $label failed (exit $rc)" >&2
    failed+=("$label")
  fi
done <"$list"

echo "== test binaries: ${#passed[@]} ok${passed[*]:+ (${passed[*]})}, ${#failed[@]} failed${failed[*]:+ (${failed[*]})}"
[ "${#failed[@]}" = 0 ]
