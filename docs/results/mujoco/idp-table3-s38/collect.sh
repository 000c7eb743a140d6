#!/usr/bin/env bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# How docs/results/mujoco.md's InvertedDoublePendulum files (this folder) were made, from the runs of
# run.sh (this folder): each run's progress.csv and config, `smode eval` of its last checkpoint
# (20 episodes) at its own noise level and without noise (SmODE's eval also gives the stateless
# numbers and each ODE layer's retention), the MLP through an action filter β = 0.5, and one
# `smode plot` of the runs under noise (the noise-free check's 9,360 would flatten them).
# SMODE: the binary (default target/release/smode); R: the folder holding the runs (default runs).
# Run from the repository root: bash docs/results/mujoco/idp-table3-s38/collect.sh
set -euo pipefail
smode="$(realpath "${SMODE:-target/release/smode}")"; R="$(realpath "${R:-runs}")"
D="$PWD/docs/results/mujoco/idp-table3-s38"
runs=()
for r in "$R"/idp-*; do
  n=$(basename "$r"); case "$n" in *-l1-*) runs+=(--run "$r") ;; esac
  cp "$r/progress.csv" "$D/$n.csv"; cp "$r/config.yaml" "$D/$n.config.yaml"
  for noise in own 0; do
    a=(); [ "$noise" = own ] || a=(--noise "$noise")
    "$smode" --quiet eval --run "$r" --episodes 20 "${a[@]}"
  done
  case "$n" in idp-mlp-*) "$smode" --quiet eval --run "$r" --episodes 20 --action-filter 0.5 ;; esac
  for e in "$r"/eval/*/; do
    mkdir -p "$D/evals/$n/$(basename "$e")"; cp "$e/eval.csv" "$D/evals/$n/$(basename "$e")/"
  done
done
"$smode" plot --out "$D/idp-curves.png" "${runs[@]}"
