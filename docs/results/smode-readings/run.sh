#!/usr/bin/env bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# The SmODE-readings comparison of docs/results/smode-readings.md: INFADP on vehicle-dlc at
# Gaussian observation noise 0.2, 200k steps (the scenario's budget), each run evaluated over 20
# episodes from its last checkpoint, with the state carried and zeroed (--stateless).
# Usage: run.sh BIN OUT_DIR PLAN_FILE [JOBS]
# PLAN_FILE: one run a line, "<name> <seed> <net> [--set k=v ...]". Finished runs (eval done) are
# skipped, so the script resumes after an interruption (an unfinished run starts over).
set -euo pipefail
bin="$1"; out="$2"; plan="$3"; jobs="${4:-2}"
mkdir -p "$out"
one() {
  local bin="$1" out="$2" name="$3" seed="$4" net="$5"; shift 5
  local dir="$out/$name"
  if [ -f "$dir/eval/gaussian-0.2/eval.csv" ]; then return 0; fi
  rm -rf "$dir"
  local t0=$(date +%s)
  "$bin" --quiet --out "$out" --seed "$seed" train --env vehicle-dlc --net "$net" --noise 0.2 --name "$name" "$@" \
    > "$out/$name.log" 2>&1 || { echo "FAILED $name" >&2; return 0; }
  local t1=$(date +%s)
  echo "$name train_s $((t1 - t0))" >> "$out/times.txt"
  if [ "$net" = smode ] || [ "$net" = ltc ]; then
    "$bin" --quiet eval --run "$dir" --episodes 20 --stateless >> "$out/$name.log" 2>&1 || true
  fi
  "$bin" --quiet eval --run "$dir" --episodes 20 >> "$out/$name.log" 2>&1 || true
}
export -f one
grep -v '^#' "$plan" | grep -v '^$' | xargs -P "$jobs" -L 1 bash -c 'one "$0" "$@"' "$bin" "$out"
