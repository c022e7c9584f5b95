"""One WGF proximal update of 16 particles towards 16 bootstrapped target particles, the setting of the CliffWalk
experiments (at most 50 gradient steps, tolerance 1e-8, h = 1): the compiled solver TabularWGF runs
(learning/distributional/prox1d.py, numba: envelope gradient, warm-started potentials) against the autograd solver
(wgf.prox_step) as the reference measured in the same run (`speedup` = autograd_ms / update_ms), at the appendix's
temperature 0.25 and at 0.01. `cpu` names the machine's CPU. Prints one JSON line.

    python benchmarks/wgf_update.py [--smoke]

Each solver's timed updates follow one untimed one (the compiled solver's compile, or the load of its cache).
`--smoke`: 1 update per solver and temperature instead of 10.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from reference import cpu_model  # noqa: E402

from learning.distributional import prox1d  # noqa: E402
from learning.distributional.wgf import prox_step  # noqa: E402

ATOMS = 16
REPEATS, SMOKE_REPEATS = 10, 1  # updates timed per solver and temperature (the median)


def _time(solver, eps: float, repeats: int) -> tuple[float, float, list[np.ndarray]]:
    rng = np.random.default_rng(0)
    warm = np.random.default_rng(1).normal(-10.0, 1.0, ATOMS)  # one untimed update: the compile, or the cache's load
    solver(warm, warm - 1.0, h=1.0, eps=eps, lr=0.25, max_steps=50, tol=1e-8)
    times, steps, out = [], [], []
    for _ in range(repeats):
        z0 = rng.normal(-10.0, 1.0, ATOMS)
        tz = -1.0 + rng.normal(-10.0, 2.0, ATOMS)
        t0 = time.process_time()
        res = solver(z0, tz, h=1.0, eps=eps, lr=0.25, max_steps=50, tol=1e-8)
        times.append(time.process_time() - t0)
        steps.append(res.steps)
        out.append(res.z)
    return 1e3 * float(np.median(times)), float(np.mean(steps)), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true", help="one timed update per solver and temperature")
    repeats = SMOKE_REPEATS if ap.parse_args().smoke else REPEATS
    import torch

    torch.set_num_threads(1)
    line = {"benchmark": "wgf_update", "atoms": ATOMS}
    for eps in (0.25, 0.01):
        ms, steps, z_np = _time(prox1d.prox_step, eps, repeats)
        ref_ms, ref_steps, z_ag = _time(prox_step, eps, repeats)
        gap = max(float(np.abs(a - b).max()) for a, b in zip(z_np, z_ag, strict=True))
        line[f"eps{eps:g}"] = {"update_ms": round(ms, 2), "gradient_steps": steps, "autograd_ms": round(ref_ms, 1),
                               "autograd_steps": ref_steps, "speedup": round(ref_ms / ms, 1), "max_particle_gap": gap}
    line["cpu"] = cpu_model()
    print(json.dumps(line))


if __name__ == "__main__":
    main()
