"""Group a `perf report` symbol list into the update's phases (docs/performance.md, Profile).

  perf record -e cpu-clock -F 999 -g -o perf.data <smode ...>
  perf report -i perf.data --no-children --sort symbol --stdio | python3 tools/bench/profile_groups.py
Prints one line per group: `<group> <percent of samples>`, largest first.
"""
import re
import sys

GROUPS = [
    ("gemm (matrix products)", r"gemm"),
    ("SmODE ODE kernel", r"smode_ode|sigmoid_inplace|ode_sample|ode_fwd|ode_bwd"),
    ("activations (GELU, its derivative)", r"gelu|linear::Elem"),
    ("Adam and target update", r"adam|polyak"),
    ("copies and zeroing (memmove, memset)", r"memmove|memset|memcpy"),
    ("allocator (malloc, free)", r"malloc|_int_free|cfree|calloc|unlink_chunk|realloc|consolidate|sysmalloc|drop_slow"),
    ("candle element-wise and graph", r"candle_core"),
    ("MuJoCo (environment step)", r"\bmj|mju_"),
    ("kernel (page faults, scheduling)", r"^\[k\]"),
]

totals = {name: 0.0 for name, _ in GROUPS}
other = 0.0
for line in sys.stdin:
    m = re.match(r"\s+([\d.]+)%\s+(\[.\])\s+(.*)", line)
    if not m:
        continue
    pct, kind, sym = float(m.group(1)), m.group(2), m.group(3)
    for name, pat in GROUPS:
        if re.search(pat, sym) or (pat == r"^\[k\]" and kind == "[k]"):
            totals[name] += pct
            break
    else:
        other += pct
for name, pct in sorted(totals.items(), key=lambda kv: -kv[1]):
    print(f"{name} {pct:.1f}")
print(f"other {other:.1f}")
