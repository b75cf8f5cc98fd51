#!/usr/bin/env bash
# Relief against Blender's modifiers on the same job (scripts/peer_compare.py).
# Not run in CI: it installs the bpy wheel (~400 MB) into .venv-bpy.
#
#   scripts/peer_blender.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv-bpy/bin/python ] || { python3.11 -m venv .venv-bpy && .venv-bpy/bin/pip install -q bpy; }
cargo build --release -q -p relief-cli
.venv-bpy/bin/python scripts/peer_compare.py "${1:-5}"
