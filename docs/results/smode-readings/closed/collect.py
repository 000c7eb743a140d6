#!/usr/bin/env python3
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
"""One row per run of what closed.sh measured, at the run's noise (LEVEL of KIND, default 0.2
gaussian) and at noise 0: the trace's return
and fluctuation (eq. 5, the mean norm of the step-to-step action change) and its RMS step-to-step
action change (from trace.csv: the quantity the first-order predictions are of); the open-loop and
the closed-loop predicted noise jitter (sigma * jitter_per_noise, sigma the noise's std: LEVEL for
gaussian, LEVEL/sqrt(3) for uniform; at the run's noise only: at noise 0 there is no noise to
predict); each response's energy at lag 20 over its largest energy at any lag (near
0 where the response dies out, near 1 where a perturbation lasts or grows: a limit cycle's phase
shift); and, in
OUT_CSV with "-by-setting" before ".csv", the mean of every column over each setting's seeds.
SUFFIX (e.g. "-afilter0.5") picks the folders of a deployment filter.
Usage: collect.py RUNS OUT_CSV [LEVEL [KIND [SUFFIX]]]"""
import csv, math, os, re, sys

runs, out = sys.argv[1], sys.argv[2]
level = sys.argv[3] if len(sys.argv) > 3 else "0.2"
kind = sys.argv[4] if len(sys.argv) > 4 else "gaussian"
suffix = sys.argv[5] if len(sys.argv) > 5 else ""
sigma = float(level) / (math.sqrt(3.0) if kind == "uniform" else 1.0)


def one(path):
    return next(csv.DictReader(open(path)))


def lag_ratio(path):
    e = [float(r["energy"]) for r in csv.DictReader(open(path))]
    # A network whose synapses have closed does not answer at all: no response to decay.
    return e[-1] / max(e) if max(e) > 0 else float("nan")


def trace_stats(folder):
    eps = list(csv.DictReader(open(os.path.join(folder, "episodes.csv"))))
    ret = sum(float(x["return"]) for x in eps) / len(eps)
    fl = sum(float(x["fluctuation"]) for x in eps) / len(eps)
    rows = list(csv.DictReader(open(os.path.join(folder, "trace.csv"))))
    acts = [k for k in rows[0] if k.startswith("action_")]
    sq, n = 0.0, 0
    for a, b in zip(rows, rows[1:]):
        if a["episode"] != b["episode"]:
            continue
        sq += sum((float(b[k]) - float(a[k])) ** 2 for k in acts)
        n += 1
    return ret, fl, math.sqrt(sq / n)


rows = []
for name in sorted(os.listdir(runs)):
    d = os.path.join(runs, name)
    f2 = os.path.join(d, "fluctuation", f"{kind}-{level}{suffix}")
    f0 = os.path.join(d, "fluctuation", f"{kind}-0{suffix}")
    if not os.path.isfile(os.path.join(f2, "closed-loop-response-summary.csv")):
        continue
    m = re.match(r"(.*)-s(\d+)$", name)
    ret, fl, rms = trace_stats(f2)
    ret0, fl0, rms0 = trace_stats(f0)
    op, cl = one(os.path.join(f2, "noise-response-summary.csv")), one(os.path.join(f2, "closed-loop-response-summary.csv"))
    rows.append({
        "setting": m.group(1),
        "seed": int(m.group(2)),
        "tar": ret,
        "fluctuation": fl,
        "rms_action_change": rms,
        "predicted_open": sigma * float(op["jitter_per_noise"]),
        "predicted_closed": sigma * float(cl["jitter_per_noise"]),
        "open_lag20_over_peak": lag_ratio(os.path.join(f2, "noise-response.csv")),
        "closed_lag20_over_peak": lag_ratio(os.path.join(f2, "closed-loop-response.csv")),
        "closed_samples": cl["samples"],
        "tar_noise0": ret0,
        "fluctuation_noise0": fl0,
        "rms_action_change_noise0": rms0,
        "closed_lag20_over_peak_noise0": lag_ratio(os.path.join(f0, "closed-loop-response.csv")),
    })
with open(out, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
print(f"{len(rows)} rows -> {out}")

by = {}
for r in rows:
    by.setdefault(r["setting"], []).append(r)
cols = [c for c in rows[0] if c not in ("setting", "seed")]
out2 = out[:-4] + "-by-setting.csv"
with open(out2, "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["setting", "seeds"] + cols)
    for k in sorted(by):
        rs = by[k]
        w.writerow([k, len(rs)] + [sum(float(r[c]) for r in rs) / len(rs) for c in cols])  # NaN spreads
print(f"{len(by)} settings -> {out2}")
