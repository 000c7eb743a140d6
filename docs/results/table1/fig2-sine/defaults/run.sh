#!/bin/bash
# The run directories under docs/results/table1 are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/table1 docs/results/table1
# Fig. 2's sine curve: vehicle-sine, MLP and SmODE under smode's defaults, Gaussian 0.05,
# seeds 0-4, 200k steps (the built-in scenario), two runs at a time; then smode eval (20 episodes).
: "${EXP:?set EXP to the directory the runs were made in}"
B=$EXP/bin/smode-0b4bc8a
cd $EXP/sine36
one() { # net seed
  local n=$1 s=$2 name=$1-s$2
  [ -f $name/eval/gaussian-0.05/eval.csv ] && return
  rm -rf $name
  local t0=$(date +%s)
  $B --quiet train --env vehicle-sine --net $n --seed $s --noise 0.05 --name $name --out . > train-$name.log 2>&1
  echo "$name train $(( $(date +%s) - t0 )) s, ended $(date -u +%T)" >> times.txt
  $B --quiet eval --run $name --episodes 20 > eval-$name.log 2>&1
}
for s in 0 1 2 3 4; do
  one smode $s &
  one mlp $s
  wait
done
echo done >> times.txt
