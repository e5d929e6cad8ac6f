#!/usr/bin/env bash
# The main job: builds everything (crb, the WebAssembly decoder, the viewer), generates the
# procedural demo scene, encodes it (printing the summary and `crb inspect`), and serves the
# viewer on localhost with the demo loaded; open the printed URL. Ctrl-C stops the server.
# Installs what it needs first (idempotently).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
bash web-viewer/setup.sh
exec npm start -- "$@"
