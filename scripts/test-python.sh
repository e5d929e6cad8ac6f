#!/usr/bin/env bash
# The Python package's tests: builds python/ into an abi3 wheel with maturin, installs it in a
# virtual environment of its own (target/python-venv, made once and reused) and runs
# python/tests with pytest, warnings as errors. Called by scripts/test.sh; safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
step() { printf '\n== %s (%s UTC)\n' "$*" "$(date -u +%H:%M:%S)"; }

# Pinned so a run is reproducible; bump together with python/pyproject.toml's bounds.
MATURIN=1.16.0
NUMPY=2.4.6
PYTEST=9.2.0
USD_CORE=26.11

venv=target/python-venv
if [[ ! -x "$venv/bin/python" ]]; then
    step "creating $venv"
    python3 -m venv "$venv"
fi
step "installing maturin $MATURIN, numpy $NUMPY, pytest $PYTEST, usd-core $USD_CORE"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "maturin==$MATURIN" "numpy==$NUMPY" "pytest==$PYTEST" "usd-core==$USD_CORE"

step "building the wheel (maturin, release, CPU-only encoder)"
# The root target/ holds the shared crates already built by the Rust tests.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
wheels=target/python-wheels
rm -rf "$wheels"
"$venv/bin/maturin" build --release --locked --manifest-path python/Cargo.toml \
    --interpreter "$venv/bin/python" --out "$wheels"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps "$wheels"/crb-*.whl

step "pytest (python/tests)"
# From the repository root, so `import crb` is the installed wheel, not the python/crb sources.
"$venv/bin/python" -m pytest -p no:cacheprovider -W error -q python/tests
