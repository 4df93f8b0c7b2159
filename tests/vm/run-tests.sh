#!/usr/bin/env bash
# Runs the tests that need a real vcan0 (the ones marked
# #[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]):
#   1. sets the VM harness up (setup.sh: packages, kernel, initramfs);
#   2. builds the workspace's test binaries (cargo test --workspace --no-run) and
#      release binaries of srx-controller, srx-sim-ecu and srx-ecu-conformance for
#      the end-to-end runs (vcan_e2e, vcan_conformance: the VM is software-emulated,
#      where a debug lockstep run is about 10 times slower); their dir goes to the
#      tests as SRX_BIN_DIR;
#   3. runs the HOST_TARGETS below on this host with --ignored: tests that boot the
#      VM themselves through srx_tests::vm (one VM per run_on_vcan call);
#   4. runs the GUEST_TARGETS below with --ignored inside ONE VM boot, on its vcan0.
# A crate's integration tests are modules of one binary (tests/it/main.rs):
# "srx-tests --test it vcan_smoke" runs that binary's vcan_smoke:: tests only (the
# other modules left out with --skip, by run-test-binaries.sh), each module a run
# of its own, as each was a binary of its own before.
# A target marked with a trailing '?' may not exist yet (its branch has not landed):
# missing, it is skipped with a warning; present, its failure fails this script.
# A target without '?' must exist.
#
# usage: run-tests.sh [-- TEST-BINARY-ARGS...]   (e.g. -- --nocapture, or a test name filter)
# Environment: SRX_VM_TIMEOUT (seconds for the guest run, default 300),
#              CARGO (default cargo), and what run-in-vm.sh reads.
set -euo pipefail

# ---------------------------------------------------------------- the lists
# "package --test name [module]" | "package --lib" | "package --bin name", '?' = may be missing
HOST_TARGETS=(
  "srx-tests --test it vcan_smoke"
  "srx-tests --test it vcan_e2e"
  "srx-tests --test it vcan_conformance"
  "srx-tests --test it vcan_attack"
)
GUEST_TARGETS=(
  "srx-bus --test it socketcan_vcan"
  "srxcan --test it record_vcan"
)

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
cd "$root"
cargo="${CARGO:-cargo}"
extra=()
if [ "${1:-}" = "--" ]; then
  shift
  extra=("$@")
elif [ "$#" -gt 0 ]; then
  echo "run-tests: unknown argument '$1' (test binary arguments go after --)" >&2
  exit 2
fi

say() { echo "vm-tests: $*"; }
die() {
  echo "vm-tests: error: $*" >&2
  exit 1
}
now_ms() { echo $(($(date +%s%N) / 1000000)); }
secs() { awk -v ms="$1" 'BEGIN { printf "%.1f", ms / 1000 }'; }
t_start=$(now_ms)

# ---------------------------------------------------------------- 1. setup
t=$(now_ms)
bash "$here/setup.sh" || die "tests/vm/setup.sh failed (see above)"
t_setup=$(($(now_ms) - t))

# ---------------------------------------------------------------- 2. build
work="$($cargo metadata --no-deps --format-version 1 | jq -r .target_directory)/vm-tests"
[ -n "$work" ] && [ "$work" != "null/vm-tests" ] || die "cargo metadata gave no target directory"
mkdir -p "$work"
t=$(now_ms)
say "building the workspace's test binaries"
$cargo test --workspace --no-run --message-format=json >"$work/build.json" ||
  die "cargo test --workspace --no-run failed (see above)"
say "building release srx-controller, srx-sim-ecu and srx-ecu-conformance (the end-to-end runs use them)"
$cargo build --release -p srx-app -p srx-ecu-conformance ||
  die "cargo build --release -p srx-app -p srx-ecu-conformance failed (see above)"
export SRX_BIN_DIR
SRX_BIN_DIR="${SRX_BIN_DIR:-$(dirname "$work")/release}"
t_build=$(($(now_ms) - t))
# package dir -> package name, from cargo metadata (package ids don't always carry the name)
$cargo metadata --no-deps --format-version 1 |
  jq -r '.packages[] | [(.manifest_path | sub("/Cargo.toml$"; "")), .name] | @tsv' >"$work/packages.tsv"
# every test executable: package name, kind, target name, executable, package dir
jq -r 'select(.reason == "compiler-artifact" and .executable != null and .profile.test == true)
       | [(.manifest_path | sub("/Cargo.toml$"; "")), .target.kind[0], .target.name, .executable] | @tsv' \
  "$work/build.json" |
  while IFS=$'\t' read -r dir kind name exe; do
    pkg="$(awk -F'\t' -v d="$dir" '$1 == d { print $2 }' "$work/packages.tsv")"
    printf '%s\t%s\t%s\t%s\t%s\n' "$pkg" "$kind" "$name" "$exe" "$dir"
  done >"$work/executables.tsv"

# Writes the list for run-test-binaries.sh of the given targets to the given file.
resolve() { # file targets...
  local file="$1" spec optional pkg flag name module kind label line
  shift
  : >"$file"
  for spec in "$@"; do
    optional=0
    if [[ "$spec" == *\? ]]; then
      optional=1
      spec="${spec%\?}"
    fi
    read -r pkg flag name module <<<"$spec"
    case "$flag" in
      --test) kind="test" ;;
      --bin) kind="bin" ;;
      --lib) kind="lib" ;;
      *) die "bad target '$spec' in run-tests.sh (want: package --test|--bin name [module], or package --lib)" ;;
    esac
    label="$pkg $flag${name:+ $name}${module:+ $module}"
    line="$(awk -F'\t' -v p="$pkg" -v k="$kind" -v n="$name" \
      '$1 == p && $2 == k && (n == "" || $3 == n) { print; exit }' "$work/executables.tsv")"
    if [ -z "$line" ]; then
      if [ "$optional" = 1 ]; then
        echo "vm-tests: warning: $label does not exist (yet): skipped" >&2
        continue
      fi
      die "$label: no such test target in the workspace"
    fi
    IFS=$'\t' read -r pkg kind name exe dir <<<"$line"
    printf '%s\t%s\t%s\t%s\t%s\n' "$label" "$exe" "$dir" "$pkg" "$module" >>"$file"
  done
}
resolve "$work/host.list" "${HOST_TARGETS[@]}"
resolve "$work/guest.list" "${GUEST_TARGETS[@]}"

failed=()
# ---------------------------------------------------------------- 3. host side
t=$(now_ms)
if [ -s "$work/host.list" ]; then
  say "host-side tests (they boot the VM themselves): $(cut -f1 "$work/host.list" | paste -sd, -)"
  bash "$here/run-test-binaries.sh" "$work/host.list" -- --ignored "${extra[@]+"${extra[@]}"}" ||
    failed+=("host-side tests")
fi
t_host=$(($(now_ms) - t))

# ---------------------------------------------------------------- 4. inside the VM
t=$(now_ms)
if [ -s "$work/guest.list" ]; then
  say "tests inside one VM boot: $(cut -f1 "$work/guest.list" | paste -sd, -)"
  tmpdir="$(dirname "$work")/tmp" # CARGO_TARGET_TMPDIR of integration tests: writable inside
  mkdir -p "$tmpdir" "$work/out"
  bash "$here/run-in-vm.sh" --timeout "${SRX_VM_TIMEOUT:-300}" \
    --out "$tmpdir" --out "$work/out" --share "$root" --share "$(dirname "$work")" \
    --env "SRX_VM_OUT=$work/out" -- \
    bash "$here/run-test-binaries.sh" "$work/guest.list" -- --ignored "${extra[@]+"${extra[@]}"}" ||
    failed+=("tests inside the VM")
else
  say "no test targets to run inside the VM (yet)"
fi
t_guest=$(($(now_ms) - t))

t_total=$(($(now_ms) - t_start))
summary="setup $(secs $t_setup) s, build $(secs $t_build) s, host-side VM tests $(secs $t_host) s, in-VM tests $(secs $t_guest) s, total $(secs $t_total) s"
echo "$summary" >"$work/timings.txt"
say "timings: $summary"
[ "${#failed[@]}" = 0 ] || die "failed: ${failed[*]}"
say "all VM tests passed"
