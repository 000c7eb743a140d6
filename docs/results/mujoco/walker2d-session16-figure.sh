#!/usr/bin/env bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# How walker2d-smode-lambda.png was drawn (docs/results/mujoco.md): copies of the
# four runs' progress.csv under readable names, then one `smode plot` overlay. W: the directory holding runs/ (default: the repository root); run from the root.
set -euo pipefail
W="$(cd "${W:-.}" && pwd)"; D="$PWD/docs/results/mujoco"; smode="$PWD/${SMODE:-target/release/smode}"
for p in stored zero; do
  r=$W/runs/walker2d-smode-lam1e-3-$p-s0
  cp $r/progress.csv $D/walker2d-smode-lam1e-3-$p-s0-partial.csv
  cp $r/config.yaml $D/walker2d-smode-lam1e-3-$p-s0.config.yaml
done
t=$(mktemp -d); cd $t
for p in stored zero; do
  mkdir -p "λ 1e-3, $p state, seed 0" "λ 1e-2 (default), $p state, seed 0"
  cp $W/runs/walker2d-smode-lam1e-3-$p-s0/progress.csv "λ 1e-3, $p state, seed 0/"
  cp $D/walker2d-smode-default-$p-s0-partial.csv "λ 1e-2 (default), $p state, seed 0/progress.csv"
done
"$smode" plot --out $D/walker2d-smode-lambda.png \
  --run "λ 1e-3, stored state, seed 0" --run "λ 1e-3, zero state, seed 0" \
  --run "λ 1e-2 (default), stored state, seed 0" --run "λ 1e-2 (default), zero state, seed 0"
