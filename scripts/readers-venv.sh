#!/usr/bin/env bash
# The Python tools whose files the readers' tests read (encoder/tests/foreign_writers.rs):
# meshio and VTK in a virtual environment of their own, target/readers-venv (made once,
# reused). Called by scripts/test.sh; safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

# Pinned so a run is reproducible.
MESHIO=5.3.5
VTK=9.7.2
NUMPY=2.4.6

venv=target/readers-venv
if [[ ! -x "$venv/bin/python" ]]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "meshio==$MESHIO" "vtk==$VTK" "numpy==$NUMPY"
