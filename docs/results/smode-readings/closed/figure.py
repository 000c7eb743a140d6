#!/usr/bin/env python3
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
"""The closed-loop response per lag of closed.sh's runs: E||G_k||^2 over E||G_0||^2 against k at
noise 0.2, one line per run, the open-loop response of the same runs dashed (matplotlib). A run
measured behind a deployment filter is read from its suffixed folder (gaussian-0.2-afilter0.5).
Usage: figure.py DEST OUT_PNG SETTING [SETTING ...]  (DEST: the folder closed.sh copied into)"""
import csv, os, sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

dest, out, settings = sys.argv[1], sys.argv[2], sys.argv[3:]
colors = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]
fig, axes = plt.subplots(1, len(settings), figsize=(5.5 * len(settings), 4), sharey=True)
axes = axes if len(settings) > 1 else [axes]
for ax, setting in zip(axes, settings):
    runs = sorted(n for n in os.listdir(dest) if n.rsplit("-s", 1)[0] == setting)
    for i, name in enumerate(runs):
        folder = next(
            os.path.join(dest, name, f)
            for f in sorted(os.listdir(os.path.join(dest, name)))
            if f == "gaussian-0.2" or f.startswith("gaussian-0.2-")
        )
        for stem, style in (("closed-loop-response", "-"), ("noise-response", "--")):
            rows = list(csv.DictReader(open(os.path.join(folder, stem + ".csv"))))
            e0 = float(rows[0]["energy"])
            ks = [int(r["lag"]) for r in rows[1:]]
            # A memoryless policy's open-loop response is 0 after lag 0: not drawn on a log axis.
            ys = [float(r["energy"]) / e0 if float(r["energy"]) > 0 else float("nan") for r in rows[1:]]
            label = f"seed {name.rsplit('-s', 1)[1]}" if style == "-" else None
            ax.plot(ks, ys, style, color=colors[i % len(colors)], label=label)
    ax.set_yscale("log")
    ax.set_title(f"{setting} (solid: closed loop, dashed: open loop)", fontsize=9)
    ax.set_xlabel("lag k (steps after the perturbed observation)")
    ax.axhline(1.0, color="grey", lw=0.5)
    ax.legend(fontsize=8)
axes[0].set_ylabel("E||G_k||^2 / E||G_0||^2")
fig.tight_layout()
fig.savefig(out, dpi=110)
print(f"figure -> {out}")
