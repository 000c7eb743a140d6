#!/bin/bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# Traces of the 1M both-charges runs without noise (with the MPC on the true state from the same
# initial states) and under their training noise, 20 episodes each; then their actions are
# copied into own-motion/ for own_motion.py (the full traces are 4-5 MB a run).
# Usage: bash own-motion.sh <smode binary> <dir holding mlp-s<seed> and smode-s<seed>> <seeds>
set -euo pipefail
B=$1; RUNS=$2; SEEDS=$3
HERE=$(cd "$(dirname "$0")" && pwd)
for s in $(seq 0 $((SEEDS - 1))); do
  for n in mlp smode; do
    "$B" fluctuation --run "$RUNS/$n-s$s" --noise 0 --episodes 20 --mpc --quiet
    "$B" fluctuation --run "$RUNS/$n-s$s" --noise 0.2 --episodes 20 --quiet
  done
done
python3 - "$RUNS" "$HERE/own-motion" "$SEEDS" <<'PY'
import csv, os, shutil, sys
runs, out, seeds = sys.argv[1], sys.argv[2], int(sys.argv[3])
def copy(src, dst):
    os.makedirs(dst, exist_ok=True)
    with open(f"{src}/trace.csv") as f, open(f"{dst}/actions.csv", "w") as g:
        g.write("episode,t,action_0,action_1\n")
        for r in csv.DictReader(f):
            g.write(f"{r['episode']},{r['t']},{float(r['action_0']):.7g},{float(r['action_1']):.7g}\n")
    shutil.copy(f"{src}/episodes.csv", dst)
for s in range(seeds):
    for n in ["mlp", "smode"]:
        for level in ["gaussian-0", "gaussian-0.2"]:
            copy(f"{runs}/{n}-s{s}/fluctuation/{level}", f"{out}/{n}-s{s}/{level}")
    copy(f"{runs}/smode-s{s}/fluctuation/mpc", f"{out}/mpc-s{s}")
PY
