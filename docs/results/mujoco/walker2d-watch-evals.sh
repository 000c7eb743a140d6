#!/usr/bin/env bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# The watcher of docs/results/mujoco.md, run from the directory holding runs/ and the
# binary smode-bin beside the training processes: after every new checkpoint at a multiple of 20k
# steps of RUN (its progress row N, then a newer last.safetensors), `smode eval` it at noise 0 and
# 0.1, 10 episodes, and keep copies of eval/ as evals/RUN/N and evals/RUN/N-noise0.1.
# Usage: walker2d-watch-evals.sh RUN
set -u
r=runs/$1; mkdir -p evals/$1
while true; do
  n=$(tail -1 $r/progress.csv | cut -d, -f1)
  if [ $((n % 20000)) = 0 ] && [ ! -d evals/$1/$n ] && [ $r/checkpoints/last.safetensors -nt $r/progress.csv ]; then
    sleep 2
    ./smode-bin --quiet eval --run $r --noise 0 --episodes 10 > evals/$1/$n.txt 2>&1 && cp -r $r/eval/gaussian-0 evals/$1/$n
    ./smode-bin --quiet eval --run $r --noise 0.1 --episodes 10 > evals/$1/$n-noise0.1.txt 2>&1 && cp -r $r/eval/gaussian-0.1 evals/$1/$n-noise0.1
  fi
  sleep 20
done
