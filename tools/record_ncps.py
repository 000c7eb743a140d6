#!/usr/bin/env python3
"""Record a reference trace of the ncps LTC cell for tests/nets_ltc_lipsnet.rs.

Builds small `ncps.torch.LTCCell`s (FullyConnected wiring: 3 inputs, 5 units, 2 motor neurons),
sets every parameter to values drawn here, runs 10 steps from the zero state in float64, and
writes parameters, inputs, outputs and states to tests/fixtures/ncps_ltc.json.

Needs `torch` and `ncps` (this script installs nothing):

    pip install torch ncps numpy

(plain PyPI works; PyTorch's CPU-only wheel index, passed with --index-url, gives a smaller
install where it is reachable). Verified with ncps 1.0.1, torch 2.15.0, numpy 2.4.

Run from the repository root:  python3 tools/record_ncps.py [output.json]
"""

import importlib.metadata
import json
import sys

import numpy as np
import torch
from ncps.torch import LTCCell
from ncps.wirings import FullyConnected

IN, UNITS, MOTOR, STEPS, BATCH = 3, 5, 2, 10, 2

# ncps' _init_ranges; the parameters are drawn from them (so explicit mode stays positive),
# then the affine mappings are moved off their 1/0 init so the test exercises them.
RANGES = {
    "gleak": (0.001, 1.0),
    "vleak": (-0.2, 0.2),
    "cm": (0.4, 0.6),
    "w": (0.001, 1.0),
    "sigma": (3.0, 8.0),
    "mu": (0.3, 0.8),
    "sensory_w": (0.001, 1.0),
    "sensory_sigma": (3.0, 8.0),
    "sensory_mu": (0.3, 0.8),
}


def r6(a):
    """Round to 6 decimals so the JSON text is the exact value both sides use."""
    return np.round(np.asarray(a, dtype=np.float64), 6)


def record(rng, implicit, unfolds, elapsed_time):
    wiring = FullyConnected(UNITS, MOTOR)
    cell = LTCCell(
        wiring,
        in_features=IN,
        ode_unfolds=unfolds,
        implicit_param_constraints=implicit,
    ).double()
    named = dict(cell.named_parameters())
    # FullyConnected: every synapse present, so ncps' masks are all ones (the Rust cell has none).
    assert torch.all(named["sparsity_mask"] == 1) and torch.all(named["sensory_sparsity_mask"] == 1)
    params = {}
    with torch.no_grad():
        for name, p in named.items():
            if name.endswith("sparsity_mask"):
                continue
            shape = tuple(p.shape)
            if name in RANGES:
                lo, hi = RANGES[name]
                v = rng.uniform(lo, hi, size=shape)
            elif name in ("erev", "sensory_erev"):
                # the wiring's ±1 polarities, then perturbed: erev is trainable in ncps.
                v = p.detach().numpy() + rng.uniform(-0.1, 0.1, size=shape)
            elif name in ("input_w", "output_w"):
                v = rng.uniform(0.5, 1.5, size=shape)
            elif name in ("input_b", "output_b"):
                v = rng.uniform(-0.3, 0.3, size=shape)
            else:
                raise SystemExit(f"unexpected ncps parameter {name}")
            v = r6(v)
            p.copy_(torch.from_numpy(v))
            params[name] = {"shape": list(shape), "data": v.reshape(-1).tolist()}
    inputs = r6(rng.normal(0.0, 1.0, size=(STEPS, BATCH, IN)))
    state = torch.zeros(BATCH, UNITS, dtype=torch.float64)
    outputs, states = [], []
    with torch.no_grad():
        for t in range(STEPS):
            out, state = cell(torch.from_numpy(inputs[t]), state, elapsed_time=elapsed_time)
            outputs.append(out.numpy().tolist())
            states.append(state.numpy().tolist())
    return {
        "implicit_param_constraints": implicit,
        "ode_unfolds": unfolds,
        "elapsed_time": elapsed_time,
        "in_features": IN,
        "units": UNITS,
        "motor": MOTOR,
        "params": params,
        "inputs": inputs.tolist(),
        "outputs": outputs,
        "states": states,
    }


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/ncps_ltc.json"
    rng = np.random.default_rng(20240601)
    cases = [
        record(rng, implicit=True, unfolds=6, elapsed_time=1.0),
        record(rng, implicit=False, unfolds=6, elapsed_time=1.0),
        record(rng, implicit=True, unfolds=3, elapsed_time=0.5),
    ]
    doc = {
        "source": f"ncps {importlib.metadata.version('ncps')} LTCCell (torch {torch.__version__}), "
        "FullyConnected wiring, float64, zero initial state; tools/record_ncps.py",
        "cases": cases,
    }
    with open(out, "w") as f:
        json.dump(doc, f, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
