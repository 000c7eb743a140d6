#!/usr/bin/env bash
# The run directories under docs/results/smoothing-lqr are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing-lqr docs/results/smoothing-lqr
# The deployment-only filters of docs/results/smoothing-lqr.md: on every plain `mlp` run of the
# grid's RUNS folder, `smode eval` over 20 episodes from the last checkpoint at the run's own
# noise (KIND), through a first-order action filter and, separately, an observation filter of
# β = 0.5 (the rows `mlp-deploy-afilter0.5`, `mlp-deploy-ofilter0.5`, as in
# docs/results/smoothing.md), then one CSV of them, OUT (variant,noise,seed,tar,fluctuation).
# Usage: deploy.sh BIN RUNS OUT KIND
set -euo pipefail
bin="$1"; runs="$2"; out="$3"; kind="$4"
echo "variant,noise,seed,tar,fluctuation" > "$out.tmp"
for d in "$runs"/mlp-noise*-s*/; do
  d="${d%/}"; n="$(basename "$d")"
  level="$(sed -E 's/^mlp-noise([0-9.]+)-s[0-9]+$/\1/' <<< "$n")"
  seed="$(sed -E 's/.*-s([0-9]+)$/\1/' <<< "$n")"
  for f in afilter ofilter; do
    flag="--action-filter"; [ "$f" = ofilter ] && flag="--obs-filter"
    "$bin" --quiet eval --run "$d" --noise "$level" --noise-kind "$kind" --episodes 20 "$flag" 0.5 > /dev/null
    csv="$d/eval/$kind-$level-${f}0.5/eval.csv"
    python3 - "$csv" "mlp-deploy-${f}0.5" "$level" "$seed" >> "$out.tmp" <<'PY'
import csv, sys
r = next(csv.DictReader(open(sys.argv[1])))
print(f"{sys.argv[2]},{sys.argv[3]},{sys.argv[4]},{r['tar_mean']},{r['fluctuation_mean']}")
PY
  done
done
mv "$out.tmp" "$out"
echo "$(($(wc -l < "$out") - 1)) rows -> $out"
