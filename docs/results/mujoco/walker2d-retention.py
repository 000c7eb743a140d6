#!/usr/bin/env python3
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
"""Filter diagnostics of a run's checkpoints along training (docs/results/mujoco.md):
one `smode eval --noise 0 --episodes 10` per 10k-step checkpoint, each eval.csv kept as
DIR/<step>/eval.csv. Prints step, carried and stateless TAR and fluctuation, and every ODE
layer's retention r per environment step with its time constant τ in steps.
Usage: walker2d-retention.py DIR..."""
import csv, os, sys

for d in sys.argv[1:]:
    print(d)
    steps = sorted(int(s) for s in os.listdir(d) if s.isdigit())
    print("  step    TAR c/s      fluct c/s     r (τ) per layer")
    for s in steps:
        r = next(csv.DictReader(open(os.path.join(d, str(s), "eval.csv"))))
        layers = sorted(k[len("retention_l"):] for k in r if k.startswith("retention_l"))
        ret = "  ".join(f"{float(r['retention_l' + l]):.3f} ({float(r['tau_steps_l' + l]):.2f})" for l in layers)
        print(f"  {s:>6}  {float(r['tar_mean']):5.0f} / {float(r['tar_stateless_mean']):5.0f}  "
              f"{float(r['fluctuation_mean']):.3f} / {float(r['fluctuation_stateless_mean']):.3f}  {ret}")
