#!/usr/bin/env python3
"""The Hopper-v5 learning benchmark: smode's SAC against tools/reference/sac_gym.py at the same
settings, per 10k environment steps: each side's median and interquartile range over its seeds,
and the first evaluation at or above 2,500 per seed. Reads the folder's smode-s<k>.csv
(progress.csv of `smode train`) and ref-s<k>.csv (the reference's step,tar,wall_s rows); prints
a Markdown table. Seeds that have not reached a step are left out of that step's statistics,
and the n column says how many there are.

  python3 tools/hopper_bench.py docs/results/mujoco/hopper-bench
"""
import csv
import glob
import os
import re
import statistics
import sys

folder = sys.argv[1] if len(sys.argv) > 1 else "docs/results/mujoco/hopper-bench"


def curves(prefix, col):
    out = {}
    for path in sorted(glob.glob(os.path.join(folder, prefix + "-s*.csv"))):
        seed = int(re.search(r"-s(\d+)\.csv$", path).group(1))
        rows = {}
        for r in csv.DictReader(open(path)):
            step = int(r["step"])
            if step % 10000 == 0:
                rows[step] = float(r[col])
        out[seed] = rows
    return out


def quartiles(xs):
    xs = sorted(xs)
    if len(xs) == 1:
        return xs[0], xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], statistics.median(xs), q[2]


smode, ref = curves("smode", "eval_tar"), curves("ref", "tar")
steps = sorted({s for c in list(smode.values()) + list(ref.values()) for s in c})
print("| step | smode n | smode median [IQR] | reference n | reference median [IQR] |")
print("|---|---|---|---|---|")
for s in steps:
    cells = []
    for side in (smode, ref):
        xs = [c[s] for c in side.values() if s in c]
        if xs:
            lo, med, hi = quartiles(xs)
            cells += [str(len(xs)), f"{med:,.0f} [{lo:,.0f}, {hi:,.0f}]"]
        else:
            cells += ["0", ""]
    print(f"| {s // 1000}k | " + " | ".join(cells) + " |")
print()
for name, side in (("smode", smode), ("reference", ref)):
    firsts = []
    for seed, c in sorted(side.items()):
        hit = next((s for s in sorted(c) if c[s] >= 2500), None)
        last = max(c) if c else 0
        firsts.append(f"seed {seed}: " + (f"{hit // 1000}k" if hit else f"not by {last // 1000}k"))
    print(f"- {name}, first evaluation >= 2,500: " + "; ".join(firsts))
