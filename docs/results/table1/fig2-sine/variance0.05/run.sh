#!/bin/bash
# The run directories under docs/results/table1 are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/table1 docs/results/table1
# Fig. 2's sine curve at the text's "Gaussian noise variance of 0.05" read literally (std
# sqrt(0.05) = 0.2236), under smode's defaults for both nets: vehicle-sine, seeds 0-4, 200k steps,
# two runs at a time (a queue); then smode eval (20 episodes) with and without noise.
: "${EXP:?set EXP to the directory the runs were made in}"
B=$EXP/bin/smode-0b4bc8a
cd $EXP/sine36v
one() { # net seed
  local n=$1 s=$2 name=$1-s$2
  [ -f $name/eval/gaussian-0.2236/eval.csv ] && return
  rm -rf $name
  local t0=$(date +%s)
  $B --quiet train --env vehicle-sine --net $n --seed $s --noise 0.2236 --name $name --out . > train-$name.log 2>&1
  echo "$name train $(( $(date +%s) - t0 )) s, ended $(date -u +%T)" >> times.txt
  $B --quiet eval --run $name --episodes 20 > eval-$name.log 2>&1
  $B --quiet eval --run $name --episodes 20 --noise 0 > eval0-$name.log 2>&1
}
export -f one; export B
printf "%s\n" "smode 0" "smode 1" "smode 2" "smode 3" "smode 4" "mlp 0" "mlp 1" "mlp 2" "mlp 3" "mlp 4" \
  | xargs -P 2 -L 1 bash -c 'one $0 $1'
echo done >> times.txt
