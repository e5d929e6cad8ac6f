#!/usr/bin/env bash
# A manual check, not part of test.sh (Blender is a 300 MB install): Blender's glTF importer
# plays `crb export`'s file, every vertex within float rounding of the native decode. Installs
# Debian's blender and python3-numpy when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v blender >/dev/null || ! python3 -c 'import numpy' 2>/dev/null; then
    apt-get install -y --no-install-recommends blender python3-numpy >/dev/null
fi
cargo build --release --locked --quiet -p crb-cli
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
target/release/crb demo -o "$dir/demo.crb" --eps 0.01 --quiet >/dev/null
target/release/crb export "$dir/demo.crb" -o "$dir/demo.glb"
target/release/crb decode "$dir/demo.crb" -o "$dir/demo.npy"
blender -b --python tests/blender/import_check.py -- "$dir/demo.glb" "$dir/demo.npy" 30 2>&1 | grep '^blender:'
