#!/usr/bin/env bash
# Installs what the web build and its tests need, each only when missing (idempotent):
# Debian's chromium (Playwright drives it; it cannot download browsers here), the wasm32
# Rust target, wasm-bindgen-cli at the exact version decoder-wasm pins, and the npm packages
# of package-lock.json (three, @playwright/test, binaryen's wasm-opt, esbuild).
set -euo pipefail
cd "$(dirname "$0")/.."

WASM_BINDGEN_VERSION=0.2.130

if [[ ! -x /usr/bin/chromium ]]; then
  echo "web-setup: installing chromium (apt)"
  apt-get install -y chromium >/dev/null || { apt-get update >/dev/null && apt-get install -y chromium >/dev/null; }
fi
if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  echo "web-setup: adding the wasm32-unknown-unknown target"
  rustup target add wasm32-unknown-unknown
fi
if ! command -v wasm-bindgen >/dev/null || [[ "$(wasm-bindgen --version)" != *"$WASM_BINDGEN_VERSION"* ]]; then
  echo "web-setup: installing wasm-bindgen-cli $WASM_BINDGEN_VERSION (a few minutes)"
  # Not --locked: the CLI's own lock file pins crates that no longer build on current Rust.
  cargo install wasm-bindgen-cli --version "$WASM_BINDGEN_VERSION"
fi
if [[ ! -d node_modules/three || ! -d node_modules/@playwright/test || ! -x node_modules/.bin/wasm-opt || ! -x node_modules/.bin/esbuild || package-lock.json -nt node_modules/.package-lock.json ]]; then
  echo "web-setup: npm ci"
  npm ci --no-audit --no-fund
fi
