#!/usr/bin/env bash
# The run directories under docs/results/ablation-lqr-closed are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/ablation-lqr-closed docs/results/ablation-lqr-closed
# The closed-loop noise response on LQR (docs/results/ablation-lqr.md, "The closed loop on LQR"):
# the Fig. 3 grid's smode and baseline cells at uniform noise 0.3, five seeds (the same runs as the
# ablation-lqr-s8 grid, retrained), each evaluated over 20 episodes with the filter diagnostics, then
# smode-readings' closed.sh at uniform 0.3 and at noise 0.
# Usage: run.sh BIN OUT DEST   (OUT: a scratch directory for the runs; DEST: this folder)
set -euo pipefail
bin="$1"; out="$2"; dest="$3"
here="$(cd "$(dirname "$0")" && pwd)"
"$bin" --quiet --out "$out" ablate --env lqr --levels 0.3 --variants smode,baseline --seeds 5 --jobs 2
runs="$out/ablation-lqr-regularisers/runs"
for d in "$runs"/*/; do
  "$bin" --quiet eval --run "${d%/}" --episodes 20 > "${d%/}/eval.log" 2>&1
done
bash "$here/../smode-readings/closed/closed.sh" "$bin" "$runs" "$dest/closed-lqr.csv" "$dest/traces" 0.3 uniform
