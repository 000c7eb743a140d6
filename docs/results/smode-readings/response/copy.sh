#!/usr/bin/env bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# Copy what response.sh measured in RUNS into DEST (this folder's traces/): per run, each traced
# variant's episodes.csv and noise-response files, and the noise-free evaluation's eval.csv.
# Usage: copy.sh RUNS DEST
set -euo pipefail
runs="$1"; dest="$2"
for d in "$runs"/*/; do
  d="${d%/}"; n="$(basename "$d")"
  [ -d "$d/fluctuation" ] || continue
  for v in "$d"/fluctuation/*/; do
    v="${v%/}"; [ -f "$v/noise-response-summary.csv" ] || continue
    mkdir -p "$dest/$n/$(basename "$v")"
    cp "$v/episodes.csv" "$v/noise-response.csv" "$v/noise-response-summary.csv" "$dest/$n/$(basename "$v")/"
  done
  if [ -f "$d/eval/gaussian-0/eval.csv" ]; then mkdir -p "$dest/$n/eval-gaussian-0"; cp "$d/eval/gaussian-0/eval.csv" "$dest/$n/eval-gaussian-0/"; fi
done
