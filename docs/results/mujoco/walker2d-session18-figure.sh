#!/usr/bin/env bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# How these Walker2d files of docs/results/mujoco.md were made: copies of the seed-1 λ = 1e-3
# runs' progress.csv and config (resumed from 140k), of the eval.csv/episodes.csv of
# every checkpoint's `smode eval --noise 0 --episodes 10` (kept by the run's watcher as
# $W/evals/<run>/<step>/), then two `smode plot` figures: the four λ = 1e-3 runs carried-only
# (seed 0 from the committed CSVs), and seed 1's two runs with their stateless curves.
# W: the directory holding runs/ and evals/ (default: the repository root); run from the root.
set -euo pipefail
W="$(cd "${W:-.}" && pwd)"; D="$PWD/docs/results/mujoco"; smode="$PWD/${SMODE:-target/release/smode}"
for p in stored zero; do
  n=walker2d-smode-lam1e-3-$p-s1
  cp $W/runs/$n/progress.csv $D/$n.csv
  cp $W/runs/$n/config.yaml $D/$n.config.yaml
  for e in $W/evals/$n/*/; do
    s=$(basename $e); mkdir -p $D/walker2d-smode-lam1e-3-evals-s1/$p/$s
    cp $e/eval.csv $e/episodes.csv $D/walker2d-smode-lam1e-3-evals-s1/$p/$s/
  done
done
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT; cd $t
for p in stored zero; do
  mkdir -p "$p state, seed 0" "$p state, seed 1" "$p state"
  cp $D/walker2d-smode-lam1e-3-$p-s0-partial.csv "$p state, seed 0/progress.csv"
  cp $D/walker2d-smode-lam1e-3-$p-s1.csv "$p state, seed 1/progress.csv"
  cp $D/walker2d-smode-lam1e-3-$p-s1.csv "$p state/progress.csv"
done
"$smode" plot --carried-only --out $D/walker2d-smode-lam1e-3-2seeds-s1long.png \
  --run "stored state, seed 0" --run "stored state, seed 1" \
  --run "zero state, seed 0" --run "zero state, seed 1"
"$smode" plot --out $D/walker2d-smode-lam1e-3-s1-carried-vs-stateless.png \
  --run "stored state" --run "zero state"
