#!/usr/bin/env python3
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
"""One closed-loop plan's per-seed table of docs/results/smode-readings.md, as markdown rows:
for the MLP setting, TAR / fluctuation / sustained gain and closed ÷ open / G_20 ÷ peak; for the
SmODE setting, TAR / fluctuation, gain at once / sustained, closed ÷ open / G_20 ÷ peak at the
run's noise and at 0, fluctuation at noise 0 and layer 1's τ; then the means. Reads
closed-plan<P>.csv, traces-plan<P>/<run>/gaussian-0.2/noise-response-summary.csv and
plan<P>-runs/<run>/eval/gaussian-0.2/eval.csv. Standard library only.
Usage: plan_table.py PLAN MLP_SETTING SMODE_SETTING [FIRST_SEED]   (run from this folder; seeds
FIRST_SEED to FIRST_SEED + 4, default 0)"""
import csv
import sys

plan, mlp, smode = sys.argv[1:4]
first = int(sys.argv[4]) if len(sys.argv) > 4 else 0
rows = {(r["setting"], r["seed"]): r for r in csv.DictReader(open(f"closed-plan{plan}.csv"))}


def summary(setting, seed):
    p = f"traces-plan{plan}/{setting}-s{seed}/gaussian-0.2/noise-response-summary.csv"
    return next(csv.DictReader(open(p)))


def ev(setting, seed):
    p = f"plan{plan}-runs/{setting}-s{seed}/eval/gaussian-0.2/eval.csv"
    return next(csv.DictReader(open(p)))


def f(x, d=2):
    return f"{float(x):.{d}f}".replace("-", "−")


def ratio(r):
    o, c = float(r["predicted_open"]), float(r["predicted_closed"])
    return f"{c / o:.2f}" if o > 0 else "—"


means = {"mt": [], "mf": [], "st": [], "sf": [], "s0": [], "tau": []}
for seed in range(first, first + 5):
    m, s = rows[(mlp, str(seed))], rows[(smode, str(seed))]
    ms, ss = summary(mlp, seed), summary(smode, seed)
    tau = ev(smode, seed).get("tau_steps_l1", "nan")
    print(
        f"| {seed} | {f(m['tar'])} / {f(m['fluctuation'], 3)} / {f(ms['sustained_gain'])} "
        f"| {ratio(m)} / {float(m['closed_lag20_over_peak']):.2g} "
        f"| {f(s['tar'])} / {f(s['fluctuation'], 3)} "
        f"| {float(ss['instant_gain']):.2g} / {f(ss['sustained_gain'])} "
        f"| {ratio(s)} / {float(s['closed_lag20_over_peak']):.2g}, {float(s['closed_lag20_over_peak_noise0']):.2g} "
        f"| {f(s['fluctuation_noise0'], 3)} | {f(tau)} |"
    )
    means["mt"].append(float(m["tar"]))
    means["mf"].append(float(m["fluctuation"]))
    means["st"].append(float(s["tar"]))
    means["sf"].append(float(s["fluctuation"]))
    means["s0"].append(float(s["fluctuation_noise0"]))
    means["tau"].append(float(tau))
mean = {k: sum(v) / len(v) for k, v in means.items()}
print(
    f"| mean | {f(mean['mt'])} / {f(mean['mf'], 3)} | | {f(mean['st'])} / {f(mean['sf'], 3)} | | | "
    f"{f(mean['s0'], 3)} | {f(mean['tau'])} |"
)
print(f"SmODE ÷ MLP fluctuation: {mean['sf'] / mean['mf']:.2f}; TAR gap {mean['st'] - mean['mt']:.2f}")
