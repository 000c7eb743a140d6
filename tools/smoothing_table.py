#!/usr/bin/env python3
"""Per-level Markdown tables for docs/results/smoothing.md from a smoothing grid's CSVs.

    python3 tools/smoothing_table.py ablation.csv [deploy.csv ...] [--mpc mpc.csv]

Each input has the columns variant,noise,seed,tar,fluctuation (the grid's ablation.csv, the
deployment-filter rows, the MPC baseline). For each noise level it prints mean ± std over seeds
(std dividing by n, as the grid's summary.md), the fluctuation as a multiple of the plain
`mlp` arm's, the worst seed's TAR, and whether the method is on the return-smoothness front:
no other method at that level has both a lower mean fluctuation and a higher mean TAR (the
grid's own definition, src/ablation/report.rs). MPC is shown but is not a learned policy, so it
is left out of the front.
"""
import csv
import math
import sys
from collections import defaultdict


def read(paths):
    rows = defaultdict(list)  # (level, variant) -> [(tar, fluct)]
    order = []
    for p in paths:
        with open(p) as f:
            for r in csv.DictReader(f):
                key = (float(r["noise"]), r["variant"])
                if key not in rows:
                    order.append(key)
                rows[key].append((float(r["tar"]), float(r["fluctuation"])))
    return rows, order


def mean_std(xs):
    m = sum(xs) / len(xs)
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / len(xs))


def main(argv):
    mpc = None
    if "--mpc" in argv:
        i = argv.index("--mpc")
        mpc = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    if not argv:
        sys.exit("usage: smoothing_table.py ablation.csv [deploy.csv ...] [--mpc mpc.csv]")
    rows, order = read(argv)
    mpc_rows = read([mpc])[0] if mpc else {}
    for level in sorted({l for l, _ in order}):
        names = [v for l, v in order if l == level]
        stats = {}
        for v in names:
            cells = rows[(level, v)]
            tar = mean_std([c[0] for c in cells])
            fl = mean_std([c[1] for c in cells])
            stats[v] = (tar, fl, min(c[0] for c in cells), len(cells))
        front = {
            v for v in names
            if not any(stats[w][1][0] < stats[v][1][0] and stats[w][0][0] > stats[v][0][0]
                       for w in names if w != v)
        }
        base = stats.get("mlp", (None, (None, None)))[1][0]
        print(f"### noise {level:g}\n")
        print("| method | runs | TAR | fluctuation | ÷ MLP fluctuation | worst seed's TAR | front |")
        print("|---|---|---|---|---|---|---|")
        for v in sorted(names, key=lambda v: stats[v][1][0]):
            (tm, ts), (fm, fs), worst, n = stats[v]
            ratio = f"{fm / base:.2f}" if base else "—"
            mark = "yes" if v in front else ""
            print(f"| `{v}` | {n} | {tm:.2f} ± {ts:.2f} | {fm:.3f} ± {fs:.3f} | {ratio} | {worst:.2f} | {mark} |")
        for (l, v), cells in mpc_rows.items():
            if l == 0.0 or l == level:
                (tm, ts) = mean_std([c[0] for c in cells])
                (fm, fs) = mean_std([c[1] for c in cells])
                print(f"| MPC (true state, noise-free) | {len(cells)} | {tm:.2f} ± {ts:.2f} | {fm:.3f} ± {fs:.3f} | — | — | — |")
                break
        print()


if __name__ == "__main__":
    main(sys.argv[1:])
