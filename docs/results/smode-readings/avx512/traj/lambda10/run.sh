#!/bin/bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# Both loop charges at lambda_L = lambda_M = 10 (the ten-seed grid, AVX-512 path), mlp and smode at Gaussian 0.2, seeds 0-9, retrained with an evaluation every 10k steps.
: "${EXP:?set EXP to the directory the runs were made in}"
cd $EXP/traj32l10
R=$EXP/sweep/out-10-ten/ablation-vehicle-dlc-smoothing/runs
B=$EXP/bin/smode-d91e71a
echo "start $(date -u +%T)" > times.txt
for s in 0 1 2 3 4 5 6 7 8 9; do
  for v in mlp smode; do
    $B --quiet --out . train --scenario $R/$v-noise0.2-s$s/config.yaml --set eval.interval=10000 --name $v-s$s > train-$v-s$s.log 2>&1 &
    while [ $(jobs -r | wc -l) -ge 2 ]; do sleep 3; done
  done
done
wait
echo "end $(date -u +%T)" >> times.txt
