#!/usr/bin/env bash
# Runs the cargo-fuzz targets (fuzz/, docs/fuzzing.md) for a bounded time each and prints what
# they did: executions, exec/s, libFuzzer's coverage (cov: edges, ft: features), corpus size and
# crashes. The table also goes to out/fuzz/summary.md; logs, the grown corpora and any crash
# artifacts stay under out/fuzz/ (not committed: a crash becomes a regression test instead).
#
#   scripts/fuzz.sh [SECONDS_PER_TARGET (default 60)] [TARGET...]   (default: every target)
#
# Environment: FUZZ_SANITIZER (address, the default, or none), FUZZ_ARGS (more libFuzzer flags),
# CARGO_BUILD_JOBS (e.g. 1 on a small shared machine: the build includes tract).
# Needs the nightly toolchain; installs cargo-fuzz from crates.io if it is missing.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
secs=${1:-60}
shift || true
if ! [[ $secs =~ ^[0-9]+$ ]] || [ "$secs" -eq 0 ]; then
    echo "usage: scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]" >&2
    exit 2
fi
sanitizer=${FUZZ_SANITIZER:-address}
out=$root/out/fuzz
mkdir -p "$out"

if ! cargo +nightly --version >/dev/null 2>&1; then
    echo "fuzz.sh: needs the nightly toolchain (rustup toolchain install nightly)" >&2
    exit 1
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "fuzz.sh: installing cargo-fuzz" >&2
    cargo install cargo-fuzz --locked
fi

cd "$root/fuzz"
# Many codegen units: a quicker build of tract (which laei-policy and the bridge link).
build_opts=(--sanitizer "$sanitizer" --codegen-units 16)
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    mapfile -t targets < <(cargo +nightly fuzz list)
fi
echo "fuzz.sh: building ${targets[*]} (sanitizer: $sanitizer)" >&2
cargo +nightly fuzz build "${build_opts[@]}"

rows=()
total_crashes=0
for t in "${targets[@]}"; do
    corpus=$out/corpus/$t
    artifacts=$out/artifacts/$t
    log=$out/$t.log
    mkdir -p "$corpus" "$artifacts"
    dict=()
    if [ -f "dict/$t.dict" ]; then
        dict=(-dict="dict/$t.dict")
    fi
    before=$(find "$artifacts" -type f | wc -l)
    echo "fuzz.sh: $t for ${secs}s" >&2
    # New inputs go to out/fuzz/corpus/$t; the committed seeds in fuzz/corpus/$t are only read.
    # shellcheck disable=SC2086
    cargo +nightly fuzz run "${build_opts[@]}" "$t" "$corpus" "corpus/$t" -- \
        -max_total_time="$secs" -print_final_stats=1 -timeout=10 -rss_limit_mb=2048 \
        -artifact_prefix="$artifacts/" "${dict[@]}" ${FUZZ_ARGS:-} >"$log" 2>&1 || true
    after=$(find "$artifacts" -type f | wc -l)
    crashes=$((after - before))
    total_crashes=$((total_crashes + crashes))
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
    last=$(grep -E '^#[0-9]+.*cov: ' "$log" | tail -1 || true)
    cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
    ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
    corp=$(sed -n 's/.* corp: \([0-9]*\/[0-9A-Za-z]*\).*/\1/p' <<<"$last")
    rows+=("| $t | ${execs:-?} | ${rate:-?} | ${cov:-?} | ${ft:-?} | ${corp:-?} | $crashes |")
    if [ "$crashes" -gt 0 ]; then
        echo "fuzz.sh: $t crashed; see $log and $artifacts" >&2
    fi
done

{
    echo "# Fuzzing: ${secs} s per target, sanitizer $sanitizer ($(date -u +%Y-%m-%dT%H:%MZ))"
    echo
    echo "| target | executions | exec/s | cov | ft | corpus (inputs/size) | crashes |"
    echo "|---|---:|---:|---:|---:|---:|---:|"
    printf '%s\n' "${rows[@]}"
} | tee "$out/summary.md"
[ "$total_crashes" -eq 0 ]
