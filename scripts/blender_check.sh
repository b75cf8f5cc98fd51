#!/usr/bin/env bash
# Imports Relief's OBJ, GLB and PLY output into Blender (bpy from the Python
# package index, in .venv-bpy) and prints the triangle counts Blender sees
# beside Relief's own. Not run in CI (the bpy wheel is ~400 MB).
#
#   scripts/blender_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv-bpy/bin/python ] || { python3.11 -m venv .venv-bpy && .venv-bpy/bin/pip install -q bpy; }
cargo build --release -q -p relief-cli
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
data=crates/relief-cli/tests/data
for ext in obj glb ply; do
  target/release/relief displace examples/spot_quadrangulated.obj --map examples/bricks.png \
    --strength 0.02 --tolerance 1e-3 -o "$out/spot.$ext" --report "$out/spot.$ext.json" -q
  echo "$out/spot.$ext: Relief wrote $(grep -o '"output_triangles": [0-9]*' "$out/spot.$ext.json" | grep -o '[0-9]*$') triangles"
done
target/release/relief displace "$data/gltf/CesiumMilkTruck.glb" --map "$data/gravel.png" --strength 0.05 \
  --tolerance 0.02 -o "$out/truck.glb" --report "$out/truck.json" -q
echo "$out/truck.glb: Relief wrote $(grep -o '"output_triangles": [0-9]*' "$out/truck.json" | grep -o '[0-9]*$') displaced + $(grep -o '"unchanged_triangles": [0-9]*' "$out/truck.json" | grep -o '[0-9]*$') unchanged triangles"
.venv-bpy/bin/python scripts/blender_import.py "$out/spot.obj" "$out/spot.glb" "$out/spot.ply" "$out/truck.glb"
