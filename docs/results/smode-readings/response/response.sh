#!/usr/bin/env bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# The noise response of docs/results/smode-readings.md ("Does the memory filter the noise?"):
# `smode fluctuation --response-lags 20` on every run directory under RUNS (20 episodes, each run's
# own noise; MLP runs also behind a deployment action filter of beta 0.5) and `smode eval --noise 0`
# (the same 20 initial states without noise: the policy's roughness that no noise causes), then one
# summary CSV.
# Usage: response.sh BIN RUNS OUT_CSV
set -euo pipefail
bin="$1"; runs="$2"; out="$3"
for d in "$runs"/*/; do
  d="${d%/}"
  [ -f "$d/eval/gaussian-0.2/eval.csv" ] || continue
  extra=()
  case "$(basename "$d")" in mlp-*) extra=(--action-filter 0.5) ;; esac
  "$bin" --quiet fluctuation --run "$d" --episodes 20 --response-lags 20 "${extra[@]}" > "$d/response.log" 2>&1 \
    || echo "FAILED $d" >&2
  "$bin" --quiet eval --run "$d" --episodes 20 --noise 0 >> "$d/response.log" 2>&1 || echo "FAILED eval $d" >&2
done
python3 "$(dirname "$0")/collect.py" "$runs" "$out"
