#!/usr/bin/env bash
# How many error-mode refinements the budget search runs, over budgets from
# 10 k to 3 M triangles on Suzanne (the Blender peer job's mesh).
#   scripts/budget_runs.sh [MAP...]   (default: the bundled DEM and bricks;
#   RELIEF=path/to/relief to run another build)
# Per budget: the runs (the report's `budget_runs`, the unrefined one
# included), the probes before them (`budget_probes`), the output
# triangles and the refine stage's seconds; then the totals. The counts
# are deterministic; the seconds are not.
set -euo pipefail
cd "$(dirname "$0")/.."
maps=("$@")
if [[ ${#maps[@]} -eq 0 ]]; then
  maps=(crates/relief/tests/data/dem_jacksboro_u16.png examples/bricks.png)
fi
mesh=crates/relief-cli/tests/data/suzanne/suzanne_blender_tri.obj
relief=${RELIEF:-./target/release/relief}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
runs=0 probes=0 seconds=0
for map in "${maps[@]}"; do
  for n in 10000 30000 100000 300000 1000000 1490000 3000000; do
    "$relief" displace "$mesh" --map "$map" --strength 0.05 --budget "$n" \
      -o "$out/o.ply" --report "$out/r.json" -q
    read -r r p t s < <(python3 -c "import json; r=json.load(open('$out/r.json')); print(r['budget_runs'], r['budget_probes'] or 0, r['output_triangles'], r['stages']['refine'])")
    printf '%-28s budget %7d: %2d runs, %d probes, %7d triangles, refine %.3f s\n' "$(basename "$map")" "$n" "$r" "$p" "$t" "$s"
    runs=$((runs + r))
    probes=$((probes + p))
    seconds=$(python3 -c "print($seconds + $s)")
  done
done
printf 'total: %d runs, %d probes, refine %.2f s\n' "$runs" "$probes" "$seconds"
