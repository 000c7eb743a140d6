#!/bin/bash
# The run directories under docs/results/smoothing-lqr are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing-lqr docs/results/smoothing-lqr
# The observation filter in training measured again with the meter that perturbs the raw
# observation before the task's filter (the fix), at 0.2, 0.4 and 0.6.
: "${EXP:?set EXP to the directory the runs were made in}"
: "${REPO:?set REPO to the repository root}"
cd $EXP/lqr-more
bin=$EXP/lqr-more/smode-meterfix
closed=$REPO/docs/results/smode-readings/closed/closed.sh
for l in 0.2 0.4 0.6; do
  rm -rf oflinks$l; mkdir -p oflinks$l
  for d in $EXP/lqr-smooth/ablation-lqr-smoothing/runs/mlp-ofilter0.5-noise$l-s*; do
    ln -s "$d" oflinks$l/$(basename $d)
  done
  echo "closed ofilter $l start $(date -u +%T)" >> times.log
  bash $closed $bin oflinks$l closed/closed-ofilter-$l.csv closed/traces-ofilter $l uniform 2> closed/closed-ofilter-$l.err
  echo "closed ofilter $l end $(date -u +%T)" >> times.log
done
