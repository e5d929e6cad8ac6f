#!/usr/bin/env bash
# Runs every test of the project. Installs what it needs first (idempotently).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh

step "cargo test (workspace, release-optimised tests)"
cargo test --workspace --release --locked

echo "all tests passed"
