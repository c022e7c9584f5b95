"""The three chapter-6 learning problems as Algorithm 9 runs them: world, policy, initial parameters, starts.

Policies clip to the actuator limits themselves, so the model's inputs are the actions the vehicle applied (a model
trained on unclipped commands would be asked about commands it never saw the effect of).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..hetero_gp import EMRule, HeteroscedasticGP, HomoscedasticGP
from ..worlds import auv6, point, ship


@dataclass
class Setup:
    name: str
    make_world: type
    action: object  # (theta, o) -> a
    theta0: np.ndarray
    pos: list[int]  # position indices in the observation / state
    goal: np.ndarray
    horizon: int
    groups: list[int]  # the model's length-scale groups over (o, a)
    n_obs: int
    spread: float  # starts: uniform +-spread metres about the world's start

    def start(self, rng: np.random.Generator) -> np.ndarray:
        s = self.make_world.START.copy()
        for i in self.pos[:2]:
            s[i] += rng.uniform(-self.spread, self.spread)
        return s

    def model(self, heteroscedastic: bool, em_iter: int):
        """The transition model; the heteroscedastic one stops EM at tol 0.05 or em_iter iterations."""
        if heteroscedastic:
            return HeteroscedasticGP(self.groups, self.n_obs, init_length=10.0, init_signal=10.0, init_noise=1.0,
                                     em=EMRule(tol=0.05, max_iter=em_iter))
        return HomoscedasticGP(self.groups, self.n_obs, init_length=10.0, init_signal=10.0, init_noise=1.0)


def point_action(theta: np.ndarray, o: np.ndarray) -> np.ndarray:
    """a = clip(K (o - o_goal), +-A_MAX), K = theta as 2 x 4."""
    return np.clip(theta.reshape(2, 4) @ (o - point.GOAL), -point.A_MAX, point.A_MAX)


def ship_action(theta: np.ndarray, o: np.ndarray) -> np.ndarray:
    """omega = clip(sum_i w_i phi_i(o), +-15 deg/s) over the four tiles."""
    return np.array([np.clip(theta @ ship.tiles(o), -ship.OMEGA_MAX, ship.OMEGA_MAX)])


def auv_action(theta: np.ndarray, o: np.ndarray) -> np.ndarray:
    return np.clip(auv6.policy_action(theta, o), -auv6.A_LIMITS, auv6.A_LIMITS)


SETUPS = {
    "point": Setup("point", point.PointRobot, point_action, np.array([-0.05, -0.5, 0, 0, 0, 0, -0.05, -0.5]),
                   [0, 2], point.GOAL[[0, 2]], point.HORIZON, [0, 1, 2, 3, 4, 5], 4, 10.0),
    "ship": Setup("ship", ship.Ship, ship_action, np.full(4, 0.5), [0, 1], ship.GOAL, ship.HORIZON,
                  [0, 1, 2, 3, 4], 4, 10.0),
    "auv": Setup("auv", auv6.AUV6, auv_action, np.array([0.02, 0.5, 0.2, 0.5, 0.5, 0.5, 0.5, 0.5]), [0, 1, 2],
                 auv6.GOAL, auv6.HORIZON, [0, 0, 1, 2, 2, 3, 4, 4, 5, 2, 2, 6, 7, 8, 9], 12, 10.0),
}


def pg_trial(job: tuple) -> dict:
    """One Algorithm 9 run: job = (world, heteroscedastic, N, updates, seed, em_iter, samples, max_fit)."""
    from ..model_based_pg import PGConfig, train

    world, het, n_traj, updates, seed, em_iter, samples, max_fit = job
    s = SETUPS[world]
    cfg = PGConfig(n_traj=n_traj, horizon=s.horizon, updates=updates, samples=samples, em_iter=em_iter,
                   max_fit=max_fit)
    res = train(s.make_world, s.action, s.theta0, s.model(het, em_iter), s.start, s.pos, s.goal, cfg,
                np.random.default_rng(seed))
    return {"world": world, "het": het, "N": n_traj, "seed": seed, "returns": res.true_returns,
            "paths": res.paths, "model_s": float(np.mean(res.model_seconds))}
