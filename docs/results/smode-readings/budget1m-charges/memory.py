# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
"""The memory of the 1M-step SmODE runs, from each run's `smode eval` at Gaussian 0.2 (20
episodes, eval/gaussian-0.2/eval.csv): each ODE layer's time constant in environment steps, the
same weights' return and fluctuation run stateless, and carried ÷ stateless fluctuation (how much
of the jitter the carried state removes). Prints a markdown table.
    python3 memory.py <dir with smode-s<N> run directories> [seeds, a count from 0, default 5]
"""
import csv
import os
import sys

root = sys.argv[1]
seeds = range(int(sys.argv[2]) if len(sys.argv) > 2 else 5)
print("| seed | τ L1 / L2 / L3 (steps) | carried TAR / fluct | stateless TAR / fluct | carried ÷ stateless fluct |")
print("|---|---|---|---|---|")
for s in seeds:
    with open(os.path.join(root, f"smode-s{s}", "eval", "gaussian-0.2", "eval.csv")) as f:
        r = {}
        for k, v in next(csv.DictReader(f)).items():
            try:
                r[k] = float(v)
            except ValueError:  # noise_kind, the kernel family
                pass
    print(f"| {s} | {r['tau_steps_l1']:.2f} / {r['tau_steps_l2']:.2f} / {r['tau_steps_l3']:.2f} | "
          f"{r['tar_mean']:.2f} / {r['fluctuation_mean']:.3f} | {r['tar_stateless_mean']:.1f} / "
          f"{r['fluctuation_stateless_mean']:.3f} | {r['fluctuation_carried_over_stateless']:.2f} |")
