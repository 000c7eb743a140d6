#!/usr/bin/env python3
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
"""One row per (run, deployment filter) of the noise responses that response.sh measured:
the run's evaluation (TAR, fluctuation, layer-1 retention), its noise response
(docs/metrics.md "Noise response") and the first-order prediction of its noise jitter,
sigma * jitter_per_noise, beside the fluctuation the trace measured and the run's fluctuation
without noise (eval/gaussian-0, carried, no deployment filter); and, in OUT_CSV with
"-by-setting" before ".csv", the mean of every column over each setting's seeds.
Usage: collect.py RUNS OUT_CSV"""
import csv, os, re, sys

runs, out = sys.argv[1], sys.argv[2]
rows = []
for name in sorted(os.listdir(runs)):
    d = os.path.join(runs, name)
    ev = os.path.join(d, "eval", "gaussian-0.2", "eval.csv")
    if not os.path.isfile(ev):
        continue
    e = next(csv.DictReader(open(ev)))
    m = re.match(r"(.*)-s(\d+)$", name)
    setting, seed = m.group(1), int(m.group(2))
    ev0 = os.path.join(d, "eval", "gaussian-0", "eval.csv")
    fl0 = float(next(csv.DictReader(open(ev0)))["fluctuation_mean"]) if os.path.isfile(ev0) else float("nan")
    tar0 = float(next(csv.DictReader(open(ev0)))["tar_mean"]) if os.path.isfile(ev0) else float("nan")
    fl = os.path.join(d, "fluctuation")
    for leaf in sorted(os.listdir(fl)) if os.path.isdir(fl) else []:
        summ = os.path.join(fl, leaf, "noise-response-summary.csv")
        if not os.path.isfile(summ):
            continue
        r = next(csv.DictReader(open(summ)))
        eps = list(csv.DictReader(open(os.path.join(fl, leaf, "episodes.csv"))))
        fluct = sum(float(x["fluctuation"]) for x in eps) / len(eps)
        ret = sum(float(x["return"]) for x in eps) / len(eps)
        sigma = float(e["noise_level"])
        rows.append({
            "setting": setting + ("-afilter0.5" if leaf.endswith("afilter0.5") else ""),
            "seed": seed,
            "tar": ret,
            "fluctuation": fluct,
            "retention_l1": e.get("retention_l1", "") if "afilter" not in leaf else "",
            "instant_gain": r["instant_gain"],
            "sustained_gain": r["sustained_gain"],
            "lagged_share": r["lagged_share"],
            "jitter_factor": r["jitter_factor"],
            "predicted_noise_jitter": sigma * float(r["jitter_per_noise"]),
            "samples": r["samples"],
            "tar_noise0": tar0 if "afilter" not in leaf else "",
            "fluctuation_noise0": fl0 if "afilter" not in leaf else "",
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
mean = lambda xs: sum(xs) / len(xs) if xs else float("nan")
out2 = out[:-4] + "-by-setting.csv" if out.endswith(".csv") else out + "-by-setting"
with open(out2, "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["setting", "seeds"] + cols)
    for k in sorted(by):
        rs = by[k]
        w.writerow([k, len(rs)] + [mean([float(r[c]) for r in rs if r[c] != ""]) for c in cols])
print(f"{len(by)} settings -> {out2}")
