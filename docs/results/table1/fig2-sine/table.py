# The run directories under docs/results/table1 are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/table1 docs/results/table1
"""Fig. 2's sine curve: the MLP and SmODE trained on vehicle-sine at Gaussian <level> (default
0.05), per seed.

Reads, under <dir>/<net>-s<seed>/: eval/gaussian-<level>/eval.csv (`smode eval`, 20 episodes,
carried state; SmODE's stateless twin and layer-1 time constant), eval/gaussian-0/eval.csv (the
same without noise) and
fluctuation/gaussian-<level>/trace.csv (`smode fluctuation --mpc`, 20 episodes), and the MPC's
fluctuation/mpc/trace.csv beside the MLP run (the first one traced). The paper's Fig. 2 claims,
at noise 0.05, a lower fluctuation for SmODE and "smaller variations in lateral velocity"; the
lateral velocity v (state_4, m/s) is read two ways per episode: its RMS, and the mean |v_t − v_{t−1}|, each averaged
over episodes.

Usage: python3 table.py <dir> <seeds> [level]   (<seeds>: 5 for seeds 0-4, 5-9, or 0,3)
"""
import csv
import math
import sys
from collections import defaultdict


def seed_list(arg):
    """`5` is seeds 0-4; `5-9` is seeds 5 to 9; `0,3` is seeds 0 and 3."""
    if "-" in arg:
        a, b = arg.split("-")
        return list(range(int(a), int(b) + 1))
    if "," in arg:
        return [int(x) for x in arg.split(",")]
    return list(range(int(arg)))


def eval_row(path):
    return next(csv.DictReader(open(path)))


def lateral(path):
    eps = defaultdict(list)
    with open(path) as f:
        for r in csv.DictReader(f):
            eps[int(r["episode"])].append(float(r["state_4"]))
    rms, dv = [], []
    for k in sorted(eps):
        v = eps[k]
        rms.append(math.sqrt(sum(x * x for x in v) / len(v)))
        dv.append(sum(abs(b - a) for a, b in zip(v, v[1:])) / max(len(v) - 1, 1))
    return sum(rms) / len(rms), sum(dv) / len(dv)


def main():
    root, seeds = sys.argv[1], seed_list(sys.argv[2])
    lvl = "gaussian-" + (sys.argv[3] if len(sys.argv) > 3 else "0.05")
    print("| seed | MLP TAR / fluct | SmODE TAR / fluct | SmODE ÷ MLP fluct | fluct without noise: MLP / SmODE | SmODE τ L1 / stateless TAR | lateral v RMS: MLP / SmODE / MPC | mean \\|Δv\\|: MLP / SmODE / MPC |")
    print("|---|---|---|---|---|---|---|---|")
    acc = defaultdict(list)
    for s in seeds:
        m = eval_row(f"{root}/mlp-s{s}/eval/{lvl}/eval.csv")
        o = eval_row(f"{root}/smode-s{s}/eval/{lvl}/eval.csv")
        m0 = eval_row(f"{root}/mlp-s{s}/eval/gaussian-0/eval.csv")
        o0 = eval_row(f"{root}/smode-s{s}/eval/gaussian-0/eval.csv")
        lm = lateral(f"{root}/mlp-s{s}/fluctuation/{lvl}/trace.csv")
        lo = lateral(f"{root}/smode-s{s}/fluctuation/{lvl}/trace.csv")
        lp = lateral(f"{root}/mlp-s{s}/fluctuation/mpc/trace.csv")
        vals = {
            "mt": float(m["tar_mean"]), "mf": float(m["fluctuation_mean"]),
            "ot": float(o["tar_mean"]), "of": float(o["fluctuation_mean"]),
            "m0": float(m0["fluctuation_mean"]), "o0": float(o0["fluctuation_mean"]),
            "tau": float(o["tau_steps_l1"]), "st": float(o["tar_stateless_mean"]),
            "vm": lm[0], "vo": lo[0], "vp": lp[0], "dm": lm[1], "do": lo[1], "dp": lp[1],
        }
        for k, v in vals.items():
            acc[k].append(v)
        row(s, vals)
    row("mean", {k: sum(v) / len(v) for k, v in acc.items()})


def row(label, v):
    print(
        f"| {label} | {v['mt']:.2f} / {v['mf']:.4f} | {v['ot']:.2f} / {v['of']:.4f} | {v['of'] / v['mf']:.2f} | "
        f"{v['m0']:.4f} / {v['o0']:.4f} | {v['tau']:.2f} / {v['st']:.1f} | {v['vm']:.3f} / {v['vo']:.3f} / {v['vp']:.3f} | "
        f"{v['dm']:.4f} / {v['do']:.4f} / {v['dp']:.4f} |"
    )


if __name__ == "__main__":
    main()
