#!/usr/bin/env python3
"""Summarise the SmODE-readings runs (docs/results/smode-readings.md) from their eval.csv files.

Usage: readings_table.py RUNS_DIR [OUT_CSV] [--seeds 0,1] [--only name,name] [--per-run RUNS_CSV]
Each run directory is named <setting>-s<seed>; its eval/gaussian-0.2/eval.csv is the carried
evaluation (with the filter diagnostics for SmODE/LTC). Prints one markdown row per setting:
mean TAR and fluctuation over seeds, per-seed values, stateless TAR, carried/stateless
fluctuation, the layers' retention and time constants, and the fluctuation relative to the MLP
trained under the same INFADP rollout-noise protocol.
--per-run writes one row per run instead of per setting: its TAR and fluctuation, the
fluctuation divided by the same seed's MLP under the same protocol, the stateless TAR, carried ÷
stateless fluctuation and each layer's time constant, to relate smoothness and memory run by run.
"""
import csv
import math
import os
import re
import sys
from collections import defaultdict

args = [a for a in sys.argv[1:]]
opts = {}
for flag in ("--seeds", "--only", "--per-run"):
    if flag in args:
        i = args.index(flag)
        opts[flag] = args[i + 1].split(",")
        del args[i : i + 2]
runs = args[0]
out_csv = args[1] if len(args) > 1 else None
keep_seeds = {int(s) for s in opts["--seeds"]} if "--seeds" in opts else None
only = set(opts["--only"]) if "--only" in opts else None


def number_or_text(v):
    # eval.csv's text columns (noise_kind, the kernel families) stay text; an empty one too.
    try:
        return float(v)
    except ValueError:
        return v


rows = defaultdict(dict)
for name in sorted(os.listdir(runs)):
    m = re.fullmatch(r"(.+)-s(\d+)", name)
    path = os.path.join(runs, name, "eval", "gaussian-0.2", "eval.csv")
    if not m or not os.path.isfile(path):
        continue
    if keep_seeds is not None and int(m.group(2)) not in keep_seeds:
        continue
    if only is not None and m.group(1) not in only:
        continue
    with open(path) as f:
        r = list(csv.DictReader(f))[0]
    rows[m.group(1)][int(m.group(2))] = {k: number_or_text(v) for k, v in r.items()}


def mean(xs):
    xs = [x for x in xs if not math.isnan(x)]
    return sum(xs) / len(xs) if xs else float("nan")


def mlp_ref(setting):
    # The MLP trained under the same rollout-noise protocol: noise on predicted observations
    # or not (rollout_state does not apply to the MLP).
    return "mlp-noise" if "noise" in setting else "mlp-zero"


out = []
print("| setting | seeds | TAR mean | fluct mean | per seed TAR / fluct | fluct ÷ MLP (same protocol) | stateless TAR | carried ÷ stateless fluct | retention L1 / L2 / L3 | τ steps L1 / L2 / L3 |")
print("|---|---|---|---|---|---|---|---|---|---|")
for setting, by_seed in sorted(rows.items()):
    seeds = sorted(by_seed)
    tar = mean([by_seed[s]["tar_mean"] for s in seeds])
    fl = mean([by_seed[s]["fluctuation_mean"] for s in seeds])
    per = "; ".join(f"s{s} {by_seed[s]['tar_mean']:.2f} / {by_seed[s]['fluctuation_mean']:.3f}" for s in seeds)
    ref = rows.get(mlp_ref(setting), {})
    common = [s for s in seeds if s in ref]
    ratio = (
        mean([by_seed[s]["fluctuation_mean"] for s in common]) / mean([ref[s]["fluctuation_mean"] for s in common])
        if common and not setting.startswith("mlp")
        else float("nan")
    )
    has = "retention_l1" in by_seed[seeds[0]]
    st = mean([by_seed[s].get("tar_stateless_mean", float("nan")) for s in seeds])
    cs = mean([by_seed[s].get("fluctuation_carried_over_stateless", float("nan")) for s in seeds])
    ret = [mean([by_seed[s].get(f"retention_l{l}", float("nan")) for s in seeds]) for l in (1, 2, 3)]
    tau = [mean([by_seed[s].get(f"tau_steps_l{l}", float("nan")) for s in seeds]) for l in (1, 2, 3)]
    f = lambda x, p=2: "—" if math.isnan(x) else f"{x:.{p}f}"
    print(
        f"| {setting} | {len(seeds)} | {tar:.2f} | {fl:.3f} | {per} | {f(ratio)} | "
        + (f"{f(st)} | {f(cs)} | {' / '.join(f(x) for x in ret)} | {' / '.join(f(x) for x in tau)} |" if has else "— | — | — | — |")
    )
    out.append([setting, len(seeds), tar, fl, ratio, st, cs] + ret + tau)
if out_csv:
    with open(out_csv, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["setting", "seeds", "tar_mean", "fluctuation_mean", "fluct_over_mlp_same_protocol", "tar_stateless", "carried_over_stateless", "retention_l1", "retention_l2", "retention_l3", "tau_l1", "tau_l2", "tau_l3"])
        w.writerows(out)
if "--per-run" in opts:
    with open(opts["--per-run"][0], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["setting", "seed", "tar", "fluctuation", "fluct_over_mlp_same_seed", "tar_stateless", "carried_over_stateless", "tau_l1", "tau_l2", "tau_l3"])
        for setting, by_seed in sorted(rows.items()):
            ref = rows.get(mlp_ref(setting), {})
            for s, r in sorted(by_seed.items()):
                nan = float("nan")
                over = r["fluctuation_mean"] / ref[s]["fluctuation_mean"] if s in ref and not setting.startswith("mlp") else nan
                w.writerow([setting, s, r["tar_mean"], r["fluctuation_mean"], over, r.get("tar_stateless_mean", nan), r.get("fluctuation_carried_over_stateless", nan)] + [r.get(f"tau_steps_l{l}", nan) for l in (1, 2, 3)])
