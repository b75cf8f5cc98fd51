#!/usr/bin/env bash
# Budget mode against error mode at the same triangle count, by the scorer.
#   scripts/budget_vs_error.sh CASE   (a folder of ../shared/eval/cases)
# For N in 10k, 50k, 200k: the budget run's triangles and error.sym_max, and
# the error mode run at the tolerance the budget run reports as its
# estimated maximum error (which lands on about the same triangle count).
# Curved cases use linear midpoints and --reference base.
set -euo pipefail
cd "$(dirname "$0")/.."
case_dir=../shared/eval/cases/$1
py=${PY:-$PWD/.venv-eval/bin/python}
read -r s w kind < <("$py" -c "import json; d=json.load(open('$case_dir/case.json')); print(d['S'], d['wrap'], d['surface']['kind'])")
ref=(); mid=()
if [[ $kind == sphere || $kind == torus ]]; then ref=(--reference base); mid=(--midpoint linear); fi
out=$(mktemp -d)
run() {
  ./target/release/relief displace "$case_dir/base.obj" --map "$case_dir/map.png" -o "$out/o.obj" \
    --strength "$s" --wrap "$w" -q "${mid[@]}" --report "$out/r.json" "$@"
  "$py" ../shared/eval/evaluate.py "$out/o.obj" "$case_dir" --summary "${ref[@]}" 2>/dev/null > "$out/e.json"
  "$py" -c "import json; d=json.load(open('$out/e.json')); r=json.load(open('$out/r.json')); print(d['triangles'], d['error']['sym_max'], r['estimated_max_error'])"
}
for n in 10000 50000 200000; do
  read -r tb eb est < <(run --budget $n)
  read -r te ee _ < <(run --tolerance "$est")
  verdict=$("$py" -c "print('no worse' if $eb <= $ee * 1.02 else 'WORSE')")
  printf '%-13s budget %6d: %6d triangles (%.1f%% of N) sym_max %.3e | error mode at tolerance %.3e: %6d triangles sym_max %.3e -> %s\n' \
    "$1" "$n" "$tb" "$("$py" -c "print(100*$tb/$n)")" "$eb" "$est" "$te" "$ee" "$verdict"
done
rm -rf "$out"
