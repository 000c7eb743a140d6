#!/usr/bin/env bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# The closed-loop noise response of docs/results/smode-readings.md ("The closed loop"): on every
# run directory under RUNS, `smode fluctuation --response-lags 20 --closed-loop` at the run's own
# noise (LEVEL of KIND, default 0.2 gaussian) and without noise (the linearisation around the
# noise-free path), 20 episodes each, then one summary CSV (collect.py) and a copy of what was
# measured into DEST. A run counts once its evaluation at that noise exists; one whose episodes
# are too short to measure is named on stderr and left out. With ACTION_FILTER β
# the policies are measured behind a deployment action filter of β (`--action-filter`), and the
# results go to folders with smode's "-afilterβ" suffix.
# Usage: closed.sh BIN RUNS OUT_CSV DEST [LEVEL [KIND [ACTION_FILTER]]]
set -euo pipefail
bin="$1"; runs="$2"; out="$3"; dest="$4"; level="${5:-0.2}"; kind="${6:-gaussian}"
afilter="${7:-}"; extra=(); sfx=""
if [ -n "$afilter" ]; then extra=(--action-filter "$afilter"); sfx="-afilter$afilter"; fi
for d in "$runs"/*/; do
  d="${d%/}"
  [ -f "$d/eval/$kind-$level/eval.csv" ] || continue
  failed=""
  for noise in "$level" 0; do
    "$bin" --quiet fluctuation --run "$d" --episodes 20 --noise "$noise" --noise-kind "$kind" --response-lags 20 --closed-loop "${extra[@]}" \
      > "$d/closed-$noise$sfx.log" 2>&1 || { echo "FAILED $d noise $noise: $(cat "$d/closed-$noise$sfx.log")" >&2; failed=1; }
  done
  n="$(basename "$d")"
  # A policy that leaves the track within 26 steps has no response to measure: its logs say so,
  # and collect.py leaves the run out.
  if [ -n "$failed" ]; then
    mkdir -p "$dest/$n"; cp "$d/closed-$level$sfx.log" "$d/closed-0$sfx.log" "$dest/$n/"
    continue
  fi
  for v in "$d/fluctuation/$kind-$level$sfx" "$d/fluctuation/$kind-0$sfx"; do
    mkdir -p "$dest/$n/$(basename "$v")"
    cp "$v"/episodes.csv "$v"/noise-response*.csv "$v"/closed-loop-response*.csv "$dest/$n/$(basename "$v")/"
  done
  cp "$d/closed-$level$sfx.log" "$d/closed-0$sfx.log" "$dest/$n/"
done
python3 "$(dirname "$0")/collect.py" "$runs" "$out" "$level" "$kind" "$sfx"
