#!/usr/bin/env bash
# The InvertedDoublePendulum-v5 runs of docs/results/mujoco.md, as they were run (binary
# of df44812, one compute thread each, two or three side by side on the 2-core AVX2 EPYC).
# SMODE: the binary (default target/release/smode); runs go to $R (default runs).
set -euo pipefail
smode="${SMODE:-target/release/smode}"; R="${R:-runs}"
t() { "$smode" --quiet --out "$R" train --env inverted-double-pendulum --noise level1 \
        --set eval.interval=10000 "$@"; }
# 1. Seed 0, the MLP and SmODE at Table 11's settings, 150k steps, side by side.
t --net mlp --seed 0 --steps 150000 --name idp-mlp-l1-s0 &
t --net smode --seed 0 --steps 150000 --name idp-smode-l1-s0 &
wait
# 2. Beside them (a third process), the noise-free check: the MLP of the run again.
"$smode" --quiet --out "$R" train --env inverted-double-pendulum --net mlp --seed 0 --steps 50000 \
  --set eval.interval=5000 --name idp-mlp-n0-s0
# 3. As cores freed: SmODE seed 0 at λ1 = λ2 = 1e-3 (Table 11 × 0.1), and SmODE seed 1 at
#    Table 11's λ, 100k steps each.
t --net smode --seed 0 --steps 100000 --set nets.smode.lambda1=1e-3 --set nets.smode.lambda2=1e-3 \
  --name idp-smode-lam1e-3-l1-s0 &
t --net smode --seed 1 --steps 100000 --name idp-smode-l1-s1 &
wait
# 4. Last, while CI ran beside it: SmODE seed 1 at λ1 = λ2 = 1e-3, 60k steps (the grid's MLP seed 1
#    has 60k steps too).
t --net smode --seed 1 --steps 60000 --set nets.smode.lambda1=1e-3 --set nets.smode.lambda2=1e-3 \
  --name idp-smode-lam1e-3-l1-s1
