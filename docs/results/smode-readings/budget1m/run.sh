#!/bin/bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# The smoothing grid's default `smode` and plain `mlp` arms at Gaussian 0.2 on
# vehicle-dlc, retrained for 1M steps instead of the scenario's 200k (same configs, same seeds),
# evaluated every 20k steps, then `smode eval` (20 episodes, carried state) from the last
# checkpoint. Two runs at a time; a run with a `done` marker is skipped, an unfinished one redone.
: "${EXP:?set EXP to the directory the runs were made in}"
: "${REPO:?set REPO to the repository root}"
cd $EXP/budget34
B=$EXP/bin/smode
C=$REPO/docs/results/smode-readings/avx512/runs
echo "start $(date -u +%T)" >> times.txt
for s in ${SEEDS:-0 1 2 3 4}; do
  for v in smode mlp; do
    d=$v-s$s
    [ -f $d/done ] && continue
    rm -rf $d
    ( t0=$(date +%s)
      $B --quiet --out . train --scenario $C/$v-noise0.2-s$s/config.yaml --steps 1000000 \
         --set eval.interval=20000 --name $d > train-$d.log 2>&1 &&
      $B --quiet eval --run $d --episodes 20 > eval-$d.log 2>&1 &&
      echo "$d $(( $(date +%s) - t0 )) s, ended $(date -u +%T)" >> times.txt && touch $d/done ) &
    sleep 2
    while [ $(jobs -r | wc -l) -ge 2 ]; do sleep 5; done
  done
done
wait
echo "end $(date -u +%T)" >> times.txt
