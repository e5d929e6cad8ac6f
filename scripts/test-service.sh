#!/usr/bin/env bash
# The encoder service's black-box tests: starts the real `crb serve` / `crb worker` binary
# (and a throw-away PostgreSQL for the scale-out tests) and talks to it over HTTP on the
# loopback interface. Python tooling lives in a virtual environment of its own
# (target/service-venv, made once and reused). Runs tests/service with pytest, warnings as
# errors. Safe to run again.
#   CRB_BIN=path/to/crb   test that binary instead of building target/release/crb
#   CRB_DATASETS=dir      the datasets folder (default: shared/datasets beside the checkout)
#   extra arguments go to pytest (e.g. -k token, -x)
set -euo pipefail
cd "$(dirname "$0")/.."
step() { printf '\n== %s (%s UTC)\n' "$*" "$(date -u +%H:%M:%S)"; }

# Pinned so a run is reproducible.
NUMPY=2.4.6
PYTEST=9.2.0
PYTEST_TIMEOUT=2.4.0
HTTPX=0.29.0
SCHEMATHESIS=4.32.5
HYPOTHESIS=6.173.3
# An S3-compatible server on loopback for the s3:// store's test.
MOTO=5.2.7

venv=target/service-venv
if [[ ! -x "$venv/bin/python" ]]; then
    step "creating $venv"
    python3 -m venv "$venv"
fi
step "installing numpy $NUMPY, pytest $PYTEST, httpx $HTTPX, schemathesis $SCHEMATHESIS, moto $MOTO"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "numpy==$NUMPY" "pytest==$PYTEST" "pytest-timeout==$PYTEST_TIMEOUT" "httpx==$HTTPX" \
    "schemathesis==$SCHEMATHESIS" "hypothesis==$HYPOTHESIS" "moto[server]==$MOTO"

# PostgreSQL's server binaries (initdb, pg_ctl, postgres): Debian's package, no system
# service is started; the tests run their own cluster in a temporary directory.
if ! compgen -G '/usr/lib/postgresql/*/bin/initdb' >/dev/null; then
    step "installing postgresql (Debian)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y --no-install-recommends postgresql >/dev/null \
        || { apt-get update >/dev/null && apt-get install -y --no-install-recommends postgresql >/dev/null; }
    # the package's post-install may start a cluster on 5432: the tests need none
    if command -v pg_ctlcluster >/dev/null; then
        for conf in /etc/postgresql/*/*; do
            [[ -d "$conf" ]] || continue
            pg_ctlcluster "$(basename "$(dirname "$conf")")" "$(basename "$conf")" stop 2>/dev/null || true
        done
    fi
fi

if [[ -z "${CRB_BIN:-}" ]]; then
    step "building crb (release)"
    cargo build --release --locked -p crb-cli
    CRB_BIN="$PWD/target/release/crb"
fi
CRB_BIN="$(realpath "$CRB_BIN")"
export CRB_BIN
"$CRB_BIN" serve --help >/dev/null

# Keep the work tree clean: no __pycache__ beside the tests, hypothesis' files under target/.
export PYTHONDONTWRITEBYTECODE=1
export HYPOTHESIS_STORAGE_DIRECTORY="$PWD/target/service-hypothesis"

step "pytest (tests/service against $CRB_BIN)"
"$venv/bin/python" -m pytest -W error -q tests/service "$@"
