#!/usr/bin/env bash
# Scores Relief's output on the scorer's analytic cases (not run in CI).
#
#   scripts/score_cases.sh [CASES_DIR] [extra relief flags...]
#
# CASES_DIR defaults to ../shared/eval/cases. Needs the scorer's venv:
#   python3 -m venv .venv-eval && .venv-eval/bin/pip install numpy scipy pillow fcpw libigl
# Prints one line per case: triangles, error.sym_max and sym_rms (world
# units) beside the undisplaced base mesh's, topology, and the share of
# triangles with a minimum angle under 10 degrees.
set -euo pipefail
cd "$(dirname "$0")/.."
cases=${1:-../shared/eval/cases}; shift || true
eval_dir=${EVAL:-../shared/eval}
py=${PY:-$PWD/.venv-eval/bin/python}
out=$(mktemp -d)
cargo build --release -q
for dir in "$cases"/*/; do
  c=$(basename "$dir")
  read -r s w < <("$py" -c "import json,sys; d=json.load(open('$dir/case.json')); print(d['S'], d['wrap'])")
  ./target/release/relief displace "$dir/base.obj" --map "$dir/map.png" -o "$out/$c.obj" --strength "$s" --wrap "$w" -q "$@"
  "$py" "$eval_dir/evaluate.py" "$out/$c.obj" "$dir" --summary > "$out/$c.json" 2>/dev/null
  "$py" "$eval_dir/evaluate.py" "$dir/base.obj" "$dir" --summary > "$out/${c}_base.json" 2>/dev/null
  "$py" - "$out/$c.json" "$out/${c}_base.json" "$c" <<'PY'
import json, sys
d, b, name = json.load(open(sys.argv[1])), json.load(open(sys.argv[2])), sys.argv[3]
e, t, q = d['error'], d['topology'], d['quality']
interior = '' if 'sym_max_interior' not in e else ' interior sym_max %.2e' % e['sym_max_interior']
print('%-13s %8d tris  sym_max %.2e sym_rms %.2e (undisplaced %.2e / %.2e)%s  watertight %s cracks %d t-junctions %d/%d  <10deg %.1f%%'
      % (name, d['triangles'], e['sym_max'], e['sym_rms'], b['error']['sym_max'], b['error']['sym_rms'], interior,
         t.get('watertight', '-'), t['crack_edges'], t['t_junctions'], t['t_junctions_base'],
         100 * q['share_min_angle_below_10']))
PY
done
rm -rf "$out"
