#!/usr/bin/env bash
# Builds the encoder with the GPU backend and prints every benchmark figure (markdown tables)
# for the CPU path and the GPU backend on the shared datasets:
#   1. the CPU path on 2 rayon threads (the baseline the issue's 10x target is against),
#   2. the CPU path on all cores of this machine,
#   3. the GPU backend (its CPU share on all cores).
# On a machine with a real GPU run it as is: wgpu takes the high-performance adapter
# (WGPU_ADAPTER_NAME=<substring> picks another). Without one it installs Mesa's lavapipe
# and measures that. Extra arguments go to the runner, e.g. --eps 0.05, or --frames 30
# --step 4 for a quick cut-down run.
#   encoder/examples/gpu_bench.sh [--eps 0.01] [--frames N --step K] [--datasets DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json >/dev/null 2>&1; then
    echo "no Vulkan driver found: installing Mesa (lavapipe)" >&2
    apt-get install -y mesa-vulkan-drivers >&2
fi
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
chmod 0700 "$XDG_RUNTIME_DIR"
cargo build --release --example gpu_bench >&2
echo "## Machine"
echo
command -v nvidia-smi >/dev/null && nvidia-smi -L | sed 's/^/- /' || true
echo "- CPU: $(nproc) threads,$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2)"
echo
echo "## CPU path, 2 threads"
echo
RAYON_NUM_THREADS=2 target/release/examples/gpu_bench --backends cpu "$@"
echo
echo "## CPU path, all threads"
echo
target/release/examples/gpu_bench --backends cpu "$@"
echo
echo "## GPU backend"
echo
target/release/examples/gpu_bench --backends gpu "$@"
