#!/usr/bin/env bash
# Runs every test of the project. Installs what it needs first (idempotently).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
bash web-viewer/setup.sh

# The GPU backend's tests run on Mesa's software Vulkan driver (lavapipe). In CI (CI=true) a
# missing adapter fails them; elsewhere they are skipped with the reason printed.
if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1; then
    step "installing mesa-vulkan-drivers (lavapipe)"
    apt-get install -y mesa-vulkan-drivers >/dev/null || { apt-get update >/dev/null && apt-get install -y mesa-vulkan-drivers >/dev/null; }
fi
export WGPU_BACKEND=vulkan
if [[ -z "${XDG_RUNTIME_DIR:-}" || ! -d "$XDG_RUNTIME_DIR" ]]; then
    XDG_RUNTIME_DIR="$(mktemp -d)"
    export XDG_RUNTIME_DIR
fi
chmod 0700 "$XDG_RUNTIME_DIR"

step "browser tests (WebAssembly decoder and viewer in headless Chromium)"
npm test

step "meshio and VTK for the readers' tests (target/readers-venv)"
bash scripts/readers-venv.sh

step "cargo test (workspace, optimised tests)"
cargo test --workspace --release --locked

step "Python package (maturin wheel, pytest)"
bash scripts/test-python.sh

step "encoder service (crb serve / crb worker over HTTP, PostgreSQL, schemathesis)"
CRB_BIN="$PWD/target/release/crb" bash scripts/test-service.sh

step "fuzzing the decoder and the readers (CRB_FUZZ_SECONDS per target, default 30, one target per core)"
bash scripts/fuzz.sh

echo "all tests passed"
