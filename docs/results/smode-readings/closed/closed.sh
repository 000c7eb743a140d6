#!/usr/bin/env bash
# The closed-loop noise response of docs/results/smode-readings.md ("The closed loop"): on every
# run directory under RUNS, `smode fluctuation --response-lags 20 --closed-loop` at the run's own
# noise (0.2) and without noise (the linearisation around the noise-free path), 20 episodes each,
# then one summary CSV (collect.py) and a copy of what was measured into DEST.
# Usage: closed.sh BIN RUNS OUT_CSV DEST
set -euo pipefail
bin="$1"; runs="$2"; out="$3"; dest="$4"
for d in "$runs"/*/; do
  d="${d%/}"
  [ -f "$d/eval/gaussian-0.2/eval.csv" ] || continue
  for noise in 0.2 0; do
    "$bin" --quiet fluctuation --run "$d" --episodes 20 --noise "$noise" --response-lags 20 --closed-loop \
      > "$d/closed-$noise.log" 2>&1 || echo "FAILED $d noise $noise" >&2
  done
  n="$(basename "$d")"
  for v in "$d"/fluctuation/gaussian-0.2 "$d"/fluctuation/gaussian-0; do
    mkdir -p "$dest/$n/$(basename "$v")"
    cp "$v"/episodes.csv "$v"/noise-response*.csv "$v"/closed-loop-response*.csv "$dest/$n/$(basename "$v")/"
  done
  cp "$d/closed-0.2.log" "$d/closed-0.log" "$dest/$n/"
done
python3 "$(dirname "$0")/collect.py" "$runs" "$out"
