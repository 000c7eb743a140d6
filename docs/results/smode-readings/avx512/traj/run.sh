#!/bin/bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# Seeds 6, 9 (oscillating) and 7 (smooth) of the default SmODE at Gaussian 0.2 retrained with an evaluation every 10k steps (training is unchanged by the evaluation interval: the final result must equal the grid's).
: "${EXP:?set EXP to the directory the runs were made in}"
cd $EXP/traj32
B=$EXP/bin/smode-d91e71a
echo "start $(date -u +%T)" > times.txt
for s in 6 9 7; do
  $B --quiet --out . train --scenario $EXP/veh-ofilter/out/ablation-vehicle-dlc-smoothing/runs/smode-noise0.2-s$s/config.yaml --set eval.interval=10000 --name smode-s$s > train-s$s.log 2>&1 &
  while [ $(jobs -r | wc -l) -ge 2 ]; do sleep 5; done
done
wait
echo "end $(date -u +%T)" >> times.txt
