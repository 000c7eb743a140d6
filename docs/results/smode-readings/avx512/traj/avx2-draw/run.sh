#!/bin/bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# The AVX2 draw of the targets' comparison (smoothing grid's mlp and smode at Gaussian 0.2, seeds 0-4) retrained on the AVX2 path with an evaluation every 10k steps; each then evaluated on 20 episodes to check it is the committed run.
: "${EXP:?set EXP to the directory the runs were made in}"
: "${REPO:?set REPO to the repository root}"
cd $EXP/traj32avx2
export LD_LIBRARY_PATH=$REPO/third_party/mujoco/lib
B=$EXP/bis2/smode-head-avx2
C=$REPO/docs/results/smoothing/runs
echo "start $(date -u +%T)" > times.txt
for s in 0 1 2 3 4; do
  for v in mlp smode; do
    ( $B --quiet --out . train --scenario $C/$v-noise0.2-s$s/config.yaml --set eval.interval=10000 --name $v-s$s > train-$v-s$s.log 2>&1; $B --quiet eval --run $v-s$s --episodes 20 >> train-$v-s$s.log 2>&1 ) &
    while [ $(jobs -r | wc -l) -ge 2 ]; do sleep 3; done
  done
done
wait
echo "end $(date -u +%T)" >> times.txt
