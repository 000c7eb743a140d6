#!/usr/bin/env python3
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
"""Across the closed-loop plans: each run's open-loop sustained gain (noise-response-summary.csv
at noise 0.2) beside how well its closed loop damps (closed_lag20_over_peak_noise0 of the plan's
closed-plan*.csv: the energy left at lag 20 over the peak, without noise), and Spearman's rank
correlation of the two within each group: every SmODE run, the SmODE runs at Table 8's λs (not
the λ = 0 twin), and the MLPs trained in the loop (plain, with CAPS, behind the in-task filter; not
the plain MLP measured behind a deployment filter). A run measured in two plans counts once.
Standard library only.
Usage: gain_vs_damping.py OUT_CSV   (run from this folder)"""
import csv
import os
import sys

PLANS = ["10", "11", "12", "13", "14", "15", "16", "17", "18", "19", "20", "21", "22", "23"]


def ranks(xs):
    order = sorted(range(len(xs)), key=lambda i: xs[i])
    r = [0.0] * len(xs)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and xs[order[j + 1]] == xs[order[i]]:
            j += 1
        for k in range(i, j + 1):
            r[order[k]] = (i + j) / 2.0
        i = j + 1
    return r


def spearman(a, b):
    ra, rb = ranks(a), ranks(b)
    n = len(a)
    ma, mb = sum(ra) / n, sum(rb) / n
    cov = sum((x - ma) * (y - mb) for x, y in zip(ra, rb))
    va = sum((x - ma) ** 2 for x in ra) ** 0.5
    vb = sum((y - mb) ** 2 for y in rb) ** 0.5
    return cov / (va * vb)


rows, seen = [], set()
for plan in PLANS:
    for f in sorted(os.listdir(".")):
        if not (f.startswith(f"closed-plan{plan}") and f.endswith(".csv") and "by-setting" not in f):
            continue
        for r in csv.DictReader(open(f)):
            name = f"{r['setting']}-s{r['seed']}"
            if name in seen:
                continue
            seen.add(name)
            folder = os.path.join(f"traces-plan{plan}", name)
            sub = next(x for x in sorted(os.listdir(folder)) if x == "gaussian-0.2" or x.startswith("gaussian-0.2-"))
            s = next(csv.DictReader(open(os.path.join(folder, sub, "noise-response-summary.csv"))))
            damp = float(r["closed_lag20_over_peak_noise0"])
            if damp != damp:  # a shut network has no response
                continue
            rows.append({
                "plan": plan,
                "run": name,
                "setting": r["setting"],
                "sustained_gain": float(s["sustained_gain"]),
                "closed_lag20_over_peak_noise0": damp,
                "fluctuation": float(r["fluctuation"]),
            })
with open(sys.argv[1], "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
GROUPS = {
    "SmODE, every setting": lambda r: r["setting"].startswith("smode"),
    "SmODE at Table 8's lambdas": lambda r: r["setting"].startswith("smode") and "lam0" not in r["setting"],
    "MLP trained in the loop": lambda r: r["setting"].startswith("mlp") and "deploy" not in r["setting"],
}
for label, keep in GROUPS.items():
    rs = [r for r in rows if keep(r)]
    g = [r["sustained_gain"] for r in rs]
    d = [r["closed_lag20_over_peak_noise0"] for r in rs]
    fl = [r["fluctuation"] for r in rs]
    print(f"{label}: {len(rs)} runs, Spearman(gain, lag-20 energy at noise 0) = {spearman(g, d):.2f}, "
          f"Spearman(gain, fluctuation) = {spearman(g, fl):.2f}")
print(f"{len(rows)} rows -> {sys.argv[1]}")
