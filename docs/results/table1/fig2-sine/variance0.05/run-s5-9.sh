#!/bin/bash
# The run directories under docs/results/table1 are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/table1 docs/results/table1
# Seeds 5-9 of Fig. 2's sine curve at std 0.2236 (the text's "variance 0.05" read literally):
# under both loop charges (λ_L = λ_M = 10, both nets alike) into charges/, then under the
# defaults into defaults/; vehicle-sine, 200k steps; two runs at a time (a queue); then smode
# eval (20 episodes) with and without noise.
: "${EXP:?set EXP to the directory the runs were made in}"
B=$EXP/bin/smode-0b4bc8a
cd $EXP/sine37s
mkdir -p charges defaults
one() { # protocol net seed
  local p=$1 n=$2 s=$3 name=$2-s$3
  cd $EXP/sine37s/$p
  [ -f $name/eval/gaussian-0.2236/eval.csv ] && return
  rm -rf $name
  local extra=""
  [ $p = charges ] && extra="--set infadp.loop_noise_penalty=10 --set infadp.loop_motion_penalty=10"
  local t0=$(date +%s)
  $B --quiet train --env vehicle-sine --net $n --seed $s --noise 0.2236 --name $name --out . $extra > train-$name.log 2>&1
  echo "$p/$name train $(( $(date +%s) - t0 )) s, ended $(date -u +%T)" >> ../times.txt
  $B --quiet eval --run $name --episodes 20 > eval-$name.log 2>&1
  $B --quiet eval --run $name --episodes 20 --noise 0 > eval0-$name.log 2>&1
}
export -f one; export B
for p in charges defaults; do for n in smode mlp; do for s in 5 6 7 8 9; do echo "$p $n $s"; done; done; done \
  | xargs -P 2 -L 1 bash -c 'one $0 $1 $2'
echo done >> times.txt
