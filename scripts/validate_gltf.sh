#!/usr/bin/env bash
# Runs the Khronos glTF validator (npm package gltf-validator, pinned in
# tools/gltf-validator) on glTF and GLB files Relief writes: the bundled
# example, a glTF input with materials and untextured parts, and a
# conversion. Fails if any file has a validation error. CI runs it.
#
#   scripts/validate_gltf.sh            # needs cargo, node and npm
set -euo pipefail
cd "$(dirname "$0")/.."
tools=tools/gltf-validator
(cd "$tools" && npm ci --no-audit --no-fund --silent)
cargo build --release -q -p relief-cli
relief=target/release/relief
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
data=crates/relief-cli/tests/data
"$relief" displace examples/spot_quadrangulated.obj --map examples/bricks.png --strength 0.02 --tolerance 2e-3 -o "$out/spot.glb" -q
"$relief" displace examples/spot_quadrangulated.obj --map examples/bricks.png --strength 0.02 --tolerance 2e-3 -o "$out/spot.gltf" -q
"$relief" displace "$data/gltf/CesiumMilkTruck.glb" --map "$data/gravel.png" --strength 0.05 --tolerance 0.02 -o "$out/truck.glb" -q
"$relief" displace "$data/gltf/BoxTextured.glb" --map "$data/gravel.png" --strength 0.05 --tolerance 0.01 -o "$out/box.gltf" -q
"$relief" convert "$data/ply/suzanne.ply" "$out/suzanne.glb"
node "$tools/validate.mjs" "$out"/*.glb "$out"/*.gltf
