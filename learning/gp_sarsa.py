"""Exact GP-Sarsa (dissertation section 5.2, eq. 5.3-5.5; Engel et al. 2005).

Rewards are observed through the temporal-difference model r = Gamma q + eps (5.3), eps ~ N(0, sigma^2 I) i.i.d.,
q ~ GP(0, k). Transition i contributes the row (1, -gamma_i) of Gamma on (Q(x_i), Q(x'_i)), with gamma_i = 0 for
a terminal transition (no bootstrap), and a new episode is simply a new chain of transitions. Hence

    [K_rr]_ij = k(x_i, x_j) - g_j k(x_i, x'_j) - g_i k(x'_i, x_j) + g_i g_j k(x'_i, x'_j),

and the posterior mean and variance of Q at a query x are (5.4, 5.5), with C = K_rr + sigma^2 I = L L',

    mean = k_r*' C^-1 r = v' y,   var = k(x, x) - v'v,   v = L^-1 k_r*,   y = L^-1 r,
    [k_r*]_i = k(x_i, x) - g_i k(x'_i, x).

One transition, O(t^2) and no copy of the factor:
- the factor grows by one row: l = L^-1 c (c the new column of K_rr), L_tt = sqrt(c_tt - l'l);
- the forward solve stays incremental: y gains one entry, y_t = (r_t - l'y) / L_tt;
- the mean needs alpha = C^-1 r = L^-T y: one backward solve, done when the learner is next asked for a mean,
  after which a mean costs O(t) per query (`predict_mean`). So an update and a greedy action are two triangular
  solves; a variance is one more solve per query (`predict`).

Storage: the rows of L one after another (row i holds i + 1 entries), which is LAPACK's upper-packed storage of
U = L' ('UP'). The factor of the first t transitions is then the first t(t + 1)/2 entries of one array, a
contiguous prefix that BLAS dtpsv solves with in place, and a new row is appended at the end: no per-step copy,
and half the memory of a dense factor. Every buffer is allocated once, for `capacity` transitions (numpy's zeros:
the operating system commits the pages as they fill), never grown: a doubling copy near the memory cap would need
both copies at once. Without an explicit capacity it is the most transitions that fit `memory_cap` bytes; at
capacity `update` raises FactorFull (`full` says so beforehand) and the caller stops learning.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import blas, solve_triangular

from .kernels import SEKernel
from .persistence import load_npz, save_npz
from .transition import Transition

JITTER = 1e-9
KIND = "gp_sarsa"  # the learner file's kind
DEFAULT_MEMORY_CAP = 1 << 30  # bytes (1 GiB: 16,381 transitions of 4-D features)
FLOAT_BYTES = 8


class FactorFull(RuntimeError):
    """The learner holds `capacity` transitions: it can take no more."""


def packed_size(t: int) -> int:
    """Entries of the packed factor of t transitions."""
    return t * (t + 1) // 2


def bytes_for(capacity: int, dim: int) -> int:
    """Memory of a learner that holds `capacity` transitions: the packed factor and the history (X, X', g, r, y)."""
    return FLOAT_BYTES * (packed_size(capacity) + capacity * (2 * dim + 3))


def capacity_for(memory_cap: float, dim: int) -> int:
    """The most transitions whose packed factor and history fit in memory_cap bytes."""
    b = 2 * dim + 3.5  # t^2/2 + b t <= n
    n = memory_cap / FLOAT_BYTES
    t = int(math.sqrt(b * b + 2.0 * n) - b)
    while t > 0 and bytes_for(t, dim) > memory_cap:
        t -= 1
    return t


class GPSarsa:
    def __init__(self, kernel: SEKernel, dim: int, gamma: float = 0.99, noise_std: float = 0.1,
                 capacity: int | None = None, memory_cap: float = DEFAULT_MEMORY_CAP):
        if not 0.0 <= gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        cap = capacity_for(memory_cap, dim) if capacity is None else int(capacity)
        if cap < 1:
            raise ValueError(f"GP-Sarsa needs room for at least one transition (capacity {cap}, memory_cap "
                             f"{memory_cap:.3g} bytes)")
        if bytes_for(cap, dim) > memory_cap:
            raise ValueError(f"capacity {cap} needs {bytes_for(cap, dim) / 1e9:.2f} GB, over memory_cap "
                             f"{memory_cap / 1e9:.2f} GB")
        self.kernel, self.dim, self.gamma = kernel, dim, gamma
        self.noise_var = float(noise_std) ** 2
        self.capacity, self.memory_cap = cap, float(memory_cap)
        self.t = 0
        self.P = np.zeros(packed_size(cap))  # the rows of L, one after another
        self.X = np.zeros((cap, dim))
        self.Xn = np.zeros((cap, dim))
        self.g = np.zeros(cap)
        self.r = np.zeros(cap)
        self.y = np.zeros(cap)  # L^-1 r, one entry per transition
        self._alpha: np.ndarray | None = np.zeros(0)

    @property
    def full(self) -> bool:
        return self.t >= self.capacity

    # ------------------------------------------------------------------ the factor
    def _solve_L(self, b: np.ndarray) -> np.ndarray:
        """L^-1 b for the factor of the t transitions held (dtpsv on the packed prefix: U' x = b)."""
        return blas.dtpsv(self.t, self.P, b, lower=0, trans=1)

    def _solve_Lt(self, b: np.ndarray) -> np.ndarray:
        """L^-T b (U x = b)."""
        return blas.dtpsv(self.t, self.P, b, lower=0, trans=0)

    def factor(self) -> np.ndarray:
        """The dense Cholesky factor L (t x t) of K_rr + sigma^2 I: for tests and inspection (O(t^2) memory)."""
        t = self.t
        L = np.zeros((t, t))
        L[np.tril_indices(t)] = self.P[: packed_size(t)]
        return L

    def _k_r(self, x: np.ndarray, xn: np.ndarray, gam: float) -> np.ndarray:
        """[K_rr]_{new, j} for the stored transitions j < t."""
        t, k = self.t, self.kernel
        X, Xn, g = self.X[:t], self.Xn[:t], self.g[:t]
        xs, xns = x[None, :], xn[None, :]
        return (k(X, xs)[:, 0] - g * k(Xn, xs)[:, 0] - gam * k(X, xns)[:, 0] + gam * g * k(Xn, xns)[:, 0])

    def update(self, tr: Transition) -> None:
        tr.check(self.dim)
        if self.full:
            raise FactorFull(f"GP-Sarsa holds its capacity of {self.capacity} transitions "
                             f"({bytes_for(self.capacity, self.dim) / 1e9:.2f} GB)")
        gam = 0.0 if tr.terminal else self.gamma
        t, k = self.t, self.kernel
        x, xn = tr.x[None, :], tr.x_next[None, :]
        c_tt = float(k(x, x)[0, 0] - 2 * gam * k(x, xn)[0, 0] + gam * gam * k(xn, xn)[0, 0])
        c_tt += self.noise_var + JITTER * k.signal_var
        if t:
            l_row = self._solve_L(self._k_r(tr.x, tr.x_next, gam))
            d2 = c_tt - float(l_row @ l_row)
        else:
            l_row, d2 = np.zeros(0), c_tt
        if not d2 > 0:
            raise FloatingPointError("GP-Sarsa covariance lost positive definiteness (raise the noise or jitter)")
        d = math.sqrt(d2)
        start = packed_size(t)
        self.P[start: start + t] = l_row
        self.P[start + t] = d
        self.y[t] = (tr.r - float(l_row @ self.y[:t])) / d
        self.X[t], self.Xn[t], self.g[t], self.r[t] = tr.x, tr.x_next, gam, tr.r
        self.t = t + 1
        self._alpha = None

    def extend(self, transitions: list[Transition]) -> None:
        """Take many transitions at once: one Cholesky of the whole K_rr + sigma^2 I (O(t^3), BLAS 3, with a dense
        n x n matrix for a moment) instead of n row appends; the result equals repeated `update` up to round-off."""
        if self.t:
            for tr in transitions:
                self.update(tr)
            return
        for tr in transitions:
            tr.check(self.dim)
        n = len(transitions)
        if n > self.capacity:
            raise FactorFull(f"{n} transitions, over GP-Sarsa's capacity of {self.capacity}")
        if not n:
            return
        X = np.stack([tr.x for tr in transitions])
        Xn = np.stack([tr.x_next for tr in transitions])
        g = np.array([0.0 if tr.terminal else self.gamma for tr in transitions])
        r = np.array([tr.r for tr in transitions])
        k = self.kernel
        C = k(X, X) - g[None, :] * k(X, Xn) - g[:, None] * k(Xn, X) + np.outer(g, g) * k(Xn, Xn)
        C[np.diag_indices(n)] += self.noise_var + JITTER * k.signal_var
        L = np.linalg.cholesky(C)
        del C
        self.P[: packed_size(n)] = L[np.tril_indices(n)]
        self.y[:n] = solve_triangular(L, r, lower=True, check_finite=False)
        self.X[:n], self.Xn[:n], self.g[:n], self.r[:n] = X, Xn, g, r
        self.t = n
        self._alpha = None

    # ------------------------------------------------------------------ prediction
    @property
    def alpha(self) -> np.ndarray:
        """C^-1 r = L^-T y: one backward solve after each update, then reused by every mean."""
        if self._alpha is None:
            self._alpha = self._solve_Lt(self.y[: self.t])
        return self._alpha

    def _k_rq(self, Xq: np.ndarray) -> np.ndarray:
        t = self.t
        return self.kernel(self.X[:t], Xq) - self.g[:t, None] * self.kernel(self.Xn[:t], Xq)  # (t, n)

    def predict_mean(self, Xq: np.ndarray) -> np.ndarray:
        """Posterior mean of Q at query features Xq (n, d): O(t) per query once alpha is known."""
        Xq = np.atleast_2d(np.asarray(Xq, dtype=float))
        if self.t == 0:
            return np.zeros(len(Xq))
        return self._k_rq(Xq).T @ self.alpha

    def predict(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance of Q at query features Xq (n, d); the variance is one O(t^2) solve per
        query."""
        Xq = np.atleast_2d(np.asarray(Xq, dtype=float))
        prior = self.kernel.diag(Xq)
        if self.t == 0:
            return np.zeros(len(Xq)), prior
        Kr = self._k_rq(Xq)
        mean = Kr.T @ self.alpha
        var = prior - np.array([float(v @ v) for v in (self._solve_L(Kr[:, j]) for j in range(len(Xq)))])
        return mean, var

    # ------------------------------------------------------------------ the learner interface
    def hyperparameters(self) -> dict[str, np.ndarray | float]:
        return {"log_params": self.kernel.log_params.copy(), "noise_std": float(np.sqrt(self.noise_var))}

    def set_hyperparameters(self, log_params: np.ndarray | None = None, noise_std: float | None = None) -> None:
        """New kernel parameters or noise; the factor is rebuilt from the stored transitions (O(t^3), a dense t x t
        matrix for a moment)."""
        if log_params is not None:
            self.kernel.log_params = np.asarray(log_params, dtype=float)
        if noise_std is not None:
            self.noise_var = float(noise_std) ** 2
        t = self.t
        history = [Transition(self.X[i].copy(), float(self.r[i]), self.Xn[i].copy(), terminal=self.g[i] == 0.0)
                   for i in range(t)]
        self.t = 0
        self.extend(history)

    def to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(JSON-able meta, arrays): everything that rebuilds this learner exactly (what save() stores)."""
        t = self.t
        meta = {"dim": self.dim, "gamma": self.gamma, "noise_var": self.noise_var, "groups": list(self.kernel.groups),
                "capacity": self.capacity, "memory_cap": self.memory_cap}
        return meta, dict(X=self.X[:t], Xn=self.Xn[:t], g=self.g[:t], r=self.r[:t], P=self.P[: packed_size(t)],
                          y=self.y[:t], log_params=self.kernel.log_params)

    @classmethod
    def from_arrays(cls, meta: dict, z: dict[str, np.ndarray]) -> GPSarsa:
        """The inverse of to_arrays; also reads the files of the dense-factor version (arrays L and alpha)."""
        t = len(z["r"])
        memory_cap = float(meta.get("memory_cap", DEFAULT_MEMORY_CAP))
        capacity = int(meta.get("capacity", max(t, capacity_for(memory_cap, meta["dim"]))))
        self = cls(SEKernel(meta["groups"], z["log_params"]), meta["dim"], meta["gamma"],
                   float(np.sqrt(meta["noise_var"])), capacity=capacity, memory_cap=max(memory_cap, bytes_for(
                       capacity, meta["dim"])))
        self.X[:t], self.Xn[:t], self.g[:t], self.r[:t] = z["X"], z["Xn"], z["g"], z["r"]
        if "P" in z:
            self.P[: packed_size(t)], self.y[:t] = z["P"], z["y"]
        else:  # dense-factor file: L and alpha = L^-T y
            L = np.asarray(z["L"])
            self.P[: packed_size(t)], self.y[:t] = L[np.tril_indices(t)], L.T @ z["alpha"]
        self.t = t
        self._alpha = None
        return self

    # persistence: npz + JSON, no pickle
    def save(self, path: str) -> None:
        save_npz(path, KIND, *self.to_arrays())

    @classmethod
    def load(cls, path: str) -> GPSarsa:
        return cls.from_arrays(*load_npz(path, KIND))
