#!/usr/bin/env python3
# The run directories under docs/results/smoothing are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing docs/results/smoothing
"""The tables of docs/results/smoothing.md, "Both loop charges across the noise levels": per
noise level, the grid's mlp-loop1-motion1 and smode-loop1-motion1 runs seed by seed (TAR and
fluctuation from each run's result.csv; SmODE's stateless TAR and layer-1 τ from its `smode
eval` at the run's noise; the noise-free closed loop's G_20 ÷ peak from measure.sh's
closed-<level>.csv, near 0 where a perturbation dies out, near 1 where the loop oscillates on its
own), then the means, beside the plain mlp and smode arms of the committed grid
(../ablation.csv). Standard library only.
Where RUNS holds the plain arms' runs too (`mlp-noise<level>-s<k>`, `smode-…`), those are the
plain columns instead.
With `--arms MLP,SMODE` the two columns are other arms of RUNS (a grid whose `set:` gives the
plain arms the charges, say), and `--plain CSV` takes the plain arms from another grid's
ablation.csv; `--seeds K` takes seeds 0 to K−1 (default 5).
Usage: table.py RUNS HERE KIND LEVEL... [--arms MLP,SMODE] [--plain CSV] [--seeds K]   (HERE: the folder
holding closed-<level>.csv; KIND: gaussian or uniform)"""
import csv
import os
import statistics as st
import sys

args = sys.argv[1:]
MLP, SMODE = "mlp-loop1-motion1", "smode-loop1-motion1"
plain_csv = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "ablation.csv")
if "--arms" in args:
    i = args.index("--arms")
    MLP, SMODE = args[i + 1].split(",")
    del args[i:i + 2]
if "--plain" in args:
    i = args.index("--plain")
    plain_csv = args[i + 1]
    del args[i:i + 2]
seeds = 5
if "--seeds" in args:
    i = args.index("--seeds")
    seeds = int(args[i + 1])
    del args[i:i + 2]
runs, here, kind, levels = args[0], args[1], args[2], args[3:]
plain = {}
for r in csv.DictReader(open(plain_csv)):
    plain.setdefault((r["variant"], float(r["noise"])), []).append(
        (float(r["tar"]), float(r["fluctuation"])))


def f(x, d=2):
    return f"{x:.{d}f}".replace("-", "−")


def result(arm, level, seed):
    p = os.path.join(runs, f"{arm}-noise{level}-s{seed}", "result.csv")
    r = next(csv.DictReader(open(p)))
    return float(r["tar"]), float(r["fluctuation"])


def ev(arm, level, seed):
    p = os.path.join(runs, f"{arm}-noise{level}-s{seed}", "eval", f"{kind}-{level}", "eval.csv")
    return next(csv.DictReader(open(p)))


for level in levels:
    closed = {(r["setting"], int(r["seed"])): r
              for r in csv.DictReader(open(os.path.join(here, f"closed-{level}.csv")))}
    print(f"\nnoise {level}\n")
    print(f"| seed | {MLP}: TAR / fluct / G_20÷peak (no noise) | {SMODE}: TAR / fluct / G_20÷peak (no noise) | stateless TAR | τ L1 |")
    print("|---|---|---|---|---|")
    m_all, s_all, taus = [], [], []
    for seed in range(seeds):
        m, s = result(MLP, level, seed), result(SMODE, level, seed)
        e = ev(SMODE, level, seed)
        # A run closed.sh could not measure (episodes too short) shows "—".
        none = {"closed_lag20_over_peak_noise0": "nan"}
        cm = closed.get((f"{MLP}-noise{level}", seed), none)
        cs = closed.get((f"{SMODE}-noise{level}", seed), none)
        tau = float(e["tau_steps_l1"])
        m_all.append(m)
        s_all.append(s)
        taus.append(tau)
        g = lambda r: "—" if r is none else f"{float(r['closed_lag20_over_peak_noise0']):.2g}"
        print(f"| {seed} | {f(m[0])} / {f(m[1], 3)} / {g(cm)} "
              f"| {f(s[0])} / {f(s[1], 3)} / {g(cs)} "
              f"| {f(float(e['tar_stateless_mean']), 1)} | {f(tau)} |")
    mt, mf = st.mean(x[0] for x in m_all), st.mean(x[1] for x in m_all)
    stt, sf = st.mean(x[0] for x in s_all), st.mean(x[1] for x in s_all)
    print(f"| mean | {f(mt)} / {f(mf, 3)} | {f(stt)} / {f(sf, 3)} | | {f(st.mean(taus))} |")
    line = (f"\nSmODE ÷ MLP fluctuation {sf / mf:.2f}, TAR gap {f(stt - mt)}, "
            f"worst SmODE seed {f(min(x[0] for x in s_all))}, worst MLP seed {f(min(x[0] for x in m_all))}")
    pm, ps = plain.get(("mlp", float(level))), plain.get(("smode", float(level)))
    source = os.path.relpath(plain_csv, here)
    if MLP != "mlp" and os.path.isdir(os.path.join(runs, f"mlp-noise{level}-s0")):
        pm = [result("mlp", level, k) for k in range(seeds)]
        ps = [result("smode", level, k) for k in range(seeds)]
        source = "same grid"
    if pm and ps:
        pmt, pmf = st.mean(x[0] for x in pm), st.mean(x[1] for x in pm)
        pst, psf = st.mean(x[0] for x in ps), st.mean(x[1] for x in ps)
        line += (f"; plain arms ({source}): MLP {f(pmt)} / {f(pmf, 3)}, SmODE {f(pst)} / {f(psf, 3)}, "
                 f"ratio {psf / pmf:.2f}")
    print(line)
