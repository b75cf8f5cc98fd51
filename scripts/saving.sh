#!/usr/bin/env bash
# Triangles saved against uniform subdivision at equal error, by the scorer.
#
#   scripts/saving.sh CASE TOLERANCE [extra relief flags...]
#
# CASE is a folder of ../shared/eval/cases (or a path); sphere and torus cases
# are scored with --reference base against curve_base.json (adaptivity),
# unless REFERENCE=analytic. Prints triangles, sym_max, p99 of both
# directions, quality, and compare.py's saving on error.sym_max.
set -euo pipefail
cd "$(dirname "$0")/.."
case_dir=$1; tol=$2; shift 2
[ -d "$case_dir" ] || case_dir=../shared/eval/cases/$case_dir
eval_dir=$(cd "$case_dir/.." && cd .. && pwd)
py=${PY:-$PWD/.venv-eval/bin/python}
name=$(basename "$case_dir")
read -r s w kind < <("$py" -c "import json; d=json.load(open('$case_dir/case.json')); print(d['S'], d['wrap'], d['surface']['kind'])")
ref=()
curve=$case_dir/curve.json
if [[ $kind == sphere || $kind == torus ]] && [[ ${REFERENCE:-base} == base ]]; then
  ref=(--reference base); curve=$case_dir/curve_base.json
fi
out=$(mktemp -d)
./target/release/relief displace "$case_dir/base.obj" --map "$case_dir/map.png" -o "$out/o.obj" \
  --strength "$s" --wrap "$w" --tolerance "$tol" -q "$@"
"$py" "$eval_dir/evaluate.py" "$out/o.obj" "$case_dir" --summary "${ref[@]}" > "$out/e.json" 2>/dev/null
saving=$("$py" "$eval_dir/compare.py" "$curve" "$out/e.json" --metric error.sym_max 2>&1 | grep ' saving ' | tail -1)
"$py" - "$out/e.json" "$name" "$tol" "$saving" <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); e = d['error']; q = d['quality']; t = d['topology']
p99 = max(e['ref_to_mesh']['p99'], e['mesh_to_ref']['p99'])
print('%-13s tol %-7s tris %8d  sym_max %.3e (%.2fx tol)  p99 %.3e  <10deg %.2f%%  tj %d cracks %d | %s'
      % (sys.argv[2], sys.argv[3], d['triangles'], e['sym_max'], e['sym_max'] / float(sys.argv[3]), p99,
         100 * q['share_min_angle_below_10'], t['t_junctions'] + t['t_junctions_base'], t['crack_edges'],
         ' '.join(sys.argv[4].split()[2:])))
PY
rm -rf "$out"
