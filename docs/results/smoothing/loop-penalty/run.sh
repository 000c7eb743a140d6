#!/usr/bin/env bash
# The run directories under docs/results/smoothing are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing docs/results/smoothing
# The MLP with INFADP's loop_noise_penalty (lambda_L = 1) at the smoothing grid's other noisy
# levels (0.05 and 0.1; noise 0 is refused: the penalty has no noise to respond to), five seeds,
# each from the grid's own `mlp` config at that level, then `smode eval` over 20 episodes from
# the last checkpoint as the grid evaluates (docs/results/smoothing.md).
# Usage: run.sh BIN OUT_DIR [JOBS]   (finished runs are skipped)
set -euo pipefail
bin="$1"; out="$2"; jobs="${3:-2}"
mkdir -p "$out"
one() {
  local bin="$1" out="$2" level="$3" seed="$4"
  local name="mlp-loop1-noise$level-s$seed" dir="$out/mlp-loop1-noise$level-s$seed"
  if [ -f "$dir/eval/gaussian-$level/eval.csv" ]; then return 0; fi
  rm -rf "$dir"
  local t0=$(date +%s)
  "$bin" --quiet --out "$out" --seed "$seed" train --env vehicle-dlc --net mlp --noise "$level" --name "$name" \
    --scenario "docs/results/smoothing/runs/mlp-noise$level-s0/config.yaml" --set infadp.loop_noise_penalty=1 \
    > "$out/$name.log" 2>&1 || { echo "FAILED $name" >&2; return 0; }
  echo "$name train_s $(( $(date +%s) - t0 ))" >> "$out/times.txt"
  "$bin" --quiet eval --run "$dir" --episodes 20 >> "$out/$name.log" 2>&1 || true
}
export -f one
for level in 0.05 0.1; do for seed in 0 1 2 3 4; do echo "$level $seed"; done; done |
  xargs -P "$jobs" -L 1 bash -c 'one "$0" "$1" "$2" "$3"' "$bin" "$out"
