"""One heteroscedastic model update (Algorithm 8) on N = 10 ship trajectories of T = 40 steps and one policy
gradient step (Algorithm 10: 2 d m model rollouts of T steps, batched). The model update is timed warm (the
hyperparameters of the previous update as the start, as Algorithm 9 runs it) and cold. Prints one JSON line.

The same-run reference: `reference_ms`, one numpy Cholesky factorisation of an (N T) x (N T) positive definite
matrix (the size of the model's own K_f + K_g factors), the best of 5; `model_update_over_reference` and
`policy_step_over_reference` are the update and the step in such factorisations. `cpu` names the machine's CPU.

    python benchmarks/hetero_update.py [--smoke]

`--smoke`: N = 3 trajectories of T = 10 steps, EM capped at 2 iterations, 2 gradient samples.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from reference import cpu_model  # noqa: E402

from learning.hetero_gp import EMRule, HeteroscedasticGP  # noqa: E402
from learning.policy_gradient import finite_difference_gradient  # noqa: E402
from learning.worlds.ship import GOAL, START, Ship, tiles  # noqa: E402

REFERENCE_REPEATS = 5
EM_TOL = 0.05


@dataclass(frozen=True)
class Size:
    n: int  # trajectories per update
    t: int  # steps per trajectory
    samples: int  # gradient samples per parameter (m)
    em_iter: int  # the EM rule's iteration cap


FULL = Size(10, 40, 10, 5)
SMOKE = Size(3, 10, 2, 2)


def batch(rng, w, size: Size):
    env = Ship()
    parts = []
    for _ in range(size.n):
        start = START + np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-0.5, 0.5), 0.0])
        parts.append(env.rollout(lambda o: np.array([w @ tiles(o)]), start, size.t,
                                 seed=int(rng.integers(1 << 30))))
    return np.concatenate([x for x, _ in parts]), np.concatenate([y for _, y in parts])


def cholesky_ms(n: int, rng) -> float:
    """Wall ms of one numpy Cholesky of an n x n positive definite matrix, the best of REFERENCE_REPEATS."""
    a = rng.normal(size=(n, n))
    spd = a @ a.T + n * np.eye(n)
    best = float("inf")
    for _ in range(REFERENCE_REPEATS):
        t0 = time.perf_counter()
        np.linalg.cholesky(spd)
        best = min(best, time.perf_counter() - t0)
    return best * 1000.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true", help="3 short trajectories, 2 EM iterations, 2 samples")
    size = SMOKE if ap.parse_args().smoke else FULL
    rng = np.random.default_rng(0)
    w = np.full(4, 0.5)
    model = HeteroscedasticGP([0, 1, 2, 3, 4], 4, init_length=10.0, init_signal=10.0, init_noise=1.0,
                              em=EMRule(tol=EM_TOL, max_iter=size.em_iter))
    X, Y = batch(rng, w, size)
    t0 = time.perf_counter()
    model.fit(X, Y)
    cold = time.perf_counter() - t0
    X, Y = batch(rng, w, size)  # Algorithm 9: the next update's fresh trajectories; the hyperparameters start warm
    t0 = time.perf_counter()
    model.fit(X, Y)
    warm = time.perf_counter() - t0
    Xt, Yt = batch(rng, w, size)  # held out: the warm model must still predict the positions (a fast bad fit is no win)
    mu, var = model.predict(Xt)
    nlpd = float(np.mean(0.5 * np.log(2 * np.pi * var[:, :2]) + 0.5 * (Yt[:, :2] - mu[:, :2]) ** 2 / var[:, :2]))

    def policy(thetas, o):
        return np.array([[th @ tiles(oi)] for th, oi in zip(thetas, o, strict=True)])

    def returns(thetas, r):
        return _position_returns(model, policy, thetas, np.repeat(START[None], len(thetas), 0), r, size.t)

    t0 = time.perf_counter()
    finite_difference_gradient(returns, w, 0.05, size.samples, rng)
    step = time.perf_counter() - t0
    ref_ms = cholesky_ms(len(X), np.random.default_rng(1))
    print(json.dumps({"benchmark": "hetero_update", "model_update_s": round(warm, 2), "policy_step_s": round(step, 2),
                      "world": "ship", "N": size.n, "T": size.t, "model_update_cold_s": round(cold, 2),
                      "em_iterations": model.diagnostics.em_iterations, "gradient_samples": size.samples,
                      "heldout_position_nlpd": round(nlpd, 3), "reference_ms": round(ref_ms, 4),
                      "model_update_over_reference": round(1000 * warm / ref_ms, 1),
                      "policy_step_over_reference": round(1000 * step / ref_ms, 1), "cpu": cpu_model()}))


def _position_returns(model, policy, thetas, o0, rng, horizon: int):
    """Returns of r(o) = -0.1 |p - p_goal|^2 on the position part of the observation."""
    o = np.array(o0, dtype=float)
    total = np.zeros(len(o))
    for _ in range(horizon):
        a = policy(thetas, o)
        o = model.sample(np.concatenate([o, a], 1), rng)
        d = o[:, :2] - GOAL
        total += -0.1 * (d * d).sum(1)
    return total


if __name__ == "__main__":
    main()
