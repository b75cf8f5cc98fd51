#!/usr/bin/env bash
# Relief against Blender's modifiers on the same job, then against libigl's
# and Open3D's midpoint subdivision (scripts/peer_compare.py).
# Not run in CI: it installs the bpy, libigl and open3d wheels (~1 GB) into
# .venv-bpy; Open3D also needs the system's libusb-1.0 (Debian:
# libusb-1.0-0), and is left out without it.
#
#   scripts/peer_blender.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv-bpy/bin/python ] || { python3.11 -m venv .venv-bpy && .venv-bpy/bin/pip install -q bpy; }
.venv-bpy/bin/python -c "import igl, open3d" 2>/dev/null || .venv-bpy/bin/pip install -q libigl open3d
cargo build --profile dist -q -p relief-cli
.venv-bpy/bin/python scripts/peer_compare.py "${1:-5}"
