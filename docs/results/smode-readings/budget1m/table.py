# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
"""The targets' comparison over a 1M-step budget: the MLP and the default SmODE (the smoothing
grid's `mlp` and `smode` arms, Gaussian 0.2, vehicle-dlc) trained for 1M steps with an
evaluation every 20k steps (10 episodes each; run.sh). Prints, in markdown:
  1. per 200k block of training, the mean over seeds of each seed's mean evaluation in the block
     (the block 0-200k starts at 100k, the second half of the scenario's budget, as
     smode-readings.md's "When the oscillation sets in" reads it), and SmODE / MLP;
  2. per seed, `smode eval` at 1M (20 episodes, carried state) beside the same seed at 200k
     (avx512/traj/avx2-draw/, which the first 200k of these runs equal), with layer 1's tau,
     and `smode eval --noise 0` at 1M (20 episodes): the fluctuation that needs no noise.
     A seed the committed dir lacks (seeds 5-7: the AVX2 draw has 0-4) shows at 200k its own
     progress.csv row instead, 10 episodes, without tau, marked *.
    python3 table.py <dir with mlp-s<N> and smode-s<N> run directories> <committed runs dir> [seeds]
  The runs with both loop charges (../budget1m-charges/) are read the same way, with a
  committed dir that does not exist ('-'): no AVX2 run of theirs was committed at 200k, so every
  seed's 200k column is its own progress row.
  seeds: a count from 0 (default 5) or a range such as 5-7.
"""
import csv
import os
import sys

root, committed = sys.argv[1], sys.argv[2]
spec = sys.argv[3] if len(sys.argv) > 3 else "5"
seeds = range(int(spec.split("-")[0]), int(spec.split("-")[1]) + 1) if "-" in spec else range(int(spec))
blocks = [(100000, 200000), (200000, 400000), (400000, 600000), (600000, 800000), (800000, 1000000)]


def progress(name):
    with open(os.path.join(root, name, "progress.csv")) as f:
        return [r for r in csv.DictReader(f) if r["eval_tar"] != ""]


def eval_row(run_dir, level="0.2"):
    with open(os.path.join(run_dir, "eval", f"gaussian-{level}", "eval.csv")) as f:
        return next(csv.DictReader(f))


def at_200k(v, s):
    """(TAR, fluctuation, tau L1 or nan, marker) of run v-s<s> at 200k steps."""
    d = os.path.join(committed, f"{v}-s{s}")
    if os.path.isdir(d):
        r = eval_row(d)
        return float(r["tar_mean"]), float(r["fluctuation_mean"]), float(r.get("tau_steps_l1") or "nan"), ""
    r = [x for x in progress(f"{v}-s{s}") if x["step"] == "200000"][0]
    return float(r["eval_tar"]), float(r["eval_fluctuation"]), float("nan"), "*"


def tau(x):
    return "—" if x != x else f"{x:.2f}"


def mean(xs):
    return sum(xs) / len(xs)


def block(rows, lo, hi, key):
    # (lo, hi], except the first block, which includes its start as the 10k-interval reading did
    return mean([float(r[key]) for r in rows if (lo <= int(r["step"]) if lo == 100000 else lo < int(r["step"])) and int(r["step"]) <= hi])


print("| training steps | MLP TAR / fluct | SmODE TAR / fluct | SmODE ÷ MLP fluct | seeds where SmODE's block mean is below the MLP's |")
print("|---|---|---|---|---|")
for lo, hi in blocks:
    mt, mf, st, sf, below = [], [], [], [], 0
    for s in seeds:
        m, o = progress(f"mlp-s{s}"), progress(f"smode-s{s}")
        mt.append(block(m, lo, hi, "eval_tar"))
        mf.append(block(m, lo, hi, "eval_fluctuation"))
        st.append(block(o, lo, hi, "eval_tar"))
        sf.append(block(o, lo, hi, "eval_fluctuation"))
        below += sf[-1] < mf[-1]
    print(f"| {lo // 1000}k–{hi // 1000}k | {mean(mt):.2f} / {mean(mf):.3f} | {mean(st):.2f} / {mean(sf):.3f} | {mean(sf) / mean(mf):.2f} | {below} of {len(seeds)} |")

print()
print("| seed | MLP TAR / fluct, 200k → 1M | SmODE TAR / fluct, 200k → 1M | SmODE ÷ MLP, 200k → 1M | SmODE τ L1, 200k → 1M | fluct without noise at 1M, MLP / SmODE |")
print("|---|---|---|---|---|---|")
acc = {k: [] for k in ["m2t", "m2f", "m1t", "m1f", "s2t", "s2f", "s1t", "s1f", "tau2", "tau1", "m0f", "s0f"]}
for s in seeds:
    m1, s1 = eval_row(os.path.join(root, f"mlp-s{s}")), eval_row(os.path.join(root, f"smode-s{s}"))
    m2t, m2f, _, mark = at_200k("mlp", s)
    s2t, s2f, tau2, _ = at_200k("smode", s)
    v = dict(m2t=m2t, m2f=m2f, m1t=m1["tar_mean"], m1f=m1["fluctuation_mean"],
             s2t=s2t, s2f=s2f, s1t=s1["tar_mean"], s1f=s1["fluctuation_mean"],
             tau2=tau2, tau1=s1["tau_steps_l1"],
             m0f=eval_row(os.path.join(root, f"mlp-s{s}"), "0")["fluctuation_mean"],
             s0f=eval_row(os.path.join(root, f"smode-s{s}"), "0")["fluctuation_mean"])
    v = {k: float(x) for k, x in v.items()}
    for k in acc:
        acc[k].append(v[k])
    print(f"| {s}{mark} | {v['m2t']:.2f} / {v['m2f']:.3f} → {v['m1t']:.2f} / {v['m1f']:.3f} | {v['s2t']:.2f} / {v['s2f']:.3f} → {v['s1t']:.2f} / {v['s1f']:.3f} | {v['s2f'] / v['m2f']:.2f} → {v['s1f'] / v['m1f']:.2f} | {tau(v['tau2'])} → {tau(v['tau1'])} | {v['m0f']:.3f} / {v['s0f']:.3f} |")
a = {k: mean(x) for k, x in acc.items()}
print(f"| mean | {a['m2t']:.2f} / {a['m2f']:.3f} → {a['m1t']:.2f} / {a['m1f']:.3f} | {a['s2t']:.2f} / {a['s2f']:.3f} → {a['s1t']:.2f} / {a['s1f']:.3f} | {a['s2f'] / a['m2f']:.2f} → {a['s1f'] / a['m1f']:.2f} | {tau(a['tau2'])} → {tau(a['tau1'])} | {a['m0f']:.3f} / {a['s0f']:.3f} |")
print(f"\nTAR gap (SmODE − MLP): {a['s2t'] - a['m2t']:+.2f} at 200k, {a['s1t'] - a['m1t']:+.2f} at 1M; worst SmODE seed at 1M {min(acc['s1t']):.2f}")
