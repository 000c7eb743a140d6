#!/bin/bash
set -e
: "${EXP:?set EXP to the directory the runs were made in}"
B=$EXP/bin/smode-0b4bc8a
cd $EXP/sine37s
while ! grep -q done times.txt 2>/dev/null; do sleep 15; done
date -u +%T > post-times.txt
# traces.sh loops over seeds 0..N-1: trace seeds 5-9 directly, as it does.
for p in charges defaults; do
  for s in 5 6 7 8 9; do
    $B fluctuation --run $p/mlp-s$s --run $p/smode-s$s --noise 0.2236 --episodes 20 --mpc --quiet --figure $p/fig-s$s.png
  done
done
date -u +%T >> post-times.txt
