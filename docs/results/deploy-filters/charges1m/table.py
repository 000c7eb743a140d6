"""Table of deployment filters on trained runs at noise 0.2 (a summary.csv of ../run.sh: the 1M
both-charges runs here, the 1M default runs in ../default1m).

Per net, filter and β: the mean ± std over seeds of TAR and fluctuation, the worst seed's TAR,
and the mean fluctuation over the unfiltered MLP's.

Usage: python3 table.py docs/results/deploy-filters/charges1m/summary.csv
"""
import csv
import math
import sys
from collections import defaultdict


def mean_std(v):
    m = sum(v) / len(v)
    return m, math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0


def main():
    rows = [r for r in csv.DictReader(open(sys.argv[1])) if r["noise"] == "0.2"]
    g = defaultdict(list)
    for r in rows:
        kind = "action" if r["action_filter"] else "observation" if r["obs_filter"] else "none"
        beta = r["action_filter"] or r["obs_filter"] or "–"
        g[r["net"], kind, beta].append((float(r["tar"]), float(r["fluctuation"])))
    plain = mean_std([f for _, f in g["mlp", "none", "–"]])[0]
    print("| net | filter | β | seeds | TAR mean ± std | worst seed TAR | fluctuation mean ± std | fluct ÷ unfiltered MLP |")
    print("|---|---|---|---|---|---|---|---|")
    order = {"none": 0, "action": 1, "observation": 2}
    for net, kind, beta in sorted(g, key=lambda k: (k[0], order[k[1]], k[2])):
        v = g[net, kind, beta]
        t, ts = mean_std([x for x, _ in v])
        f, fs = mean_std([y for _, y in v])
        worst = min(x for x, _ in v)
        print(f"| {net} | {kind} | {beta} | {len(v)} | {t:.2f} ± {ts:.2f} | {worst:.2f} | {f:.4f} ± {fs:.4f} | {f / plain:.2f} |")


if __name__ == "__main__":
    main()
