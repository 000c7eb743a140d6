#!/bin/bash
# The run directories under docs/results/smoothing-lqr are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing-lqr docs/results/smoothing-lqr
# The closed-loop response of the CAPS λ = 50 runs (docs/results/smoothing-lqr/caps50/).
: "${EXP:?set EXP to the directory the runs were made in}"
: "${REPO:?set REPO to the repository root}"
cd $EXP/lqr-more
bin=$EXP/lqr-more/smode-f4257dd
closed=$REPO/docs/results/smode-readings/closed/closed.sh
for l in 0.2 0.4 0.6; do
  rm -rf caps50links$l; mkdir -p caps50links$l
  for d in $EXP/lqr-caps50/out/ablation-lqr-smoothing/runs/*-noise$l-s*; do
    ln -s "$d" caps50links$l/caps50-$(basename $d)
    [ -f "$d/eval/uniform-$l/eval.csv" ] || $bin --quiet eval --run "$d" --episodes 20 > /dev/null 2>&1
  done
  echo "closed caps50 $l start $(date -u +%T)" >> times.log
  bash $closed $bin caps50links$l closed/closed-caps50-$l.csv closed/traces $l uniform 2> closed/closed-caps50-$l.err
  echo "closed caps50 $l end $(date -u +%T)" >> times.log
done
