#!/bin/bash
# Traces for Fig. 2's sine curve: for each seed, the MLP and SmODE runs under <dir> traced together
# at Gaussian <level> (default 0.05) over 20 episodes with the noise-free MPC (smode fluctuation
# --mpc), the figure of seed 0 written to <figure>; then the table (table.py).
# Usage: bash traces.sh <smode binary> <dir holding mlp-s<seed>, smode-s<seed>> <seeds> <figure> [level]
set -euo pipefail
B=$1; D=$2; SEEDS=$3; FIG=$4; LEVEL=${5:-0.05}
for s in $(seq 0 $((SEEDS - 1))); do
  fig="$D/fig-s$s.png"; [ "$s" = 0 ] && fig="$FIG"
  "$B" fluctuation --run "$D/mlp-s$s" --run "$D/smode-s$s" --noise "$LEVEL" --episodes 20 --mpc --quiet --figure "$fig"
done
python3 "$(dirname "$0")/table.py" "$D" "$SEEDS" "$LEVEL"
