#!/usr/bin/env bash
# The run directories under docs/results/smoothing are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing docs/results/smoothing
# The mechanism behind the loop-motion arms' numbers (docs/results/smoothing.md, "Both loop
# charges across the noise levels"): on every run of the grid's RUNS folder, `smode eval` over
# 20 episodes from the last checkpoint at the run's own noise (SmODE also statelessly, which
# adds the filter diagnostics: retention and τ per ODE layer), then the closed-loop noise
# response of smode-readings' closed.sh at each LEVEL of noise KIND (gaussian on vehicle-dlc,
# uniform on LQR), its files copied into DEST.
# Runs the grid has not finished are left out; run it again once they are.
# Usage: measure.sh BIN RUNS DEST KIND LEVEL...
set -euo pipefail
bin="$1"; runs="$2"; dest="$3"; kind="$4"; shift 4
here="$(cd "$(dirname "$0")" && pwd)"
closed="$here/../../smode-readings/closed/closed.sh"
for d in "$runs"/*/; do
  d="${d%/}"; n="$(basename "$d")"
  level="$(sed -E 's/.*-noise([0-9.]+)-s[0-9]+$/\1/' <<< "$n")"
  # A run counts once the grid has finished it (its result.csv), and is measured once.
  [ -f "$d/result.csv" ] || continue
  [ -f "$d/eval/$kind-$level/eval.csv" ] && continue
  if [[ "$n" == smode-* ]]; then
    "$bin" --quiet eval --run "$d" --episodes 20 --stateless > "$d/eval.log" 2>&1
  fi
  "$bin" --quiet eval --run "$d" --episodes 20 >> "$d/eval.log" 2>&1
done
for level in "$@"; do
  bash "$closed" "$bin" "$runs" "$dest/closed-$level.csv" "$dest/traces" "$level" "$kind"
done
