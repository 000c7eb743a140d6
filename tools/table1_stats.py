#!/usr/bin/env python3
"""Table 1 (docs/results/table1.md) from the result files of two `smode ablate` grids.

    python3 tools/table1_stats.py runs/t1/ablation-vehicle-dlc-nets runs/t1w/ablation-vehicle-dlc-nets

The first is scenarios/table1-vehicle.yaml (four nets + MPC), the second, optional,
scenarios/table1-vehicle-warmup.yaml (SmODE with the penalty ramped in), shown as `smode+warmup`.
Reads each run's result.csv (variant, noise, seed, tar, fluctuation, wall_s) and mpc.csv; prints
markdown. Standard library only; std is the population standard deviation (divide by n), as
smode's own summary.md (metrics::mean_std).
"""
import csv
import glob
import os
import statistics
import sys


def results(grid, rename=None):
    rows = []
    for f in sorted(glob.glob(os.path.join(grid, "runs", "*", "result.csv"))):
        for r in csv.DictReader(open(f)):
            if rename:
                r["variant"] = rename
            rows.append(r)
    return rows


def ms(xs):
    m = statistics.mean(xs)
    s = statistics.pstdev(xs)
    return m, s


def main():
    grids = sys.argv[1:]
    rows = results(grids[0])
    if len(grids) > 1:
        rows += results(grids[1], "smode+warmup")
    mpc = list(csv.DictReader(open(os.path.join(grids[0], "mpc.csv"))))
    levels = sorted({float(r["noise"]) for r in rows})
    order = ["mlp", "smode", "smode+warmup", "lipsnet", "ltc"]
    nets = [n for n in order if any(r["variant"] == n for r in rows)]
    cell = {}
    for r in rows:
        cell.setdefault((r["variant"], float(r["noise"])), []).append(r)
    print("| net | noise | TAR (mean ± std) | fluctuation (mean ± std) | runs |")
    print("|---|---|---|---|---|")
    for n in nets:
        for lv in levels:
            c = cell.get((n, lv), [])
            if not c:
                continue
            t = ms([float(r["tar"]) for r in c])
            f = ms([float(r["fluctuation"]) for r in c])
            print(f"| {n} | {lv:g} | {t[0]:.3f} ± {t[1]:.3f} | {f[0]:.4f} ± {f[1]:.4f} | {len(c)} |")
    t = ms([float(r["tar"]) for r in mpc])
    f = ms([float(r["fluctuation"]) for r in mpc])
    print(f"| mpc | none (true state) | {t[0]:.3f} ± {t[1]:.3f} | {f[0]:.4f} ± {f[1]:.4f} | {len(mpc)} |")

    print("\nFluctuation against the MLP at each level (mean over seeds; negative = smoother):\n")
    print("| net | " + " | ".join(f"{lv:g}" for lv in levels) + " |")
    print("|---|" + "---|" * len(levels))
    base = {lv: statistics.mean(float(r["fluctuation"]) for r in cell[("mlp", lv)]) for lv in levels}
    for n in nets:
        if n == "mlp":
            continue
        vals = []
        for lv in levels:
            c = cell.get((n, lv), [])
            vals.append(f"{100 * (statistics.mean(float(r['fluctuation']) for r in c) / base[lv] - 1):+.1f}%" if c else "")
        print(f"| {n} | " + " | ".join(vals) + " |")

    print("\nThe same with the median over seeds (one collapsed or chattering seed moves a mean of five):\n")
    print("| net | " + " | ".join(f"{lv:g}" for lv in levels) + " |")
    print("|---|" + "---|" * len(levels))
    med = {lv: statistics.median(float(r["fluctuation"]) for r in cell[("mlp", lv)]) for lv in levels}
    for n in nets:
        if n == "mlp":
            continue
        vals = []
        for lv in levels:
            c = cell.get((n, lv), [])
            vals.append(f"{100 * (statistics.median(float(r['fluctuation']) for r in c) / med[lv] - 1):+.1f}%" if c else "")
        print(f"| {n} | " + " | ".join(vals) + " |")

    print("\nPer seed at noise 0.2 (TAR / fluctuation):\n")
    seeds = sorted({int(r["seed"]) for r in rows})
    print("| net | " + " | ".join(f"seed {s}" for s in seeds) + " |")
    print("|---|" + "---|" * len(seeds))
    for n in nets:
        by = {int(r["seed"]): r for r in cell.get((n, 0.2), [])}
        print(f"| {n} | " + " | ".join(
            f"{float(by[s]['tar']):.2f} / {float(by[s]['fluctuation']):.3f}" if s in by else "" for s in seeds) + " |")

    print("\nRun time (sum of each run's wall_s, the runs sharing the 2 cores):\n")
    for n in nets:
        w = [float(r["wall_s"]) for r in rows if r["variant"] == n and r.get("wall_s")]
        print(f"- {n}: {len(w)} runs, {sum(w):.0f} s in all, {statistics.mean(w):.0f} s per run")


if __name__ == "__main__":
    main()
