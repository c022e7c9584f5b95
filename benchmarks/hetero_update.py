"""One heteroscedastic model update (Algorithm 8) on N = 10 ship trajectories of T = 40 steps and one policy
gradient step (Algorithm 10: 2 d m model rollouts of T steps, batched). The model update is timed warm (the
hyperparameters of the previous update as the start, as Algorithm 9 runs it) and cold. Prints one JSON line.

    python benchmarks/hetero_update.py
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from learning.hetero_gp import EMRule, HeteroscedasticGP  # noqa: E402
from learning.policy_gradient import finite_difference_gradient  # noqa: E402
from learning.worlds.ship import GOAL, START, Ship, tiles  # noqa: E402

N, T, SAMPLES = 10, 40, 10


def batch(rng, w):
    env = Ship()
    parts = []
    for _ in range(N):
        start = START + np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-0.5, 0.5), 0.0])
        parts.append(env.rollout(lambda o: np.array([w @ tiles(o)]), start, T, seed=int(rng.integers(1 << 30))))
    return np.concatenate([x for x, _ in parts]), np.concatenate([y for _, y in parts])


def main() -> None:
    rng = np.random.default_rng(0)
    w = np.full(4, 0.5)
    model = HeteroscedasticGP([0, 1, 2, 3, 4], 4, init_length=10.0, init_signal=10.0, init_noise=1.0,
                              em=EMRule(tol=0.05, max_iter=5))
    X, Y = batch(rng, w)
    t0 = time.perf_counter()
    model.fit(X, Y)
    cold = time.perf_counter() - t0
    X, Y = batch(rng, w)  # Algorithm 9: the next update's fresh trajectories; the hyperparameters start warm
    t0 = time.perf_counter()
    model.fit(X, Y)
    warm = time.perf_counter() - t0
    Xt, Yt = batch(rng, w)  # held out: the warm model must still predict the positions (a fast bad fit is no win)
    mu, var = model.predict(Xt)
    nlpd = float(np.mean(0.5 * np.log(2 * np.pi * var[:, :2]) + 0.5 * (Yt[:, :2] - mu[:, :2]) ** 2 / var[:, :2]))

    def policy(thetas, o):
        return np.array([[th @ tiles(oi)] for th, oi in zip(thetas, o, strict=True)])

    def returns(thetas, r):
        return _position_returns(model, policy, thetas, np.repeat(START[None], len(thetas), 0), r)

    t0 = time.perf_counter()
    finite_difference_gradient(returns, w, 0.05, SAMPLES, rng)
    step = time.perf_counter() - t0
    print(json.dumps({"benchmark": "hetero_update", "model_update_s": round(warm, 2), "policy_step_s": round(step, 2),
                      "world": "ship", "N": N, "T": T, "model_update_cold_s": round(cold, 2),
                      "em_iterations": model.diagnostics.em_iterations, "gradient_samples": SAMPLES,
                      "heldout_position_nlpd": round(nlpd, 3)}))


def _position_returns(model, policy, thetas, o0, rng):
    """Returns of r(o) = -0.1 |p - p_goal|^2 on the position part of the observation."""
    o = np.array(o0, dtype=float)
    total = np.zeros(len(o))
    for _ in range(T):
        a = policy(thetas, o)
        o = model.sample(np.concatenate([o, a], 1), rng)
        d = o[:, :2] - GOAL
        total += -0.1 * (d * d).sum(1)
    return total


if __name__ == "__main__":
    main()
