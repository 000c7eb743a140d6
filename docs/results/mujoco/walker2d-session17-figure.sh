#!/usr/bin/env bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# How walker2d-smode-lam1e-3-2seeds.png was drawn (docs/results/mujoco.md): copies of
# the seed-1 runs' progress.csv and config under docs/results/mujoco/, then one `smode plot`
# overlay of the four λ = 1e-3 runs (seed 0 from the committed CSVs, seed 1 from
# the resumed run), carried-state columns only. W: the directory holding runs/ (default: the
# repository root); run from the root.
set -euo pipefail
W="$(cd "${W:-.}" && pwd)"; D="$PWD/docs/results/mujoco"; smode="$PWD/${SMODE:-target/release/smode}"
for p in stored zero; do
  r=$W/runs/walker2d-smode-lam1e-3-$p-s1
  cp $r/progress.csv $D/walker2d-smode-lam1e-3-$p-s1-partial.csv
  cp $r/config.yaml $D/walker2d-smode-lam1e-3-$p-s1.config.yaml
done
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT; cd $t
for p in stored zero; do
  for s in 0 1; do
    mkdir -p "$p state, seed $s"
    cp $D/walker2d-smode-lam1e-3-$p-s$s-partial.csv "$p state, seed $s/progress.csv"
  done
done
"$smode" plot --carried-only --out $D/walker2d-smode-lam1e-3-2seeds.png \
  --run "stored state, seed 0" --run "stored state, seed 1" \
  --run "zero state, seed 0" --run "zero state, seed 1"
