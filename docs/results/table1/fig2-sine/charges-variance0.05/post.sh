#!/bin/bash
set -e
B=/work/exp/bin/smode-0b4bc8a
cd /work/exp/sine37cv
while ! grep -q done times.txt 2>/dev/null; do sleep 15; done
date -u +%T > post-times.txt
bash /work/main/docs/results/table1/fig2-sine/traces.sh $B /work/exp/sine37cv 5 /work/exp/sine37cv/fig2-sine-s0.png 0.2236 > traces.log 2>&1
date -u +%T >> post-times.txt
