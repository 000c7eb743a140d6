"""Where the action changes of the 1M both-charges runs sit: per action, in time, by frequency,
and how much of them the noise drives.

Reads the actions of the traces `smode fluctuation` wrote beside each run, as copied into
own-motion/ by own-motion.sh (<net>-s<seed>/<level>/actions.csv, and mpc-s<seed>/actions.csv for
the noise-free MPC on the true state from the same seed's initial states), and prints markdown
tables. Per condition and seed:
- fluct: the paper's eq. 5, mean over steps of ||a_t - a_{t-1}||_2, mean over episodes (the
  number smode prints);
- |Δδ|, |Δa|: the mean absolute change of each action alone (steering, acceleration);
- from t 20: the part of fluct made after the episode's first 20 steps (its sum over t >= 20
  divided by the episode's steps, so the two parts add up to fluct);
- above 0.1: the share of the action changes' energy (both actions, each episode's Δa less its
  mean) at frequencies above 0.1 cycles per step (periods under 10 steps), from its DFT.
Then, per seed, the root mean square of Δa without and with noise, and the part the noise adds
under the reading that the noise-driven and the noise-free changes are uncorrelated (energies
add): sqrt(rms_noisy² − rms_free²).

Usage: python3 own_motion.py docs/results/smode-readings/budget1m-charges/own-motion 5
"""
import csv
import math
import sys
from collections import defaultdict

TABLES = {}


def episodes(path):
    eps = defaultdict(list)
    with open(path) as f:
        for r in csv.DictReader(f):
            eps[int(r["episode"])].append((float(r["action_0"]), float(r["action_1"])))
    return [eps[k] for k in sorted(eps)]


def high_share(x, cutoff=0.1):
    """Energy of the de-meaned x above `cutoff` cycles per step, and in all (DFT bins 1..n/2)."""
    n = len(x)
    if n < 2:
        return 0.0, 0.0
    if n not in TABLES:
        TABLES[n] = [
            [(math.cos(2 * math.pi * k * t / n), math.sin(2 * math.pi * k * t / n)) for t in range(n)]
            for k in range(1, n // 2 + 1)
        ]
    m = sum(x) / n
    y = [v - m for v in x]
    hi = tot = 0.0
    for k, row in enumerate(TABLES[n], start=1):
        re = sum(v * c for v, (c, _) in zip(y, row))
        im = sum(v * s for v, (_, s) in zip(y, row))
        e = re * re + im * im
        tot += e
        if k / n > cutoff:
            hi += e
    return hi, tot


def reading(path, start=20):
    """fluct, |Δδ|, |Δa|, fluct from t `start`, share above 0.1, rms of Δa."""
    fl, d0, d1, late, hi, tot, sq, steps = [], [], [], [], 0.0, 0.0, 0.0, 0
    for ep in episodes(path):
        da = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(ep, ep[1:])]
        if not da:
            continue
        norms = [math.hypot(*d) for d in da]
        fl.append(sum(norms) / len(da))
        late.append(sum(norms[start - 1 :]) / len(da))
        d0.append(sum(abs(d[0]) for d in da) / len(da))
        d1.append(sum(abs(d[1]) for d in da) / len(da))
        sq += sum(v * v for v in norms)
        steps += len(da)
        for i in range(2):
            h, t = high_share([d[i] for d in da])
            hi += h
            tot += t
    mean = lambda v: sum(v) / len(v)
    share = hi / tot if tot > 0 else 0.0
    return mean(fl), mean(d0), mean(d1), mean(late), share, math.sqrt(sq / steps)


def cell(r):
    return " / ".join(f"{v:.4f}" for v in r[:4]) + f" / {r[4]:.2f}"


def avg(rows):
    return [sum(r[i] for r in rows) / len(rows) for i in range(len(rows[0]))]


def main():
    root, seeds = sys.argv[1], int(sys.argv[2])
    head = "fluct / \\|Δδ\\| / \\|Δa\\| / from t 20 / above 0.1"
    got = {}
    for level in ["gaussian-0", "gaussian-0.2"]:
        print(f"\n{level}\n")
        print(f"| seed | MLP {head} | SmODE {head} | SmODE ÷ MLP fluct (from t 20) |")
        print("|---|---|---|---|")
        for s in range(seeds):
            for net in ["mlp", "smode"]:
                got[net, level, s] = reading(f"{root}/{net}-s{s}/{level}/actions.csv")
        for s in list(range(seeds)) + ["mean"]:
            pick = range(seeds) if s == "mean" else [s]
            m, o = (avg([got[net, level, k] for k in pick]) for net in ["mlp", "smode"])
            print(f"| {s} | {cell(m)} | {cell(o)} | {o[0] / m[0]:.2f} ({o[3] / m[3]:.2f}) |")
    print("\nnoise-free MPC on the true state, the same initial states\n")
    print(f"| seed | MPC {head} |")
    print("|---|---|")
    mpc = [reading(f"{root}/mpc-s{s}/actions.csv") for s in range(seeds)]
    for s, r in enumerate(mpc):
        print(f"| {s} | {cell(r)} |")
    print(f"| mean | {cell(avg(mpc))} |")
    print("\nrms of Δa: without noise / with noise / the part the noise adds\n")
    print("| seed | MLP | SmODE | SmODE ÷ MLP: without noise / with / noise's part |")
    print("|---|---|---|---|")
    parts = {}
    for s in range(seeds):
        for net in ["mlp", "smode"]:
            free, noisy = got[net, "gaussian-0", s][5], got[net, "gaussian-0.2", s][5]
            parts[net, s] = (free, noisy, math.sqrt(max(noisy * noisy - free * free, 0.0)))
    for s in list(range(seeds)) + ["mean"]:
        pick = range(seeds) if s == "mean" else [s]
        m, o = (avg([parts[net, k] for k in pick]) for net in ["mlp", "smode"])
        ratio = " / ".join(f"{a / b:.2f}" for a, b in zip(o, m))
        fmt = lambda r: " / ".join(f"{v:.4f}" for v in r)
        print(f"| {s} | {fmt(m)} | {fmt(o)} | {ratio} |")


if __name__ == "__main__":
    main()
