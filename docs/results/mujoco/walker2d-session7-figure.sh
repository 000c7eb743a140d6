#!/usr/bin/env bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# How walker2d-session7-early.png was drawn (docs/results/mujoco.md): every curve cut at
# the shortest stateless run's last evaluation, then one `smode plot` overlay of the carried
# (protocol) columns. Run from the repository root after the runs below exist under runs/.
set -euo pipefail
smode=${SMODE:-target/release/smode}
d=docs/results/mujoco
max=$(tail -1 "$d/walker2d-smode-stateless-s0-partial.csv" | cut -d, -f1)
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cut_at() { mkdir -p "$tmp/$1"; awk -F, -v m="$max" 'NR==1 || $1<=m' "$2" > "$tmp/$1/progress.csv"; }
cut_at "default (paper 3.1), seed 0" "$d/walker2d-dsac-smode-espu1-s0.csv"
cut_at "default (paper 3.1), seed 1" "$d/walker2d-dsac-smode-espu1-s1.csv"
cut_at "stateless training, seed 0" "$d/walker2d-smode-stateless-s0-partial.csv"
cut_at "stateless training, seed 1" "$d/walker2d-smode-stateless-s1-partial.csv"
cut_at "sequential schedule, seed 0" "$d/walker2d-smode-seq-s0-partial.csv"
out="$PWD/$d/walker2d-session7-early.png"
cd "$tmp"
"$smode" plot --carried-only --out "$out" \
  --run "default (paper 3.1), seed 0" --run "default (paper 3.1), seed 1" \
  --run "stateless training, seed 0" --run "stateless training, seed 1" \
  --run "sequential schedule, seed 0"
