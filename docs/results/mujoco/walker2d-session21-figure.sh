#!/usr/bin/env bash
# How the session-21 files of docs/results/mujoco.md were made: copies of the λ1 = λ2 = 3e-3
# stored-state run's progress.csv and config (seed 0), of the eval.csv/episodes.csv of every 20k
# checkpoint's `smode eval --noise 0|0.1 --episodes 10` (kept by walker2d-watch-evals.sh as
# $W/evals/<run>/<step>[-noise0.1]/), then one `smode plot` figure: seed 0 under stored state at
# λ = 1e-2 (the default, session 16), 3e-3 (this run) and 1e-3 (session 20), carried only.
# SMODE: the binary (default target/release/smode).
# W: the directory holding runs/ and evals/ (default: the repository root); run from the root.
set -euo pipefail
W="$(cd "${W:-.}" && pwd)"; D="$PWD/docs/results/mujoco"; smode="$(realpath "${SMODE:-target/release/smode}")"
n=walker2d-smode-lam3e-3-stored-s0
cp $W/runs/$n/progress.csv $D/$n.csv
cp $W/runs/$n/config.yaml $D/$n.config.yaml
for e in $W/evals/$n/*/; do
  s=$(basename $e); mkdir -p $D/walker2d-smode-lam3e-3-evals-s0/stored/$s
  cp $e/eval.csv $e/episodes.csv $D/walker2d-smode-lam3e-3-evals-s0/stored/$s/
done
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT; cd $t
mkdir -p "λ 1e-2 (default)" "λ 3e-3" "λ 1e-3"
cp $D/walker2d-smode-default-stored-s0-partial.csv "λ 1e-2 (default)/progress.csv"
cp $D/$n.csv "λ 3e-3/progress.csv"
cp $D/walker2d-smode-lam1e-3-stored-s0.csv "λ 1e-3/progress.csv"
"$smode" plot --carried-only --out $D/walker2d-smode-lambda-stored-s0.png \
  --run "λ 1e-2 (default)" --run "λ 3e-3" --run "λ 1e-3"
