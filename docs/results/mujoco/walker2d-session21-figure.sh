#!/usr/bin/env bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# How these Walker2d files of docs/results/mujoco.md were made: copies of the progress.csv and
# config of the λ1 = λ2 = 3e-3 stored-state run (seed 0) and of the default-λ stored-state run on
# seed 1, of the eval.csv/episodes.csv of every 20k checkpoint's `smode eval --noise 0|0.1
# --episodes 10` (kept by walker2d-watch-evals.sh as $W/evals/<run>/<step>[-noise0.1]/), then two
# `smode plot` figures: seed 0 under stored state at λ = 1e-2 (the default), 3e-3 (this
# run) and 1e-3, carried only; and the default λ under stored state on seeds 0 and 1.
# SMODE: the binary (default target/release/smode).
# W: the directory holding runs/ and evals/ (default: the repository root); run from the root.
set -euo pipefail
W="$(cd "${W:-.}" && pwd)"; D="$PWD/docs/results/mujoco"; smode="$(realpath "${SMODE:-target/release/smode}")"
for pair in walker2d-smode-lam3e-3-stored-s0:walker2d-smode-lam3e-3-evals-s0 \
            walker2d-smode-default-stored-s1:walker2d-smode-default-evals-s1; do
  n=${pair%%:*}; ev=${pair##*:}
  cp $W/runs/$n/progress.csv $D/$n.csv
  cp $W/runs/$n/config.yaml $D/$n.config.yaml
  for e in $W/evals/$n/*/; do
    s=$(basename $e); mkdir -p $D/$ev/stored/$s
    cp $e/eval.csv $e/episodes.csv $D/$ev/stored/$s/
  done
done
n=walker2d-smode-lam3e-3-stored-s0
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT; cd $t
mkdir -p "λ 1e-2 (default)" "λ 3e-3" "λ 1e-3"
cp $D/walker2d-smode-default-stored-s0-partial.csv "λ 1e-2 (default)/progress.csv"
cp $D/$n.csv "λ 3e-3/progress.csv"
cp $D/walker2d-smode-lam1e-3-stored-s0.csv "λ 1e-3/progress.csv"
"$smode" plot --carried-only --out $D/walker2d-smode-lambda-stored-s0.png \
  --run "λ 1e-2 (default)" --run "λ 3e-3" --run "λ 1e-3"
mkdir -p "seed 0" "seed 1"
cp $D/walker2d-smode-default-stored-s0-partial.csv "seed 0/progress.csv"
cp $D/walker2d-smode-default-stored-s1.csv "seed 1/progress.csv"
"$smode" plot --out $D/walker2d-smode-default-stored-2seeds.png --run "seed 0" --run "seed 1"
