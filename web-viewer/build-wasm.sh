#!/usr/bin/env bash
# Builds the browser decoder: decoder-wasm → web-viewer/pkg/crb_decoder.js + crb_decoder_bg.wasm.
#
#   1. cargo, release wasm32 in the dedicated `wasm-release` profile (Cargo.toml), as a cdylib;
#      the crate stays an rlib for native builds, so `--crate-type cdylib` is given here only.
#   2. wasm-bindgen --target web: ES-module glue, no bundler needed.
#   3. wasm-opt: size and speed pass over the bindgen output. From npm's `binaryen` package
#      (a devDependency, version 132): Debian 12's binaryen 108 mis-numbers tables when a
#      module has two (wasm-bindgen's externref table beside the function table) and the
#      result fails at load ("Table.set(): Argument 1 is invalid"). CRB_WASM_OPT_BIN overrides.
#
# Idempotent; needs `rustup target add wasm32-unknown-unknown`, wasm-bindgen-cli 0.2.130 (the
# exact version pinned in decoder-wasm/Cargo.toml) and `npm install`. Prints the sizes at the end.
set -euo pipefail
cd "$(dirname "$0")/.."

WASM_BINDGEN_VERSION=0.2.130
OUT=web-viewer/pkg
TARGET_DIR=target
WASM_OPT_LEVEL=${CRB_WASM_OPT:--Oz}
WASM_OPT=${CRB_WASM_OPT_BIN:-node_modules/.bin/wasm-opt}

if ! command -v wasm-bindgen >/dev/null || [[ "$(wasm-bindgen --version)" != *"$WASM_BINDGEN_VERSION"* ]]; then
  echo "build-wasm: need wasm-bindgen $WASM_BINDGEN_VERSION: cargo install wasm-bindgen-cli --version $WASM_BINDGEN_VERSION" >&2
  exit 1
fi
[[ -x "$WASM_OPT" ]] || command -v "$WASM_OPT" >/dev/null || { echo "build-wasm: need wasm-opt: npm install (binaryen)" >&2; exit 1; }

# simd128: lets LLVM vectorise the per-node transform loop; every browser of the last years
# runs it (Chrome 91, Firefox 89, Safari 16.4). wasm has no fused multiply-add outside
# relaxed-simd, so results stay bit-identical to the native decoder.
RUSTFLAGS="-C target-feature=+simd128${RUSTFLAGS:+ $RUSTFLAGS}" \
  cargo rustc --locked -p crb-decoder --lib --target wasm32-unknown-unknown --profile wasm-release \
  --target-dir "$TARGET_DIR" --crate-type cdylib

RAW="$TARGET_DIR/wasm32-unknown-unknown/wasm-release/crb_decoder.wasm"
mkdir -p "$OUT"
wasm-bindgen "$RAW" --target web --out-dir "$OUT" --out-name crb_decoder
"$WASM_OPT" "$WASM_OPT_LEVEL" --enable-simd --enable-bulk-memory --enable-nontrapping-float-to-int \
  --enable-sign-ext --enable-mutable-globals --enable-reference-types --enable-multivalue \
  "$OUT/crb_decoder_bg.wasm" -o "$OUT/crb_decoder_bg.wasm"

bytes=$(stat -c %s "$OUT/crb_decoder_bg.wasm")
gz=$(gzip -9 -c "$OUT/crb_decoder_bg.wasm" | wc -c)
echo "build-wasm: $OUT/crb_decoder_bg.wasm: $bytes bytes ($gz gzipped, wasm-opt $WASM_OPT_LEVEL)"
if (( bytes >= 150 * 1024 )); then
  echo "build-wasm: the .wasm is over the 150 KB budget" >&2
  exit 1
fi
