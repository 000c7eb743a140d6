#!/usr/bin/env python3
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
"""Summary rows of Walker2d progress.csv files (docs/results/mujoco.md): penalty at
chosen steps, eval TAR median from a step and best, carried/stateless fluctuation medians and how
many evaluations the carried policy is the smoother. Usage: summary.py [--from STEP] [--to STEP] CSV..."""
import csv, statistics, sys

args = sys.argv[1:]
start, stop = 100000, None
while args[:1] in (["--from"], ["--to"]):
    if args[0] == "--from": start = int(args[1])
    else: stop = int(args[1])
    args = args[2:]
for path in args:
    rows = [r for r in csv.DictReader(open(path)) if stop is None or int(r["step"]) <= stop]
    ev = [r for r in rows if r["eval_tar"] and int(r["step"]) > 10000]
    pen = {int(r["step"]): float(r["penalty"]) for r in rows if r["penalty"]}
    tar = [(int(r["step"]), float(r["eval_tar"])) for r in ev]
    late = [t for s, t in tar if s >= start]
    best = max(tar, key=lambda x: x[1])
    fc = [float(r["eval_fluctuation"]) for r in ev]
    fs = [float(r["eval_fluctuation_stateless"]) for r in ev]
    smoother = sum(c < s for c, s in zip(fc, fs))
    last = int(rows[-1]["step"])
    print(f"{path}: last step {last}, wall {float(rows[-1]['wall_s']):.0f} s")
    print("  penalty at 30k/100k/last:", [round(pen.get(k, float('nan')), 4) for k in (30000, 100000, last)])
    print(f"  eval TAR median from {start}: {statistics.median(late):.0f} (n={len(late)}), best {best[1]:.0f} at {best[0]}, last {tar[-1][1]:.0f}")
    print(f"  fluctuation medians carried/stateless: {statistics.median(fc):.2f} / {statistics.median(fs):.2f}; carried smoother at {smoother} of {len(fc)}")
    print("  stateless fluctuation at 20k / last:", ev[0]["eval_fluctuation_stateless"][:6], "/", ev[-1]["eval_fluctuation_stateless"][:6])
