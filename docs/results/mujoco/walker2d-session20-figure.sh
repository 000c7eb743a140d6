#!/usr/bin/env bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# How these Walker2d files of docs/results/mujoco.md were made: copies of seed 0's λ = 1e-3 runs'
# progress.csv and config (rerun from step 0 in one go to 300k; the 180k files stay as
# *-s0-partial.csv), of the eval.csv/episodes.csv of every 20k checkpoint's `smode eval --noise
# 0|0.1 --episodes 10` (kept by walker2d-watch-evals.sh as $W/evals/<run>/<step>[-noise0.1]/),
# then two `smode plot` figures: the four λ = 1e-3 runs to 300k, carried only, and seed 0's two
# runs with their stateless curves.
# SMODE: the binary (default target/release/smode).
# W: the directory holding runs/ and evals/ (default: the repository root); run from the root.
set -euo pipefail
W="$(cd "${W:-.}" && pwd)"; D="$PWD/docs/results/mujoco"; smode="$(realpath "${SMODE:-target/release/smode}")"
for p in stored zero; do
  n=walker2d-smode-lam1e-3-$p-s0
  cp $W/runs/$n/progress.csv $D/$n.csv
  cp $W/runs/$n/config.yaml $D/$n.config.yaml
  for e in $W/evals/$n/*/; do
    s=$(basename $e); mkdir -p $D/walker2d-smode-lam1e-3-evals-s0/$p/$s
    cp $e/eval.csv $e/episodes.csv $D/walker2d-smode-lam1e-3-evals-s0/$p/$s/
  done
done
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT; cd $t
for p in stored zero; do
  for s in 0 1; do
    mkdir -p "$p state, seed $s"
    cp $D/walker2d-smode-lam1e-3-$p-s$s.csv "$p state, seed $s/progress.csv"
  done
  mkdir -p "$p state"; cp $D/walker2d-smode-lam1e-3-$p-s0.csv "$p state/progress.csv"
done
"$smode" plot --carried-only --out $D/walker2d-smode-lam1e-3-2seeds-300k.png \
  --run "stored state, seed 0" --run "stored state, seed 1" \
  --run "zero state, seed 0" --run "zero state, seed 1"
"$smode" plot --out $D/walker2d-smode-lam1e-3-s0-300k-carried-vs-stateless.png \
  --run "stored state" --run "zero state"
