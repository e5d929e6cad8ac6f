#!/usr/bin/env bash
# Builds the encoder with the GPU backend and prints every benchmark figure (markdown) for
# the CPU path and the GPU backend on the shared datasets. On a machine with a real GPU, run
# it as is (wgpu picks the high-performance adapter; WGPU_ADAPTER_NAME=... picks another);
# without one it installs Mesa's lavapipe and measures that.
#   encoder/examples/gpu_bench.sh [--eps 0.01] [--frames N --step K]
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1; then
    echo "no Vulkan driver found: installing Mesa (lavapipe)" >&2
    apt-get install -y mesa-vulkan-drivers >&2
fi
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
chmod 0700 "$XDG_RUNTIME_DIR"
command -v nvidia-smi >/dev/null && nvidia-smi -L || true
echo "CPU: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2)"
cargo build --release --example gpu_bench >&2
target/release/examples/gpu_bench "$@"
