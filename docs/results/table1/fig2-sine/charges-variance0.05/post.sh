#!/bin/bash
set -e
: "${EXP:?set EXP to the directory the runs were made in}"
: "${REPO:?set REPO to the repository root}"
B=$EXP/bin/smode-0b4bc8a
cd $EXP/sine37cv
while ! grep -q done times.txt 2>/dev/null; do sleep 15; done
date -u +%T > post-times.txt
bash $REPO/docs/results/table1/fig2-sine/traces.sh $B $EXP/sine37cv 5 $EXP/sine37cv/fig2-sine-s0.png 0.2236 > traces.log 2>&1
date -u +%T >> post-times.txt
