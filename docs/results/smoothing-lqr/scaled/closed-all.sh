#!/bin/bash
# The run directories under docs/results/smoothing-lqr are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing-lqr docs/results/smoothing-lqr
# The closed-loop response of every LQR smoothing arm but mlp and smode (measured earlier),
# and of the four scaled/burn-in grids, at 0.2, 0.4 and 0.6.
set -u
: "${EXP:?set EXP to the directory the runs were made in}"
: "${REPO:?set REPO to the repository root}"
cd $EXP/lqr-more
bin=$EXP/lqr-more/smode-f4257dd
closed=$REPO/docs/results/smode-readings/closed/closed.sh
mkdir -p closed
for l in 0.2 0.4 0.6; do
  rm -rf links$l; mkdir -p links$l
  for d in $EXP/lqr-smooth/ablation-lqr-smoothing/runs/*-noise$l-s* out-*/ablation-lqr-smoothing/runs/*-noise$l-s*; do
    n=$(basename $d)
    case "$n" in mlp-noise*|smode-noise*) case "$d" in $EXP/lqr-smooth/*) continue;; esac;; esac
    src=$(readlink -f $d)
    pre=""; case "$d" in out-*) pre="$(echo $d | sed 's#^out-\([^/]*\)/.*#\1#')-";; esac
    ln -s "$src" links$l/$pre$n
    [ -f "$src/eval/uniform-$l/eval.csv" ] || $bin --quiet eval --run "$src" --episodes 20 > /dev/null 2>&1
  done
  echo "closed $l start $(date -u +%T)" >> times.log
  bash $closed $bin links$l closed/closed-$l.csv closed/traces $l uniform 2> closed/closed-$l.err
  echo "closed $l end $(date -u +%T)" >> times.log
done
