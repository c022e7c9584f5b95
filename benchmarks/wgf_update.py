"""One WGF proximal update of 16 particles towards 16 bootstrapped target particles, the setting of the CliffWalk
experiments (at most 50 gradient steps, tolerance 1e-8, h = 1): the compiled solver TabularWGF runs
(learning/distributional/prox1d.py, numba: envelope gradient, warm-started potentials) against the autograd solver
(wgf.prox_step) as the reference measured in the same run, at the appendix's temperature 0.25 and at 0.01. Prints
one JSON line.

    python benchmarks/wgf_update.py
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from learning.distributional import prox1d  # noqa: E402
from learning.distributional.wgf import prox_step  # noqa: E402

ATOMS, REPEATS = 16, 10


def _time(solver, eps: float) -> tuple[float, float, list[np.ndarray]]:
    rng = np.random.default_rng(0)
    times, steps, out = [], [], []
    for _ in range(REPEATS):
        z0 = rng.normal(-10.0, 1.0, ATOMS)
        tz = -1.0 + rng.normal(-10.0, 2.0, ATOMS)
        t0 = time.process_time()
        res = solver(z0, tz, h=1.0, eps=eps, lr=0.25, max_steps=50, tol=1e-8)
        times.append(time.process_time() - t0)
        steps.append(res.steps)
        out.append(res.z)
    return 1e3 * float(np.median(times)), float(np.mean(steps)), out


def main() -> None:
    import torch

    torch.set_num_threads(1)
    line = {"benchmark": "wgf_update", "atoms": ATOMS}
    for eps in (0.25, 0.01):
        ms, steps, z_np = _time(prox1d.prox_step, eps)
        ref_ms, ref_steps, z_ag = _time(prox_step, eps)
        gap = max(float(np.abs(a - b).max()) for a, b in zip(z_np, z_ag, strict=True))
        line[f"eps{eps:g}"] = {"update_ms": round(ms, 2), "gradient_steps": steps, "autograd_ms": round(ref_ms, 1),
                               "autograd_steps": ref_steps, "speedup": round(ref_ms / ms, 1), "max_particle_gap": gap}
    print(json.dumps(line))


if __name__ == "__main__":
    main()
