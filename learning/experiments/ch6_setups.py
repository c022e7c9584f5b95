"""The three chapter-6 learning problems as Algorithm 9 runs them: world, policy, initial parameters, starts; the
two variants every chapter-6 table shows; the EM rules.

Policies clip to the actuator limits themselves, so the model's inputs are the actions the vehicle applied (a model
trained on unclipped commands would be asked about commands it never saw the effect of).

Variants (`VARIANTS`): "printed" is Algorithms 8-10 as printed: the GP models o' itself (zero prior mean), each
sampled observation is fed back into the rollout, and the two rollouts of a finite difference draw independent
noise. "fixes" adds what the vehicle task (autonomy/tasks/learn_hetero_pg.py, ERRATA) needed: the model learns
o' - o (learning/model_based_pg.DeltaModel: its prior mean is "stays put"), the commands' length scales are held
above half their actuator limit (`COMMAND_MIN_LENGTH`: a shorter one lets the GP tell trajectories apart by their
commands), rollouts advance a latent mean and draw one fix's noise per step (Alg. 10 as printed makes the fixes a
random walk), and the two rollouts of a pair share their start and noise (common random numbers). The vehicle
task's fifth fix, transitions spanning 5 ticks, is for its 1 Hz USBL and has no counterpart here.

EM rules (`EM_RULES`): "seed" is section 6.4's (1e-4 in the Euclidean norm of the hyperparameters, or 1,000
iterations), the experiments' default; "fast" is murk's earlier one (max-norm 0.05 on the log-parameters and the
log-variance targets, or 5 iterations), an option shown beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..hetero_gp import EMRule, HeteroscedasticGP, HomoscedasticGP
from ..model_based_pg import DeltaModel
from ..worlds import auv6, point, ship

COMMAND_MIN_LENGTH = 0.5  # x the actuator limit: the commands' length-scale floor in the "fixes" variant


@dataclass(frozen=True)
class Variant:
    name: str
    delta: bool  # the model learns o' - o (DeltaModel)
    bound_commands: bool  # command length scales >= COMMAND_MIN_LENGTH x the limit
    latent: bool  # rollouts advance a latent mean, one fix's noise per observation
    crn: bool  # a finite difference's two rollouts share start and noise


VARIANTS = {"printed": Variant("printed", False, False, False, False),
            "fixes": Variant("fixes", True, True, True, True)}
EM_RULES = {"seed": EMRule.seed(), "fast": EMRule(tol=0.05, max_iter=5),
            "quick": EMRule(tol=0.05, max_iter=1, start_iter=15)}  # quick: the --quick smoke tests only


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
    command_groups: dict[int, float]  # length-scale group of each command -> its actuator limit
    angle_dims: tuple[int, ...]  # observation components that are angles (the delta model wraps them)

    def start(self, rng: np.random.Generator) -> np.ndarray:
        s = self.make_world.START.copy()
        for i in self.pos[:2]:
            s[i] += rng.uniform(-self.spread, self.spread)
        return s

    def min_length(self, variant: Variant) -> list[float | None] | None:
        if not variant.bound_commands:
            return None
        return [COMMAND_MIN_LENGTH * self.command_groups[g] if g in self.command_groups else None
                for g in range(max(self.groups) + 1)]

    def model(self, heteroscedastic: bool, em: EMRule, variant: Variant = VARIANTS["printed"]):
        """The transition model; the heteroscedastic one stops EM by `em`; wrapped in a DeltaModel for the fixes."""
        common = {"init_length": 10.0, "init_signal": 10.0, "init_noise": 1.0, "min_length": self.min_length(variant)}
        if heteroscedastic:
            inner = HeteroscedasticGP(self.groups, self.n_obs, em=em, **common)
        else:
            inner = HomoscedasticGP(self.groups, self.n_obs, **common)
        return DeltaModel(inner, self.n_obs, self.angle_dims) if variant.delta else inner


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
                   [0, 2], point.GOAL[[0, 2]], point.HORIZON, [0, 1, 2, 3, 4, 5], 4, 10.0,
                   {4: point.A_MAX, 5: point.A_MAX}, ()),
    "ship": Setup("ship", ship.Ship, ship_action, np.full(4, 0.5), [0, 1], ship.GOAL, ship.HORIZON,
                  [0, 1, 2, 3, 4], 4, 10.0, {4: ship.OMEGA_MAX}, (2,)),
    "auv": Setup("auv", auv6.AUV6, auv_action, np.array([0.02, 0.5, 0.2, 0.5, 0.5, 0.5, 0.5, 0.5]), [0, 1, 2],
                 auv6.GOAL, auv6.HORIZON, [0, 0, 1, 2, 2, 3, 4, 4, 5, 2, 2, 6, 7, 8, 9], 12, 10.0,
                 {7: auv6.A_LIMITS[0], 8: auv6.A_LIMITS[1], 9: auv6.A_LIMITS[2]}, (3, 4, 5)),
}


def pg_trial(job: tuple) -> dict:
    """One Algorithm 9 run: job = (world, heteroscedastic, N, updates, seed, em rule, samples, max_fit, variant),
    the EM rule and the variant by name (EM_RULES, VARIANTS)."""
    from ..model_based_pg import PGConfig, train

    world, het, n_traj, updates, seed, em_rule, samples, max_fit, variant = job
    s, v = SETUPS[world], VARIANTS[variant]
    cfg = PGConfig(n_traj=n_traj, horizon=s.horizon, updates=updates, samples=samples, max_fit=max_fit,
                   latent=v.latent, crn=v.crn)
    res = train(s.make_world, s.action, s.theta0, s.model(het, EM_RULES[em_rule], v), s.start, s.pos, s.goal, cfg,
                np.random.default_rng(seed))
    return {"world": world, "het": het, "N": n_traj, "seed": seed, "em": em_rule, "variant": variant,
            "returns": res.true_returns, "paths": res.paths, "model_s": float(np.mean(res.model_seconds)),
            "em_iterations": res.em_iterations, "em_converged": res.em_converged}
