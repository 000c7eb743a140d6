# The run directories under docs/results/table1 are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/table1 docs/results/table1
"""Copy what table.py reads (and the run records) from trained run directories into the repo:
config.yaml, progress.csv, eval/gaussian-<level>/eval.csv and eval/gaussian-0/eval.csv, and the
fluctuation traces cut to the columns table.py reads (episode, t, action_0, action_1, state_4; the full traces are 4–5 MB a run).

Usage: python3 copy.py <dir holding mlp-s<seed>, smode-s<seed>> <dest> <seeds> [level, default 0.05]
(<seeds>: 5 for seeds 0-4, 5-9, or 0,3)
"""
import csv
import os
import shutil
import sys

KEEP = ["episode", "t", "action_0", "action_1", "state_4"]


def seed_list(arg):
    """`5` is seeds 0-4; `5-9` is seeds 5 to 9; `0,3` is seeds 0 and 3."""
    if "-" in arg:
        a, b = arg.split("-")
        return list(range(int(a), int(b) + 1))
    if "," in arg:
        return [int(x) for x in arg.split(",")]
    return list(range(int(arg)))

def lite(src, dst):
    os.makedirs(os.path.dirname(dst), exist_ok=True)
    with open(src) as f, open(dst, "w", newline="") as g:
        w = csv.writer(g)
        w.writerow(KEEP)
        for r in csv.DictReader(f):
            w.writerow([r["episode"], r["t"]] + [f"{float(r[k]):.7g}" for k in KEEP[2:]])


def main():
    runs, dest, seeds = sys.argv[1], sys.argv[2], seed_list(sys.argv[3])
    level = "gaussian-" + (sys.argv[4] if len(sys.argv) > 4 else "0.05")
    for s in seeds:
        for net in ["mlp", "smode"]:
            src, dst = f"{runs}/{net}-s{s}", f"{dest}/{net}-s{s}"
            for leg in [level, "gaussian-0"]:
                os.makedirs(f"{dst}/eval/{leg}", exist_ok=True)
            files = ["config.yaml", "progress.csv", f"eval/{level}/eval.csv", "eval/gaussian-0/eval.csv"]
            for f in files:
                shutil.copy(f"{src}/{f}", f"{dst}/{f}")
            legs = [level] + (["mpc"] if net == "mlp" else [])
            for leg in legs:
                lite(f"{src}/fluctuation/{leg}/trace.csv", f"{dst}/fluctuation/{leg}/trace.csv")
                shutil.copy(f"{src}/fluctuation/{leg}/episodes.csv", f"{dst}/fluctuation/{leg}/episodes.csv")


if __name__ == "__main__":
    main()
