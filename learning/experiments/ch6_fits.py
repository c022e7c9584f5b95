"""Fig. 6.3's trial: one fit of the heteroscedastic model on N trajectories and its one-step accuracy on a fixed
noise-free reference (fig6_3.py draws the figure and the claim rows; the trial lives here so that their edits keep
the cached trials).

N trajectories of T steps from starts drawn uniformly around the start (+-20 m, headings +-0.5 rad) under a fixed
initial policy, observed through eq. 6.11 noise; the model (Algorithm 8, the EM rule by name: ch6_setups.EM_RULES)
is fitted on (o, a) -> o'. Accuracy: the mean-squared error of its one-step mean predictions of the next position
along the reference trajectory from the true dynamics. Each trial also records the EM trace and the condition
number of every output's K_f + K_g.
"""

from __future__ import annotations

import time

import numpy as np

from ..hetero_gp import HeteroscedasticGP
from ..worlds.auv6 import AUV6
from ..worlds.auv6 import START as A_START
from ..worlds.point import GOAL as P_GOAL
from ..worlds.point import START as P_START
from ..worlds.point import PointRobot
from ..worlds.ship import START as S_START
from ..worlds.ship import Ship, tiles
from .ch6_setups import EM_RULES, SETUPS, auv_action

T = 20
K_P, K_D, W_SHIP = 0.05, 0.5, 0.5


def point_policy(o: np.ndarray) -> np.ndarray:
    return np.array([-K_P * (o[0] - P_GOAL[0]) - K_D * o[1], -K_P * (o[2] - P_GOAL[2]) - K_D * o[3]])


def ship_policy(o: np.ndarray) -> np.ndarray:
    return np.array([W_SHIP * tiles(o).sum()])


def auv_policy(o: np.ndarray) -> np.ndarray:
    return auv_action(SETUPS["auv"].theta0, o)


WORLDS = {"point": (PointRobot, point_policy, P_START, (0, 2), [0, 1, 2, 3, 4, 5]),
          "ship": (Ship, ship_policy, S_START, (0, 1), [0, 1, 2, 3, 4]),
          "auv": (AUV6, auv_policy, A_START, (0, 1), SETUPS["auv"].groups)}


def reference(world: str) -> tuple[np.ndarray, np.ndarray]:
    cls, policy, start, _, _ = WORLDS[world]
    return cls(noise=False).rollout(policy, start, T)


def trial(job) -> dict:
    world, n_traj, seed, em = job
    cls, policy, start, pos, groups = WORLDS[world]
    rng = np.random.default_rng(seed)
    env = cls(noise=True)
    X, Y = [], []
    for _ in range(n_traj):
        s0 = start.copy()
        s0[pos[0]] += rng.uniform(-20, 20)
        s0[pos[1]] += rng.uniform(-20, 20)
        if world == "ship":
            s0[2] += rng.uniform(-0.5, 0.5)
        x, y = env.rollout(policy, s0, T, seed=int(rng.integers(1 << 30)))
        X.append(x)
        Y.append(y)
    X, Y = np.concatenate(X), np.concatenate(Y)
    model = HeteroscedasticGP(groups, Y.shape[1], init_length=10.0, init_signal=10.0, init_noise=1.0,
                              em=EM_RULES[em])
    t0 = time.perf_counter()
    diag = model.fit(X, Y)
    fit_s = time.perf_counter() - t0
    Xr, Yr = reference(world)
    mean, _ = model.predict(Xr)
    mse = ((mean[:, list(pos)] - Yr[:, list(pos)]) ** 2).mean(0)
    return {"world": world, "N": n_traj, "seed": seed, "em": em, "mse_x": float(mse[0]), "mse_y": float(mse[1]),
            "em_iterations": diag.em_iterations, "em_converged": diag.converged, "em_trace": list(diag.em_trace),
            "condition": model.condition_numbers(), "fit_s": fit_s}
