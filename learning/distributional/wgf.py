"""Wasserstein-gradient-flow fitted Q-iteration (dissertation 3.4-3.6, eq. 3.10-3.11, Algorithms 2, 3 and 11 as
corrected in ERRATA), with the quantile-regression loss as the baseline.

Sinkhorn (Alg. 11, log domain): for 1-D particle sets x (N) and y (M) with weights a, b, cost C_ij = |x_i - y_j|^2
divided *once* by the temperature eps (ERRATA), dual potentials f, g updated by
    g_j = -eps log sum_i exp((f_i - C_ij) / eps + log a_i),  f_i = -eps log sum_j exp((g_j - C_ij) / eps + log b_j),
with eps-scaling (eps from the cost's scale down to the target, several sweeps per temperature) and the value
OT_eps = <f, a> + <g, b>, which tends to W2^2 as eps -> 0. The proximal term uses the debiased Sinkhorn divergence
S(x, y) = OT(x, y) - (OT(x, x) + OT(y, y)) / 2 >= 0, so it does not pull particles towards their mean.
Proximal loss (Alg. 3): L(z) = S(z, z0) + 2 h F(z), F(z) = (1 / 2N) sum_i (Tz^[i] - z^[i])^2 over sorted particles;
each JKO step (3.11) runs gradient steps on L through torch autograd until the loss changes by less than `tol` or
`max_steps`. The entropy of an N-particle measure is infinite, so (3.7) is not computed; F is (ERRATA, Prop. 5).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np


def _torch():
    import torch

    return torch


def sinkhorn(x, y, eps: float = 1e-2, scaling: float = 0.5, sweeps: int = 5):
    """Entropic OT_eps(x, y) between uniform 1-D particle sets, differentiable, log-domain with eps-scaling.
    x (..., N) and y (..., M) torch tensors with the same leading (batch) shape; returns (...)."""
    torch = _torch()
    n, m = x.shape[-1], y.shape[-1]
    la, lb = -math.log(n), -math.log(m)
    C = (x[..., :, None] - y[..., None, :]) ** 2
    f = torch.zeros(x.shape, dtype=x.dtype)
    g = torch.zeros(y.shape, dtype=y.dtype)
    e = max(float(C.detach().max()), eps)
    temps = []
    while e > eps:
        temps.append(e)
        e *= scaling
    temps.append(eps)
    for t in temps:
        for _ in range(sweeps):
            g = -t * torch.logsumexp((f[..., :, None] - C) / t + la, dim=-2)
            f = -t * torch.logsumexp((g[..., None, :] - C) / t + lb, dim=-1)
    return f.mean(-1) + g.mean(-1)


def sinkhorn_divergence(x, y, eps: float = 1e-2, scaling: float = 0.5, sweeps: int = 5):
    """S(x, y) = OT(x, y) - (OT(x, x) + OT(y, y)) / 2: zero at x = y, non-negative."""
    return sinkhorn(x, y, eps, scaling, sweeps) - 0.5 * (sinkhorn(x, x, eps, scaling, sweeps)
                                                         + sinkhorn(y, y, eps, scaling, sweeps))


def sinkhorn_plans(x: np.ndarray, y: np.ndarray, eps: float, scaling: float = 0.5, sweeps: int = 5) -> np.ndarray:
    """The entropic plans P (B, N, M) between uniform particle sets x (B, N) and y (B, M), numpy, with the same
    log-domain epsilon-scaling as `sinkhorn` (from the batch's cost scale down to eps)."""
    n, m = x.shape[-1], y.shape[-1]
    la, lb = -math.log(n), -math.log(m)
    C = (x[..., :, None] - y[..., None, :]) ** 2
    f, g = np.zeros(x.shape), np.zeros(y.shape)
    e, temps = max(float(C.max()), eps), []
    while e > eps:
        temps.append(e)
        e *= scaling
    for t in temps + [eps]:
        for _ in range(sweeps):
            M = (f[..., :, None] - C) / t + la
            mx = M.max(-2, keepdims=True)
            g = -t * (mx[..., 0, :] + np.log(np.exp(M - mx).sum(-2)))
            M = (g[..., None, :] - C) / t + lb
            mx = M.max(-1, keepdims=True)
            f = -t * (mx[..., 0] + np.log(np.exp(M - mx).sum(-1)))
    return np.exp((f[..., :, None] + g[..., None, :] - C) / eps + la + lb)


def envelope_divergence(x, y, eps: float, scaling: float = 0.5, sweeps: int = 5):
    """A surrogate of the Sinkhorn divergence S(x, y) for gradient steps in x (torch, batched (B, N)): with the
    plans P (x to y) and Q (x to itself) solved without autograd (sinkhorn_plans), <P, C(x, y)> - <Q, C(x, x)> / 2
    has the gradient of S in x at the solved potentials (Danskin's envelope theorem: d OT / d x_i =
    2 sum_j P_ij (x_i - y_j)), so no graph runs through the Sinkhorn iterations. Its value is not S (the entropy
    terms and OT(y, y) are left out): use it to step, not to report."""
    torch = _torch()
    xn, yn = x.detach().numpy(), y.detach().numpy()
    P = torch.from_numpy(sinkhorn_plans(xn, yn, eps, scaling, sweeps))
    Q = torch.from_numpy(sinkhorn_plans(xn, xn, eps, scaling, sweeps))
    cxy = ((x[..., :, None] - y[..., None, :]) ** 2 * P).sum((-2, -1))
    cxx = ((x[..., :, None] - x[..., None, :]) ** 2 * Q).sum((-2, -1))
    return cxy - 0.5 * cxx


def exact_w2_squared(x: np.ndarray, y: np.ndarray) -> float:
    """W2^2 between two equal-size uniform 1-D particle sets: the mean squared gap of the sorted samples."""
    return float(np.mean((np.sort(x) - np.sort(y)) ** 2))


def potential(z, tz):
    """F(z) = (1 / 2N) sum_i (Tz^[i] - z^[i])^2 over the sorted particles (Alg. 3 line 2); batched over leading
    dimensions."""
    torch = _torch()
    return 0.5 * torch.mean((torch.sort(tz, dim=-1)[0] - torch.sort(z, dim=-1)[0]) ** 2, dim=-1)


def proximal_loss(z, z0, tz, h: float, eps: float):
    """Algorithm 3: S(z, z0) + 2 h F(z)."""
    return sinkhorn_divergence(z, z0, eps) + 2.0 * h * potential(z, tz)


@dataclass
class ProxResult:
    z: np.ndarray
    losses: list[float]  # the proximal loss before each gradient step and after the last
    steps: int


def prox_step(z0: np.ndarray, tz: np.ndarray, h: float = 1.0, eps: float = 1e-2, lr: float = 0.2,
              max_steps: int = 50, tol: float = 1e-8) -> ProxResult:
    """One JKO step (3.11) from the particles z0 towards the target particles tz, by gradient descent (per-particle
    step lr; 1.0 diverges at h = 1). A step that makes the loss non-finite is undone and ends the solve."""
    torch = _torch()
    z0t = torch.as_tensor(np.asarray(z0, float))
    tzt = torch.as_tensor(np.asarray(tz, float))
    if not (torch.isfinite(z0t).all() and torch.isfinite(tzt).all()):
        raise ValueError("particles must be finite")
    z = z0t.clone().requires_grad_(True)
    losses: list[float] = []
    steps = 0
    grad = torch.zeros_like(z)
    while steps < max_steps:
        steps += 1
        loss = proximal_loss(z, z0t, tzt, h, eps)
        if not torch.isfinite(loss):
            with torch.no_grad():
                z += lr * len(z0) * grad  # undo the step that broke it
            break
        losses.append(float(loss.detach()))
        (grad,) = torch.autograd.grad(loss, z)
        with torch.no_grad():
            z -= lr * len(z0) * grad  # per-particle step: the loss averages over particles
        if len(losses) > 1 and abs(losses[-2] - losses[-1]) < tol:
            break
    losses.append(float(proximal_loss(z.detach(), z0t, tzt, h, eps)))
    return ProxResult(z.detach().numpy().copy(), losses, steps)


def qr_step(z: np.ndarray, tz: np.ndarray, tau: np.ndarray, alpha: float) -> np.ndarray:
    """The baseline: one quantile-regression descent step of each particle towards the target sample."""
    return z + alpha * (tau - (np.asarray(tz)[None, :] < z[:, None]).mean(1))


class TabularWGF:
    """Algorithm 2 with tabular particles z(s, a) (N each), target a* greedy on the mean (line 4). Each update is
    one proximal step (3.11) solved by prox1d.py (compiled: the same loss as prox_step, warm-started Sinkhorn
    potentials and their envelope gradient), annealing the temperature from eps_start (None: the cost's scale)
    down to eps by the factor `scaling`."""

    def __init__(self, n_states: int, n_actions: int, n: int = 16, gamma: float = 1.0, h: float = 1.0,
                 eps: float = 1e-2, lr: float = 0.2, max_steps: int = 50, tol: float = 1e-8, init: float = 0.0,
                 spread: float = 1e-3, seed: int = 0, eps_start: float | None = None, scaling: float = 0.5):
        rng = np.random.default_rng(seed)
        self.z = init + spread * rng.standard_normal((n_states, n_actions, n))  # distinct particles
        self.gamma, self.h, self.eps, self.lr, self.max_steps, self.tol = gamma, h, eps, lr, max_steps, tol
        self.eps_start, self.scaling = eps_start, scaling

    def atoms(self, s: int) -> np.ndarray:
        return self.z[s]

    def save(self, path: str) -> None:
        from ..persistence import save_npz

        save_npz(path, "tabular_wgf", {"gamma": self.gamma, "h": self.h, "eps": self.eps, "lr": self.lr,
                                       "max_steps": self.max_steps, "tol": self.tol, "eps_start": self.eps_start,
                                       "scaling": self.scaling}, z=self.z)

    @classmethod
    def load(cls, path: str) -> TabularWGF:
        from ..persistence import load_npz

        meta, arr = load_npz(path, "tabular_wgf")
        ns, na, n = arr["z"].shape
        q = cls(ns, na, n, meta["gamma"], meta["h"], meta["eps"], meta["lr"], meta["max_steps"], meta["tol"],
                eps_start=meta.get("eps_start"), scaling=meta.get("scaling", 0.5))
        q.z = arr["z"]
        return q

    def update(self, s: int, a: int, r: float, s2: int, done: bool) -> ProxResult:
        from .prox1d import prox_step as prox_step_np

        if done:
            tz = np.full(self.z.shape[2], float(r))
        else:
            a_star = int(np.argmax(self.z[s2].mean(1)))
            tz = r + self.gamma * self.z[s2, a_star]
        res = prox_step_np(self.z[s, a], tz, self.h, self.eps, self.lr, self.max_steps, self.tol,
                           eps_start=self.eps_start, scaling=self.scaling)
        self.z[s, a] = res.z
        return res


class TabularQR:
    """The quantile-regression baseline with the same interface (tau_i midpoints, one step per update)."""

    def __init__(self, n_states: int, n_actions: int, n: int = 16, gamma: float = 1.0, alpha: float = 0.1,
                 init: float = 0.0, spread: float = 0.0, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.z = init + spread * rng.standard_normal((n_states, n_actions, n))
        self.tau = (2.0 * np.arange(n) + 1.0) / (2.0 * n)
        self.gamma, self.alpha = gamma, alpha

    def atoms(self, s: int) -> np.ndarray:
        return self.z[s]

    def save(self, path: str) -> None:
        from ..persistence import save_npz

        save_npz(path, "tabular_qr", {"gamma": self.gamma, "alpha": self.alpha}, z=self.z)

    @classmethod
    def load(cls, path: str) -> TabularQR:
        from ..persistence import load_npz

        meta, arr = load_npz(path, "tabular_qr")
        ns, na, n = arr["z"].shape
        q = cls(ns, na, n, meta["gamma"], meta["alpha"])
        q.z = arr["z"]
        return q

    def update(self, s: int, a: int, r: float, s2: int, done: bool) -> None:
        tz = np.full(self.z.shape[2], float(r)) if done else \
            r + self.gamma * self.z[s2, int(np.argmax(self.z[s2].mean(1)))]
        self.z[s, a] = qr_step(self.z[s, a], tz, self.tau, self.alpha)


NETWORK_SCALING, NETWORK_SWEEPS = 0.3, 3  # the network's Sinkhorn schedule per minibatch update


class NetworkDistributional:
    """Particles from a two-layer, 256-unit network: obs -> (n_actions, N), trained on replayed minibatches either
    with the WGF proximal loss (`inner` Adam steps on S(z_theta, z_0) + 2 h F(z_theta), z_0 the network's output
    before the update: a JKO step in parameter space) or with the quantile-regression loss (the baseline).
    Targets r + gamma z_target(s', a*), a* greedy on the mean, from a target network copied every `sync` updates."""

    def __init__(self, obs_dim: int, n_actions: int, n: int = 16, loss: str = "wgf", gamma: float = 0.99,
                 lr: float = 1e-3, h: float = 1.0, eps: float = 0.5, inner: int = 2, sync: int = 200, seed: int = 0):
        """eps is in squared return units: returns here reach tens, and a coarser schedule (scaling 0.3, 3 sweeps
        per temperature) keeps a minibatch update cheap. The proximal term steps by its envelope gradient
        (envelope_divergence: the plans solved in numpy, no autograd graph through the Sinkhorn iterations)."""
        torch = _torch()
        if loss not in ("wgf", "qr"):
            raise ValueError("loss must be wgf or qr")
        torch.manual_seed(seed)
        self.net = torch.nn.Sequential(torch.nn.Linear(obs_dim, 256), torch.nn.ReLU(), torch.nn.Linear(256, 256),
                                       torch.nn.ReLU(), torch.nn.Linear(256, n_actions * n))
        self.target = copy.deepcopy(self.net)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=lr)
        self.n, self.n_actions, self.loss, self.gamma = n, n_actions, loss, gamma
        self.h, self.eps, self.inner, self.sync = h, eps, inner, sync
        self.tau = torch.tensor((2.0 * np.arange(n) + 1.0) / (2.0 * n), dtype=torch.float32)
        self.updates = 0

    def save(self, path: str) -> None:
        """The network's and the target network's weights as arrays (npz + JSON, no pickle)."""
        from ..persistence import save_npz

        arrays = {f"net.{k}": v.numpy() for k, v in self.net.state_dict().items()}
        arrays.update({f"target.{k}": v.numpy() for k, v in self.target.state_dict().items()})
        save_npz(path, "network_distributional", {
            "obs_dim": self.net[0].in_features, "n_actions": self.n_actions, "n": self.n, "loss": self.loss,
            "gamma": self.gamma, "h": self.h, "eps": self.eps, "inner": self.inner, "sync": self.sync,
            "updates": self.updates}, **arrays)

    @classmethod
    def load(cls, path: str) -> NetworkDistributional:
        torch = _torch()
        from ..persistence import load_npz

        meta, arr = load_npz(path, "network_distributional")
        q = cls(meta["obs_dim"], meta["n_actions"], meta["n"], meta["loss"], meta["gamma"], h=meta["h"],
                eps=meta["eps"], inner=meta["inner"], sync=meta["sync"])
        for which, net in (("net", q.net), ("target", q.target)):
            net.load_state_dict({k[len(which) + 1:]: torch.from_numpy(v) for k, v in arr.items()
                                 if k.startswith(which + ".")})
        q.updates = meta["updates"]
        return q

    def atoms(self, obs: np.ndarray) -> np.ndarray:
        torch = _torch()
        with torch.no_grad():
            return self.net(torch.as_tensor(obs, dtype=torch.float32)[None]).reshape(self.n_actions, self.n).numpy()

    def update(self, s, a, r, s2, done) -> float:
        """One update on a minibatch (arrays of B transitions); returns the last loss (for WGF the envelope
        surrogate's value, which steps like the proximal loss but is not its value)."""
        torch = _torch()
        s, s2 = torch.as_tensor(s, dtype=torch.float32), torch.as_tensor(s2, dtype=torch.float32)
        a = torch.as_tensor(a, dtype=torch.long)
        r, done = torch.as_tensor(r, dtype=torch.float32), torch.as_tensor(done, dtype=torch.float32)
        B = len(a)
        with torch.no_grad():
            zt = self.target(s2).reshape(B, self.n_actions, self.n)
            a_star = zt.mean(2).argmax(1)
            tz = r[:, None] + self.gamma * (1.0 - done[:, None]) * zt[torch.arange(B), a_star]
            z0 = self.net(s).reshape(B, self.n_actions, self.n)[torch.arange(B), a].double()
        steps = self.inner if self.loss == "wgf" else 1
        for _ in range(steps):
            z = self.net(s).reshape(B, self.n_actions, self.n)[torch.arange(B), a]
            if self.loss == "wgf":
                zd = z.double()
                loss = (envelope_divergence(zd, z0, self.eps, NETWORK_SCALING, NETWORK_SWEEPS)
                        + 2.0 * self.h * potential(zd, tz.double())).mean()
            else:  # quantile regression (pinball) loss, mean over targets and batch, sum over atoms
                u = tz[:, None, :] - z[:, :, None]
                loss = (u * (self.tau[None, :, None] - (u < 0).float())).mean(2).sum(1).mean()
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
        self.updates += 1
        if self.updates % self.sync == 0:
            self.target.load_state_dict(self.net.state_dict())
        return float(loss.detach())
