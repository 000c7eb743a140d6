# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
"""The targets' comparison read over the second half of training: per seed, the mean of the
evaluations at 100k-200k steps (every 10k, 10 episodes each) of the MLP and the default SmODE
retrained with eval.interval=10000 (run.sh, run2.sh), beside the 200k evaluation alone.
    python3 table.py <dir with mlp-s<N> and smode-s<N> run directories> [seeds, default 10]
"""
import csv
import os
import sys

root = sys.argv[1]
seeds = int(sys.argv[2]) if len(sys.argv) > 2 else 10


def rows(name):
    with open(os.path.join(root, name, "progress.csv")) as f:
        return [r for r in csv.DictReader(f) if int(r["step"]) >= 100000]


def mean(xs):
    return sum(xs) / len(xs)


print("| seed | MLP TAR / fluct, 100k–200k | SmODE TAR / fluct, 100k–200k | ratio of the means | at 200k only | SmODE evals below its MLP's |")
print("|---|---|---|---|---|---|")
tot = {"mt": [], "mf": [], "st": [], "sf": [], "m200": [], "s200": []}
for seed in range(seeds):
    m, s = rows(f"mlp-s{seed}"), rows(f"smode-s{seed}")
    mf = [float(r["eval_fluctuation"]) for r in m]
    sf = [float(r["eval_fluctuation"]) for r in s]
    mt = mean([float(r["eval_tar"]) for r in m])
    st = mean([float(r["eval_tar"]) for r in s])
    below = sum(a < b for a, b in zip(sf, mf))
    print(f"| {seed} | {mt:.2f} / {mean(mf):.3f} | {st:.2f} / {mean(sf):.3f} | {mean(sf) / mean(mf):.2f} | {sf[-1] / mf[-1]:.2f} | {below} of {len(sf)} |")
    for k, v in [("mt", mt), ("mf", mean(mf)), ("st", st), ("sf", mean(sf)), ("m200", mf[-1]), ("s200", sf[-1])]:
        tot[k].append(v)
print(f"| mean | {mean(tot['mt']):.2f} / {mean(tot['mf']):.3f} | {mean(tot['st']):.2f} / {mean(tot['sf']):.3f} | {mean(tot['sf']) / mean(tot['mf']):.2f} | {mean(tot['s200']) / mean(tot['m200']):.2f} | |")
