#!/usr/bin/env bash
# Fuzzes the decoder and every reader an upload reaches: each target in fuzz/fuzz_targets/ for
# CRB_FUZZ_SECONDS seconds (default 30), CRB_FUZZ_JOBS targets at a time (default: one per
# core), starting from the committed seeds (fuzz/corpus/<target>) and the regressions
# (fuzz/corpus/regressions/<target>). Fails if any target finds a crash, a hang, a leak or,
# for the readers, an input that asks for memory out of proportion to its size (fuzz/src/lib.rs);
# the input that did it is left in fuzz/artifacts/<target>/, and each target's log in
# fuzz/target/logs/. Installs what it needs first (idempotently): nightly and cargo-fuzz.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds="${CRB_FUZZ_SECONDS:-30}"
jobs="${CRB_FUZZ_JOBS:-$(nproc)}"
# Pinned so that every machine fuzzes with the same harness; 0.13.2 builds with --locked.
cargo_fuzz_version="0.13.2"

if ! rustup run nightly rustc --version >/dev/null 2>&1; then
    echo "==> installing the nightly toolchain (cargo-fuzz needs -Z flags)"
    rustup toolchain install nightly --profile minimal
fi
if [[ "$(cargo fuzz --version 2>/dev/null)" != "cargo-fuzz $cargo_fuzz_version" ]]; then
    echo "==> installing cargo-fuzz $cargo_fuzz_version"
    cargo install cargo-fuzz --version "$cargo_fuzz_version" --locked
fi

# One build of every target. cargo-fuzz's default build is optimised with debug assertions and
# overflow checks on, which is what should catch arithmetic on file values. No sanitizer: the
# workspace denies unsafe code (but for a memory map and meshoptimizer's decoders, fuzzed
# upstream), so what is hunted is panics, overflow, hangs and memory, and AddressSanitizer
# would only slow every run down.
echo "==> building the fuzz targets"
cargo +nightly fuzz build --fuzz-dir fuzz --sanitizer none
bin="fuzz/target/$(rustc -vV | sed -n 's/^host: //p')/release"

targets=()
for path in fuzz/fuzz_targets/*.rs; do
    targets+=("$(basename "$path" .rs)")
done
mkdir -p fuzz/target/logs
rm -f fuzz/target/logs/*.failed

# Runs one target; its output goes to its log, and a line says how it ended.
fuzz_one() {
    local target="$1" log="fuzz/target/logs/$1.log"
    # New inputs go to fuzz/corpus-new/<target> (ignored by git); committed seeds are only read.
    local dirs=("fuzz/corpus-new/$target")
    mkdir -p "${dirs[0]}" "fuzz/artifacts/$target"
    for seeds in "fuzz/corpus/$target" "fuzz/corpus/regressions/$target"; do
        [[ -d "$seeds" ]] && dirs+=("$seeds")
    done
    if "$bin/$target" "${dirs[@]}" -max_total_time="$seconds" -timeout=30 -rss_limit_mb=3072 \
        -artifact_prefix="fuzz/artifacts/$target/" >"$log" 2>&1; then
        echo "==> $target: no crashes in ${seconds}s ($(sed -n 's/^Done \([0-9]*\) runs.*/\1/p' "$log") runs)"
    else
        echo "==> $target: FAILED (log: $log)"
        tail -n 30 "$log"
        return 1
    fi
}

echo "==> fuzzing ${#targets[@]} targets for ${seconds}s each, $jobs at a time"
failed=()
running=()
for target in "${targets[@]}"; do
    while ((${#running[@]} >= jobs)); do
        wait -n || true
        still=()
        for pid in "${running[@]}"; do kill -0 "$pid" 2>/dev/null && still+=("$pid"); done
        running=("${still[@]}")
    done
    fuzz_one "$target" || touch "fuzz/target/logs/$target.failed" &
    running+=("$!")
done
wait
for target in "${targets[@]}"; do
    if [[ -e "fuzz/target/logs/$target.failed" ]]; then
        failed+=("$target")
        rm -f "fuzz/target/logs/$target.failed"
    fi
done

if ((${#failed[@]})); then
    echo "fuzzing found crashes in: ${failed[*]} (inputs in fuzz/artifacts/)" >&2
    exit 1
fi
echo "fuzzing: no crashes in ${seconds}s per target"
