#!/usr/bin/env bash
# The main job: builds crb, generates the procedural demo scene, encodes it, and prints the
# summary and `crb inspect`. Installs what it needs first (idempotently).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh

step "building crb (release)"
cargo build --release --locked -p crb-encoder --bin crb
mkdir -p target/demo
step "encoding the demo scene"
./target/release/crb demo -o target/demo/demo.crb --eps 0.005 --scene-output target/demo/demo.npy
