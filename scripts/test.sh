#!/usr/bin/env bash
# Runs every test of the project. Installs what it needs first (idempotently).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
bash web-viewer/setup.sh

step "browser tests (WebAssembly decoder and viewer in headless Chromium)"
npm test

step "cargo test (workspace, optimised tests)"
cargo test --workspace --release --locked

echo "all tests passed"
