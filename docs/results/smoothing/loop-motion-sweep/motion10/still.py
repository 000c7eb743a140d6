#!/usr/bin/env python3
# The run directories under docs/results/smoothing are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing docs/results/smoothing
"""Does a policy trained with the motion charge alone hold still on clean inputs? Per run of RUNS
and per noise level (0 and the run's own, gaussian), from the traces `closed.sh` leaves in each
run's fluctuation/ folder: the first episode's length in steps, and the mean and the standard
deviation of its steering (action 0, normalised). Writes OUT (CSV). Standard library only.
Usage: still.py RUNS OUT [LEVEL]"""
import csv, os, statistics as st, sys

runs, out = sys.argv[1], sys.argv[2]
level = sys.argv[3] if len(sys.argv) > 3 else "0.2"
rows = []
for name in sorted(os.listdir(runs)):
    for lvl in ("0", level):
        p = os.path.join(runs, name, "fluctuation", f"gaussian-{lvl}", "trace.csv")
        if not os.path.isfile(p):
            continue
        ep = [r for r in csv.DictReader(open(p)) if r["episode"] == "0"]
        a0 = [float(r["action_0"]) for r in ep]
        rows.append({"run": name, "noise": lvl, "steps": len(ep),
                     "mean_abs_steer": st.mean(abs(x) for x in a0), "std_steer": st.pstdev(a0)})
with open(out, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
print(f"{len(rows)} rows -> {out}")
