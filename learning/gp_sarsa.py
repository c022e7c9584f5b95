"""Exact GP-Sarsa (dissertation section 5.2, eq. 5.3-5.5; Engel et al. 2005).

Rewards are observed through the temporal-difference model r = Gamma q + eps (5.3), eps ~ N(0, sigma^2 I) i.i.d.,
q ~ GP(0, k). Transition i contributes the row (1, -gamma_i) of Gamma on (Q(x_i), Q(x'_i)), with gamma_i = 0 for
a terminal transition (no bootstrap), and a new episode is simply a new chain of transitions. Hence

    [K_rr]_ij = k(x_i, x_j) - g_j k(x_i, x'_j) - g_i k(x'_i, x_j) + g_i g_j k(x'_i, x'_j),

and the posterior mean and variance of Q at a query x are (5.4, 5.5)

    mean = k_r*' (K_rr + sigma^2 I)^-1 r,   var = k(x, x) - k_r*' (K_rr + sigma^2 I)^-1 k_r*,
    [k_r*]_i = k(x_i, x) - g_i k(x'_i, x).

The Cholesky factor of K_rr + sigma^2 I grows by one row per transition (O(t^2)); alpha = C^-1 r is refreshed by
two triangular solves. Meant for up to ~1e4 transitions (memory O(t^2)).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from .kernels import SEKernel
from .persistence import load_npz, save_npz
from .transition import Transition

JITTER = 1e-9
KIND = "gp_sarsa"  # the learner file's kind


class GPSarsa:
    def __init__(self, kernel: SEKernel, dim: int, gamma: float = 0.99, noise_std: float = 0.1,
                 capacity: int = 256):
        if not 0.0 <= gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        self.kernel, self.dim, self.gamma = kernel, dim, gamma
        self.noise_var = float(noise_std) ** 2
        self.t = 0
        self._cap = capacity
        self.X = np.zeros((capacity, dim))
        self.Xn = np.zeros((capacity, dim))
        self.g = np.zeros(capacity)
        self.r = np.zeros(capacity)
        self.L = np.zeros((capacity, capacity))
        self.alpha = np.zeros(0)

    def _grow(self) -> None:
        cap = 2 * self._cap
        for name in ("X", "Xn"):
            old = getattr(self, name)
            new = np.zeros((cap, self.dim))
            new[: self.t] = old[: self.t]
            setattr(self, name, new)
        for name in ("g", "r"):
            old = getattr(self, name)
            new = np.zeros(cap)
            new[: self.t] = old[: self.t]
            setattr(self, name, new)
        L = np.zeros((cap, cap))
        L[: self.t, : self.t] = self.L[: self.t, : self.t]
        self.L, self._cap = L, cap

    def _k_r(self, x: np.ndarray, xn: np.ndarray, gam: float) -> np.ndarray:
        """[K_rr]_{new, j} for the stored transitions j < t."""
        t, k = self.t, self.kernel
        X, Xn, g = self.X[:t], self.Xn[:t], self.g[:t]
        xs, xns = x[None, :], xn[None, :]
        return (k(X, xs)[:, 0] - g * k(Xn, xs)[:, 0] - gam * k(X, xns)[:, 0] + gam * g * k(Xn, xns)[:, 0])

    def update(self, tr: Transition) -> None:
        tr.check(self.dim)
        gam = 0.0 if tr.terminal else self.gamma
        if self.t == self._cap:
            self._grow()
        t, k = self.t, self.kernel
        x, xn = tr.x[None, :], tr.x_next[None, :]
        c_tt = float(k(x, x)[0, 0] - 2 * gam * k(x, xn)[0, 0] + gam * gam * k(xn, xn)[0, 0])
        c_tt += self.noise_var + JITTER * k.signal_var
        if t:
            c = self._k_r(tr.x, tr.x_next, gam)
            l_row = solve_triangular(self.L[:t, :t], c, lower=True, check_finite=False)
            d = c_tt - float(l_row @ l_row)
        else:
            l_row, d = np.zeros(0), c_tt
        if not d > 0:
            raise FloatingPointError("GP-Sarsa covariance lost positive definiteness (raise the noise or jitter)")
        self.L[t, :t] = l_row
        self.L[t, t] = np.sqrt(d)
        self.X[t], self.Xn[t], self.g[t], self.r[t] = tr.x, tr.x_next, gam, tr.r
        self.t = t + 1
        Lt = self.L[: self.t, : self.t]
        self.alpha = solve_triangular(Lt, solve_triangular(Lt, self.r[: self.t], lower=True, check_finite=False),
                                      lower=True, trans="T", check_finite=False)

    def extend(self, transitions: list[Transition]) -> None:
        """Take many transitions at once: one Cholesky of the whole K_rr + sigma^2 I (O(t^3), BLAS 3) instead of
        t row appends; the result equals repeated `update` up to round-off."""
        if self.t:
            for tr in transitions:
                self.update(tr)
            return
        for tr in transitions:
            tr.check(self.dim)
        n = len(transitions)
        while self._cap < n:
            self._grow()
        X = np.stack([tr.x for tr in transitions])
        Xn = np.stack([tr.x_next for tr in transitions])
        g = np.array([0.0 if tr.terminal else self.gamma for tr in transitions])
        k = self.kernel
        C = k(X, X) - g[None, :] * k(X, Xn) - g[:, None] * k(Xn, X) + np.outer(g, g) * k(Xn, Xn)
        C[np.diag_indices(n)] += self.noise_var + JITTER * k.signal_var
        self.L[:n, :n] = np.linalg.cholesky(C)
        self.X[:n], self.Xn[:n], self.g[:n] = X, Xn, g
        self.r[:n] = [tr.r for tr in transitions]
        self.t = n
        Lt = self.L[:n, :n]
        self.alpha = solve_triangular(Lt, solve_triangular(Lt, self.r[:n], lower=True, check_finite=False),
                                      lower=True, trans="T", check_finite=False)

    def predict(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance of Q at query features Xq (n, d)."""
        Xq = np.atleast_2d(np.asarray(Xq, dtype=float))
        prior = self.kernel.diag(Xq)
        if self.t == 0:
            return np.zeros(len(Xq)), prior
        t = self.t
        Kr = self.kernel(self.X[:t], Xq) - self.g[:t, None] * self.kernel(self.Xn[:t], Xq)  # (t, n)
        mean = Kr.T @ self.alpha
        V = solve_triangular(self.L[:t, :t], Kr, lower=True, check_finite=False)
        return mean, prior - (V * V).sum(0)

    # ------------------------------------------------------------------ the learner interface
    def hyperparameters(self) -> dict[str, np.ndarray | float]:
        return {"log_params": self.kernel.log_params.copy(), "noise_std": float(np.sqrt(self.noise_var))}

    def set_hyperparameters(self, log_params: np.ndarray | None = None, noise_std: float | None = None) -> None:
        """New kernel parameters or noise; the factor is rebuilt from the stored transitions (O(t^3))."""
        if log_params is not None:
            self.kernel.log_params = np.asarray(log_params, dtype=float)
        if noise_std is not None:
            self.noise_var = float(noise_std) ** 2
        t = self.t
        history = [Transition(self.X[i].copy(), float(self.r[i]), self.Xn[i].copy(), terminal=self.g[i] == 0.0)
                   for i in range(t)]
        self.t, self.alpha = 0, np.zeros(0)
        self.extend(history)

    def to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(JSON-able meta, arrays): everything that rebuilds this learner exactly (what save() stores)."""
        t = self.t
        meta = {"dim": self.dim, "gamma": self.gamma, "noise_var": self.noise_var, "groups": list(self.kernel.groups)}
        return meta, dict(X=self.X[:t], Xn=self.Xn[:t], g=self.g[:t], r=self.r[:t], L=self.L[:t, :t],
                          alpha=self.alpha, log_params=self.kernel.log_params)

    @classmethod
    def from_arrays(cls, meta: dict, z: dict[str, np.ndarray]) -> GPSarsa:
        t = len(z["r"])
        self = cls(SEKernel(meta["groups"], z["log_params"]), meta["dim"], meta["gamma"],
                   float(np.sqrt(meta["noise_var"])), capacity=max(t, 16))
        self.X[:t], self.Xn[:t], self.g[:t], self.r[:t] = z["X"], z["Xn"], z["g"], z["r"]
        self.L[:t, :t] = z["L"]
        self.alpha, self.t = z["alpha"], t
        return self

    # persistence: npz + JSON, no pickle
    def save(self, path: str) -> None:
        save_npz(path, KIND, *self.to_arrays())

    @classmethod
    def load(cls, path: str) -> GPSarsa:
        return cls.from_arrays(*load_npz(path, KIND))
