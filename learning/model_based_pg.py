"""Algorithm 9 on a simulated world: collect N trajectories with the current policy, fit the transition model on
them (Algorithm 8, warm-started), estimate the gradient from model rollouts (Algorithm 10) and step the policy.

What a world must give: `reset(seed, start) -> (o, info)`, `step(a) -> (o, r, terminated, truncated, info)`, and
its true `state` (to score the true return; the learner only sees observations). The policy is
`action(theta, o) -> a`. Returns are undiscounted sums of -0.1 |p - p_goal|^2 on the position components `pos`:
from the model's sampled observations for the gradient (6.10), from the true state for the learning curve.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .angles import wrap_array
from .policy_gradient import PolicyGradient


@dataclass
class PGConfig:
    n_traj: int = 10  # N trajectories per policy update
    horizon: int = 20  # T steps per trajectory
    updates: int = 20
    samples: int = 10  # m gradient samples per perturbation
    delta: float = 0.02  # finite-difference perturbation (parameter units)
    step: float = 0.02  # fixed step along the normalised gradient (PolicyGradient(normalize=True))
    max_fit: int = 400  # at most this many of the N T transitions train each model (a random subset): GP cost
    q: float = -0.1
    latent: bool = False  # rollouts advance a latent mean (crn_returns(latent=True); needs a DeltaModel)
    crn: bool = False  # a finite difference's two rollouts share start and noise (common random numbers)


@dataclass
class TrainResult:
    true_returns: list[float] = field(default_factory=list)  # mean true return of each update's N trajectories
    thetas: list[np.ndarray] = field(default_factory=list)  # the policy each update's trajectories ran
    paths: list[np.ndarray] = field(default_factory=list)  # each update's first true trajectory, (T + 1, len(pos))
    model_seconds: list[float] = field(default_factory=list)
    em_iterations: list[int] = field(default_factory=list)  # each fit's EM iterations (0: no EM)
    em_converged: list[bool] = field(default_factory=list)  # each fit stopped by its tolerance, not its cap


class DeltaModel:
    """A transition model that learns the change o' - o (angle components wrapped to (-pi, pi]) with `inner` (a
    HeteroscedasticGP or HomoscedasticGP over (o, a)). Its prior mean is "stays put", which extrapolates sanely off
    the data; its noise is that of two fixes, o and o' (so one fix has half the variance)."""

    def __init__(self, inner, n_obs: int, angle_dims: tuple[int, ...] = ()):
        self.inner, self.n_obs, self.angle_dims = inner, n_obs, list(angle_dims)

    def _wrap(self, D: np.ndarray) -> np.ndarray:
        if self.angle_dims:
            D[:, self.angle_dims] = wrap_array(D[:, self.angle_dims])
        return D

    def fit(self, X: np.ndarray, Y: np.ndarray):
        """The inner model's fit of o' - o; returns its FitDiagnostics."""
        return self.inner.fit(X, self._wrap(np.asarray(Y, float) - X[:, : self.n_obs]))

    @property
    def diagnostics(self):
        return self.inner.diagnostics

    def predict(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, v = self.inner.predict(Xq)
        return self._wrap(Xq[:, : self.n_obs] + m), v

    def sample(self, Xq: np.ndarray, rng: np.random.Generator, z: np.ndarray | None = None) -> np.ndarray:
        """A draw of o'; z (B, n_obs) standard normals to use (common random numbers), else fresh ones."""
        m, v = self.predict(Xq)
        z = rng.standard_normal(m.shape) if z is None else z
        return self._wrap(m + np.sqrt(v) * z)

    def noise_std(self, Xq: np.ndarray) -> np.ndarray:
        return self.inner.noise_std(Xq)


def crn_returns(model, action: Callable, thetas: np.ndarray, o0: np.ndarray, horizon: int, goal: np.ndarray,
                pos: list[int], rng: np.random.Generator, q: float = -0.1, latent: bool = False,
                common: bool = True) -> np.ndarray:
    """batch_returns with common random numbers for finite differences: thetas come as [plus; minus] halves
    (finite_difference_gradient's order) and row i of each half shares its start and its noise, so the
    difference of a pair measures the parameter change, not two noise draws (the model needs `sample(.., z=)`).

    latent=True (a DeltaModel): the learned noise is treated as observation noise, not process noise. A latent
    position advances by the model's mean change and each observation draws one fix's noise (the learned
    two-fix std / sqrt 2) around it. Algorithm 10 as printed feeds each sampled observation back in, so fix noise
    accumulates as a random walk, fastest where the noise is largest; near a goal far from the beacon that alone
    makes approaching the goal look bad.

    common=False: the halves draw independent noise (latent rollouts without common random numbers)."""
    half = len(thetas) // 2
    if 2 * half != len(thetas) or len(o0) != len(thetas):
        raise ValueError("crn_returns needs [plus; minus] halves and one start per rollout")
    o = np.array(o0, dtype=float)
    m = o.copy()
    total = np.zeros(len(o))
    for _ in range(horizon):
        a = np.stack([action(th, oi) for th, oi in zip(thetas, o, strict=True)])
        z = rng.standard_normal((half, o.shape[1]))
        z = np.concatenate([z, z if common else rng.standard_normal(z.shape)])
        x = np.concatenate([o, a], 1)
        if latent:
            mean, _ = model.predict(x)
            m = model._wrap(m + (mean - o))
            std = model.noise_std(np.concatenate([m, a], 1)) / np.sqrt(2.0)
            o = model._wrap(m + std * z)
        else:
            o = model.sample(x, rng, z=z)
        if not np.all(np.isfinite(o)):
            raise FloatingPointError("the model produced a non-finite observation")
        d = o[:, pos] - goal
        total += q * (d * d).sum(1)
    return total


def batch_returns(model, action: Callable, thetas: np.ndarray, o0: np.ndarray, horizon: int, goal: np.ndarray,
                  pos: list[int], rng: np.random.Generator, q: float = -0.1) -> np.ndarray:
    """Undiscounted returns of B model rollouts at once: thetas (B, d), o0 (B, n) -> (B,)."""
    o = np.array(o0, dtype=float)
    total = np.zeros(len(o))
    for _ in range(horizon):
        a = np.stack([action(th, oi) for th, oi in zip(thetas, o, strict=True)])
        o = model.sample(np.concatenate([o, a], 1), rng)
        if not np.all(np.isfinite(o)):
            raise FloatingPointError("the model produced a non-finite observation")
        d = o[:, pos] - goal
        total += q * (d * d).sum(1)
    return total


def train(make_world: Callable, action: Callable, theta0: np.ndarray, model, start: Callable, pos: list[int],
          goal: np.ndarray, cfg: PGConfig, rng: np.random.Generator) -> TrainResult:
    """Algorithm 9. `start(rng) -> state` draws a perturbed start; `model` has fit / sample (warm across fits)."""
    env = make_world()
    pg = PolicyGradient(theta0, step=cfg.step, delta=cfg.delta, samples=cfg.samples, normalize=True)
    out = TrainResult()
    for _ in range(cfg.updates + 1):  # the last pass only scores the final policy
        X, Y, starts, rets = [], [], [], []
        for k in range(cfg.n_traj):
            o, _ = env.reset(seed=int(rng.integers(1 << 31)), start=start(rng))
            starts.append(o)
            path, ret = [env.state[pos].copy()], 0.0
            for _ in range(cfg.horizon):
                a = action(pg.theta, o)
                o2, *_ = env.step(a)
                X.append(np.concatenate([o, a]))
                Y.append(o2)
                o = o2
                path.append(env.state[pos].copy())
                d = env.state[pos] - goal
                ret += cfg.q * float(d @ d)
            rets.append(ret)
            if k == 0:
                out.paths.append(np.array(path))
        out.true_returns.append(float(np.mean(rets)))
        out.thetas.append(pg.theta.copy())
        if len(out.thetas) > cfg.updates:
            break
        X, Y = np.array(X), np.array(Y)
        if len(X) > cfg.max_fit:
            keep = np.sort(rng.choice(len(X), cfg.max_fit, replace=False))
            X, Y = X[keep], Y[keep]
        t0 = time.perf_counter()
        diag = model.fit(X, Y)  # the model carries its EM rule (ch6_setups.Setup.model)
        out.model_seconds.append(time.perf_counter() - t0)
        out.em_iterations.append(int(diag.em_iterations))
        out.em_converged.append(bool(diag.converged))
        o_starts = np.array(starts)

        def returns(thetas, r, o_starts=o_starts):
            if not (cfg.crn or cfg.latent):  # Algorithm 10 as printed
                o0 = o_starts[r.integers(len(o_starts), size=len(thetas))]
                return batch_returns(model, action, thetas, o0, cfg.horizon, goal, pos, r, cfg.q)
            idx = r.integers(len(o_starts), size=len(thetas) // 2)
            if not cfg.crn:
                idx = np.concatenate([idx, r.integers(len(o_starts), size=len(thetas) - len(idx))])
            else:
                idx = np.concatenate([idx, idx])
            return crn_returns(model, action, thetas, o_starts[idx], cfg.horizon, goal, pos, r, cfg.q,
                               latent=cfg.latent, common=cfg.crn)

        pg.update(returns, rng)
    return out
