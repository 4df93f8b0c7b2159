#!/usr/bin/env bash
# Coverage-guided fuzzing of every reader of outside input (cargo-fuzz,
# libFuzzer; the targets are in fuzz/fuzz_targets/, what each asserts in
# fuzz-checks/, their seeds in fuzz/seeds/). CI does not run this (its cold
# build is too costly): cargo test runs the same checks over the seeds.
#
#   bash scripts/fuzz.sh [TARGET|all] [SECONDS]   build, then run each target for SECONDS (default 60)
#   bash scripts/fuzz.sh list                     the targets
#   bash scripts/fuzz.sh repro TARGET FILE        run one input (a crash artifact) through TARGET
#
# Per target it prints executions, exec/s, libFuzzer's coverage (cov: edges,
# ft: features) and the corpus size, and any crash with the file holding the
# input (fuzz/artifacts/TARGET/); it exits 1 if any target crashed.
#
# Environment:
#   FUZZ_SANITIZER  none (default) or address: cargo fuzz's -s
#   FUZZ_PROFILE    release (default) or dev (builds faster, runs slower)
#   FUZZ_TARGET_DIR where to build (default fuzz/target)
#   FUZZ_RSS_MB     libFuzzer's -rss_limit_mb (default 2048): more is a crash
#   FUZZ_RUNS       stop each target after this many executions (libFuzzer's
#                   -runs), or at SECONDS, whichever comes first: e.g.
#                   FUZZ_RUNS=10000000 bash scripts/fuzz.sh all 5400
#   FUZZ_TRACE_COMPARES
#                   1 (default) or 0: 0 builds without libFuzzer's comparison
#                   tracing (cargo fuzz --no-trace-compares, into
#                   FUZZ_TARGET_DIR-no-cmp): about twice the executions a
#                   second for dbc_load, whose time goes mostly to tracing
#                   the grammar's compares, but mutations no longer learn
#                   the values an input is compared with. Use it to go on
#                   from a corpus grown with tracing, not to start one.
#   GLIBC_TUNABLES  default glibc.malloc.mmap_threshold=4194304:
#                   glibc.malloc.trim_threshold=16777216 for the fuzzers, so
#                   a block of a few hundred KB that an input allocates and
#                   frees (the BLF writer's deflate state) is reused from the
#                   heap instead of mapped and faulted in afresh each time:
#                   the blf target spent almost half its time in the kernel.
#
# The working corpus (fuzz/corpus/TARGET, not committed) starts from the
# committed seeds and grows as the fuzzer finds new coverage. cargo-fuzz needs
# a nightly compiler; RUSTC_BOOTSTRAP=1 lets the stable one build it.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

TARGETS=(candump mcap dbc_load dbc_decode typed_decode experiment log_read asc trc pycsv blf mf4)
sanitizer=${FUZZ_SANITIZER:-none}
profile=${FUZZ_PROFILE:-release}
target_dir=${FUZZ_TARGET_DIR:-$root/fuzz/target}
rss_mb=${FUZZ_RSS_MB:-2048}
runs=${FUZZ_RUNS:-}
trace_compares=${FUZZ_TRACE_COMPARES:-1}
case $trace_compares in
1) ;;
0) target_dir=${target_dir}-no-cmp ;;
*)
    echo "fuzz.sh: FUZZ_TRACE_COMPARES must be 1 or 0, not '$trace_compares'" >&2
    exit 2
    ;;
esac
export GLIBC_TUNABLES=${GLIBC_TUNABLES:-glibc.malloc.mmap_threshold=4194304:glibc.malloc.trim_threshold=16777216}
export RUSTC_BOOTSTRAP=1

die() {
    echo "fuzz.sh: $*" >&2
    exit 2
}

if [ "${1:-}" = list ]; then
    printf '%s\n' "${TARGETS[@]}"
    exit 0
fi

ensure_cargo_fuzz() {
    if ! cargo fuzz --version >/dev/null 2>&1; then
        echo "fuzz.sh: installing cargo-fuzz (cargo install cargo-fuzz --locked)" >&2
        cargo install cargo-fuzz --locked
    fi
}

build() {
    local flags=(-s "$sanitizer" --fuzz-dir fuzz --target-dir "$target_dir")
    [ "$trace_compares" = 0 ] && flags+=(--no-trace-compares)
    case $profile in
    release) ;;
    dev) flags+=(--dev) ;;
    *) die "FUZZ_PROFILE must be release or dev, not '$profile'" ;;
    esac
    local t0=$SECONDS
    cargo fuzz build "${flags[@]}" "$@"
    echo "fuzz.sh: built ($profile, sanitizer $sanitizer) in $((SECONDS - t0)) s" >&2
}

binary() {
    local dir=release
    [ "$profile" = dev ] && dir=debug
    echo "$target_dir/x86_64-unknown-linux-gnu/$dir/$1"
}

known() {
    local t
    for t in "${TARGETS[@]}"; do [ "$t" = "$1" ] && return 0; done
    return 1
}

if [ "${1:-}" = repro ]; then
    [ $# = 3 ] || die "usage: scripts/fuzz.sh repro TARGET FILE"
    known "$2" || die "no target '$2' (scripts/fuzz.sh list)"
    [ -f "$3" ] || die "$3: no such file"
    ensure_cargo_fuzz
    build "$2"
    # One run of the input: the panic message and backtrace say what failed.
    RUST_BACKTRACE=1 exec "$(binary "$2")" -rss_limit_mb="$rss_mb" "$3"
fi

which=${1:-all}
seconds=${2:-60}
[[ $seconds =~ ^[1-9][0-9]*$ ]] || die "SECONDS must be a whole number above 0, not '$seconds'"
[ -z "$runs" ] || [[ $runs =~ ^[1-9][0-9]*$ ]] || die "FUZZ_RUNS must be a whole number above 0, not '$runs'"
if [ "$which" = all ]; then
    run=("${TARGETS[@]}")
else
    known "$which" || die "no target '$which' (scripts/fuzz.sh list)"
    run=("$which")
fi

ensure_cargo_fuzz
if [ "$which" = all ]; then build; else build "$which"; fi

logs=$root/fuzz/logs
mkdir -p "$logs"
crashed=()
summary=()
for t in "${run[@]}"; do
    corpus=$root/fuzz/corpus/$t
    artifacts=$root/fuzz/artifacts/$t/
    mkdir -p "$corpus" "$artifacts"
    log=$logs/$t.log
    echo "fuzz.sh: $t for ${seconds} s" >&2
    rc=0
    # The corpus directory first: libFuzzer writes new inputs to it; the seeds
    # are read only.
    nice -n 10 "$(binary "$t")" \
        -max_total_time="$seconds" ${runs:+-runs="$runs"} -print_final_stats=1 -rss_limit_mb="$rss_mb" -timeout=20 \
        -artifact_prefix="$artifacts" "$corpus" "$root/fuzz/seeds/$t" >"$log" 2>&1 || rc=$?
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
    cov=$(grep -o ' cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f3)
    ft=$(grep -o ' ft: [0-9]*' "$log" | tail -1 | cut -d' ' -f3)
    units=$(find "$corpus" -type f | wc -l)
    line=$(printf '%-13s %12s execs %8s exec/s  cov %6s  ft %7s  corpus %6s' \
        "$t" "${execs:-?}" "${rate:-?}" "${cov:-?}" "${ft:-?}" "$units")
    if [ "$rc" != 0 ]; then
        input=$(sed -n 's/.*Test unit written to \(.*\)$/\1/p' "$log" | tail -1)
        what=$(grep -m1 -E 'panicked at|ERROR: libFuzzer|ERROR: AddressSanitizer' "$log" || true)
        line="$line  CRASH (exit $rc): ${what:-see $log}; input ${input:-none}; reproduce: bash scripts/fuzz.sh repro $t ${input:-FILE}"
        crashed+=("$t")
        tail -40 "$log" >&2
    fi
    summary+=("$line")
    echo "$line"
done

echo
printf '%s\n' "${summary[@]}"
if [ ${#crashed[@]} != 0 ]; then
    echo "fuzz.sh: crashes in: ${crashed[*]} (logs in fuzz/logs/, inputs in fuzz/artifacts/)" >&2
    exit 1
fi
