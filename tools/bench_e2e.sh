#!/usr/bin/env bash
# End-to-end training rate of the README's main job: `smode train --env walker2d --net smode`
# (the built-in scenario: 10,000 warm-up steps, then one update per step, evaluations every
# 10,000 steps), cut to warm-up + N steps. Prints two lines, the figure last:
#   e2e_env_steps_per_s walker2d smode threads=<T> <steps/s over the N steps after warm-up>
#   e2e_cpu_s walker2d smode threads=<T> <CPU seconds (user + system) of the whole run>
# The CPU seconds do not count the time other processes hold the cores, so on a shared machine
# they compare two builds better than the rate does (a given seed runs the same computation).
#   bash tools/bench_e2e.sh <smode binary> <threads> [N=20000] [scratch dir]
set -euo pipefail
smode="$1"; threads="$2"; n="${3:-20000}"
dir="${4:-$(mktemp -d)}"
warm=10000
cpu=$(python3 - "$smode" --threads "$threads" --quiet --out "$dir" train --env walker2d --net smode \
  --steps $((warm + n)) --name "e2e-t$threads" <<'PY'
import resource, subprocess, sys
subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL)
r = resource.getrusage(resource.RUSAGE_CHILDREN)
print(f"{r.ru_utime + r.ru_stime:.1f}")
PY
)
python3 - "$dir/e2e-t$threads/progress.csv" "$warm" "$((warm + n))" "$threads" <<'PY'
import csv, sys
path, warm, end, threads = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
wall = {int(r["step"]): float(r["wall_s"]) for r in csv.DictReader(open(path))}
if warm not in wall or end not in wall:
    sys.exit(f"{path} has no rows at steps {warm} and {end}; the evaluation interval must divide both")
rate = (end - warm) / (wall[end] - wall[warm])
print(f"e2e_env_steps_per_s walker2d smode threads={threads} {rate:.1f}")
PY
echo "e2e_cpu_s walker2d smode threads=$threads $cpu"
