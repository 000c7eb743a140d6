# The run directories under docs/results/smoothing are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing docs/results/smoothing
# First and second differences of the applied action in `smode fluctuation` traces, per arm:
# the fluctuation ratio (eq. 5, mean of ||a_t - a_(t-1)||) and the mean of ||2a_t - a_(t+1) - a_(t-1)||,
# the quantity Grad-CAPS' temporal term penalises. Run from a folder holding copies of the grid
# runs <arm>-noise0.2-s{0..4}, after `smode fluctuation --run <copy> --episodes 20` on each.
import csv, math, statistics as st
for arm in ("mlp", "mlp-caps1", "mlp-gradcaps1"):
    f1s, f2s = [], []
    for s in range(5):
        rows = list(csv.DictReader(open(f"{arm}-noise0.2-s{s}/fluctuation/gaussian-0.2/trace.csv")))
        cols = [k for k in rows[0] if k.startswith("action_")]
        eps = {}
        for r in rows:
            eps.setdefault(int(r["episode"]), []).append([float(r[k]) for k in cols])
        d1, d2 = [], []
        for A in eps.values():
            d1.append(st.mean(math.dist(x, y) for x, y in zip(A, A[1:])))
            d2.append(st.mean(math.sqrt(sum((2 * b - a - c) ** 2 for a, b, c in zip(*t))) for t in zip(A, A[1:], A[2:])))
        f1s.append(st.mean(d1)); f2s.append(st.mean(d2))
    print(f"{arm}: first difference {st.mean(f1s):.4f}, second difference {st.mean(f2s):.4f}, second/first {st.mean(f2s)/st.mean(f1s):.2f}; per seed second: " + " ".join(f"{x:.4f}" for x in f2s))
