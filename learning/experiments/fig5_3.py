"""Fig. 5.3: how much experience low-rank GP-Sarsa retains as a function of its ALD threshold nu.

Trajectories from Mountain Car under a random policy (features x, x_dot and the one-hot action) and from a 1-D
random walk whose rewards are prior draws; for each nu on a log grid, the percentage of tested inputs that joined
the dictionary. The seed claims the adjustable range is limited to extreme retention or rejection. Test: at each
nu of the grid (1e-6 to 1, signal variance 1), the 95% t interval of the mean retention over the trajectories;
a grid point is intermediate if its interval lies within (10%, 90%), extreme if outside [10%, 90%], else open.
The claim holds if fewer than a third of the grid points could be intermediate (intermediate + open < 1/3), does
not hold if a third or more are intermediate, else not separated.
"""

from __future__ import annotations

import numpy as np

from ..kernels import Featurizer, SEKernel
from ..lowrank_gp_sarsa import LowRankGPSarsa
from ..transition import Transition
from ..worlds.mountain_car import MountainCar

NUS = np.logspace(-6, 0, 13)


def mc_trajectory(seed: int, steps: int) -> list[Transition]:
    env, rng = MountainCar(max_steps=steps), np.random.default_rng(seed)
    feat = Featurizer(2, n_actions=3)
    s, _ = env.reset(seed=seed)
    a = int(rng.integers(3))
    out = []
    for _ in range(steps):
        s2, r, done, trunc, _ = env.step(a)
        a2 = int(rng.integers(3))
        out.append(Transition(feat(s, a), r, feat(s2, a2), terminal=done))
        if done or trunc:
            break
        s, a = s2, a2
    return out


def prior_trajectory(seed: int, steps: int) -> list[Transition]:
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(0.0, 0.3, steps + 1))[:, None]
    k = SEKernel([0], np.array([0.0, 0.0]))
    q = np.linalg.cholesky(k(x, x) + 1e-8 * np.eye(len(x))) @ rng.normal(size=len(x))
    return [Transition(x[i], float(q[i] - 0.9 * q[i + 1] + 0.1 * rng.normal()), x[i + 1]) for i in range(steps)]


def retention(job) -> dict:
    kind, seed, steps = job
    if kind == "mountain_car":
        trs, kern = mc_trajectory(seed, steps), SEKernel([0, 1, 2, 2, 2], np.log([0.2, 0.015, 1.0, 1.0]))
        dim = 5
    else:
        trs, kern, dim = prior_trajectory(seed, steps), SEKernel([0], np.array([0.0, 0.0])), 1
    out = []
    for nu in NUS:
        low = LowRankGPSarsa(kern, dim, nu=float(nu), gamma=0.9, noise_std=0.1)
        for tr in trs:
            low.update(tr)
        out.append(100.0 * low.retention)
    return {"kind": kind, "seed": seed, "retained": out}


def main(argv: list[str] | None = None) -> list:
    """The figure: its sweep, claim table and drawing (figures/fig5_3.py, outside this trial's code hash)."""
    from .figures import fig5_3 as figure

    return figure.main(argv)


if __name__ == "__main__":
    main()
