#!/bin/bash
set -e
: "${EXP:?set EXP to the directory the runs were made in}"
: "${REPO:?set REPO to the repository root}"
B=$EXP/bin/smode-0b4bc8a
cd $EXP/sine36c
while ! grep -q done times.txt 2>/dev/null; do sleep 15; done
date -u +%T > post-times.txt
for n in mlp smode; do for s in 0 1 2 3 4; do $B --quiet eval --run $n-s$s --episodes 20 --noise 0 > eval0-$n-s$s.log 2>&1; done; done
date -u +%T >> post-times.txt
bash $REPO/docs/results/table1/fig2-sine/traces.sh $B $EXP/sine36c 5 $EXP/sine36c/fig2-sine-s0.png > traces.log 2>&1
date -u +%T >> post-times.txt
