#!/usr/bin/env bash
# Fuzzes the decoder: every target in fuzz/fuzz_targets/ for CRB_FUZZ_SECONDS seconds each
# (default 60), starting from the committed seed corpus. Fails if any target finds a crash,
# a hang or a leak; the input that did it is left in fuzz/artifacts/<target>/.
# Installs what it needs first (idempotently): the nightly toolchain and cargo-fuzz.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds="${CRB_FUZZ_SECONDS:-60}"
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

failed=()
for path in fuzz/fuzz_targets/*.rs; do
    target="$(basename "$path" .rs)"
    echo "==> fuzzing $target for ${seconds}s"
    # New inputs go to fuzz/corpus-new/<target> (ignored by git); the committed seeds in
    # fuzz/corpus/<target> are only read. cargo-fuzz's default build is optimised with debug
    # assertions and overflow checks on, which is what should catch arithmetic on file values.
    # No sanitizer: the workspace forbids unsafe code, so what is hunted is panics, overflow
    # and hangs, and AddressSanitizer would only slow every run down.
    mkdir -p "fuzz/corpus-new/$target"
    seeds=()
    [[ -d "fuzz/corpus/$target" ]] && seeds=("fuzz/corpus/$target")
    if ! cargo +nightly fuzz run --fuzz-dir fuzz --sanitizer none "$target" \
        "fuzz/corpus-new/$target" "${seeds[@]}" -- -max_total_time="$seconds" -timeout=30; then
        failed+=("$target")
    fi
done

if ((${#failed[@]})); then
    echo "fuzzing found crashes in: ${failed[*]} (inputs in fuzz/artifacts/)" >&2
    exit 1
fi
echo "fuzzing: no crashes in ${seconds}s per target"
