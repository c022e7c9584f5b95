"""Cost of one transition update + one prediction (microseconds) for SPGP-Sarsa, exact GP-Sarsa and low-rank
GP-Sarsa at history sizes t, m = 50 pseudo inputs, and the time of one SPGP fit at t = 1000. Prints one JSON line.

The prediction is the posterior mean (`predict_mean`, what a greedy action needs). The reference for exact
GP-Sarsa, measured in the same run: `solve_us_t10000`, one scipy `solve_triangular` with a contiguous
Fortran-ordered 10^4 x 10^4 factor (one O(t^2) solve). An exact update + mean is two such solves (the new row of
the factor and the backward solve for alpha), so `exact_over_solve_t10000` should be near 2. `cpu` names the
machine's CPU.

    python benchmarks/gp_sarsa_step.py [--smoke]

`--smoke`: histories of 100 and 300 (the reference at 300), 20 probes, the fit at t = 100 with 5 iterations; the
keys named by a size (`solve_us_t300`, `fit_s_t100_m50`, ...) name the size measured.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from reference import cpu_model  # noqa: E402

from learning.gp_sarsa import GPSarsa, bytes_for  # noqa: E402
from learning.kernels import SEKernel  # noqa: E402
from learning.lowrank_gp_sarsa import LowRankGPSarsa  # noqa: E402
from learning.spgp_sarsa import SPGPSarsa  # noqa: E402
from learning.transition import Transition  # noqa: E402

DIM, M = 4, 50


@dataclass(frozen=True)
class Size:
    histories: tuple[int, ...]  # t: the history sizes measured
    t_ref: int  # exact GP-Sarsa runs at every t up to this, the reference solve at this one
    reps: int  # probe transitions timed per size
    ref_reps: int  # of them, at t_ref, interleaved with the reference solve
    lowrank_max: int  # the longest history the low-rank learner is fed
    fit_t: int  # the SPGP fit's history
    fit_iter: int  # its optimiser's iteration cap


FULL = Size((100, 1000, 10000, 100000), 10000, 200, 20, 20000, 1000, 200)
SMOKE = Size((100, 300), 300, 20, 10, 300, 100, 5)


def stream(n: int, rng) -> list[Transition]:
    out, x = [], rng.normal(size=DIM)
    for _ in range(n):
        xn = 0.95 * x + 0.3 * rng.normal(size=DIM)
        out.append(Transition(x, float(np.sin(x[0]) - 0.1 * x[1] ** 2), xn))
        x = xn
    return out


def per_step_us(learner, trs: list[Transition], q: np.ndarray) -> float:
    t0 = time.perf_counter()
    for tr in trs:
        learner.update(tr)
        learner.predict_mean(q)
    return (time.perf_counter() - t0) / len(trs) * 1e6


def exact_and_solve_us(exact: GPSarsa, trs: list[Transition], q: np.ndarray, rng) -> tuple[float, float]:
    """Exact GP-Sarsa's update + mean and, after each, one solve_triangular with a contiguous Fortran-ordered
    copy of its factor (the reference), interleaved so both see the same load on a shared machine: the means."""
    F = np.asfortranarray(exact.factor())
    step, solve = 0.0, 0.0
    for tr in trs:
        t0 = time.perf_counter()
        exact.update(tr)
        exact.predict_mean(q)
        t1 = time.perf_counter()
        solve_triangular(F, rng.normal(size=len(F)), lower=True, check_finite=False)
        t2 = time.perf_counter()
        step, solve = step + t1 - t0, solve + t2 - t1
    return step / len(trs) * 1e6, solve / len(trs) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true", help="short histories, a few probes, a 5-iteration fit")
    size = SMOKE if ap.parse_args().smoke else FULL
    ref = size.t_ref
    rng = np.random.default_rng(0)
    kern = lambda: SEKernel(list(range(DIM)), np.array([0.0] * DIM + [0.0]))  # noqa: E731
    q = rng.normal(size=(1, DIM))
    probe = stream(size.reps, np.random.default_rng(99))
    out = {"benchmark": "gp_sarsa_step", "m": M, "spgp_us": {}, "exact_us": {}, "lowrank_us": {}}
    Z = rng.normal(size=(M, DIM))
    for t in size.histories:
        history = stream(t, rng)
        spgp = SPGPSarsa(kern(), Z, 0.95, 0.3)
        for tr in history:
            spgp.update(tr)
        out["spgp_us"][str(t)] = round(per_step_us(spgp, probe, q), 1)
        low = LowRankGPSarsa(kern(), DIM, nu=0.1, gamma=0.95, noise_std=0.3)
        for tr in history[:min(t, size.lowrank_max)]:
            low.update(tr)
        out["lowrank_us"][str(t)] = round(per_step_us(low, probe[:50], q), 1)
        if t <= ref:
            exact = GPSarsa(kern(), DIM, 0.95, 0.3, capacity=t + size.reps,
                            memory_cap=bytes_for(t + size.reps, DIM))
            exact.extend(history)
            if t == ref:
                step, solve = exact_and_solve_us(exact, probe[:size.ref_reps], q, rng)
                out["exact_us"][str(t)], out[f"solve_us_t{ref}"] = round(step, 1), round(solve, 1)
            else:
                out["exact_us"][str(t)] = round(per_step_us(exact, probe, q), 1)
            del exact
    spgp = SPGPSarsa(kern(), Z, 0.95, 0.3)
    for tr in stream(size.fit_t, rng):
        spgp.update(tr)
    import torch  # noqa: F401  (imported once per fitting process; not part of a fit's cost)

    t0 = time.perf_counter()
    res = spgp.fit(max_iter=size.fit_iter)
    out[f"fit_s_t{size.fit_t}_m{M}"] = round(time.perf_counter() - t0, 2)
    out["fit_iterations"] = res.iterations
    out["lowrank_dictionary"] = len(low.D)
    out[f"exact_over_spgp_t{ref}"] = round(out["exact_us"][str(ref)] / out["spgp_us"][str(ref)], 1)
    out[f"exact_over_solve_t{ref}"] = round(out["exact_us"][str(ref)] / out[f"solve_us_t{ref}"], 2)
    out["cpu"] = cpu_model()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
