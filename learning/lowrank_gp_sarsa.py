"""Low-rank GP-Sarsa: Engel et al. (2005) online sparsification with the approximate-linear-dependence test, the
baseline of dissertation section 5.5.2, under the same i.i.d. residual model as GP-Sarsa (eq. 5.3).

Each new input x (a chain's first (s, a) and every (s', a')) is tested against the dictionary D:
    delta = k(x, x) - k_D(x)' K_DD^-1 k_D(x);  delta > nu -> x joins D (a = unit vector), else a = K_DD^-1 k_D(x)
and Q(x_i) ~= a_i' q_D with q_D ~ N(0, K_DD); past a-vectors are not revisited when D grows (that is the online
approximation). With h_i = a(x_i) - g_i a(x'_i), r = H q_D + eps, so the posterior of q_D has
    S = H'H / sigma^2 (running),  b = H' r / sigma^2 (running),  Sigma = (K^-1 + S)^-1,  mu = Sigma b,
and a query's moments are mean = a*' mu, var = k(x, x) - k*' K^-1 k* + a*' Sigma a*. As nu -> 0 every new point
joins D and this is exact GP-Sarsa. Variances are computed as they come out and negative ones are counted in
`negative_variances`, never clipped. `retained` / `tested` is the retention statistic of Fig. 5.3.

O(m^2) per transition: with K = L L' and A = I + L'SL, Sigma = L A^-1 L', so for v = L^-1 k*
    mean = v' A^-1 L'b,   var = k(x, x) - v'v + v' A^-1 v.
A transition adds u u' to A (u = L'h / sigma), kept by Sherman-Morrison on A^-1 (recomputed from S by a Cholesky
every REFRESH transitions, so round-off does not accumulate), and a new dictionary point leaves A block-diagonal,
A <- [[A, 0], [0, 1]] (S gains a zero row and column), so A^-1 gains a unit row and column.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular

from .kernels import SEKernel
from .persistence import load_npz, save_npz
from .transition import Transition

JITTER = 1e-9
REFRESH = 500
KIND = "lowrank_gp_sarsa"  # the learner file's kind


class LowRankGPSarsa:
    def __init__(self, kernel: SEKernel, dim: int, nu: float = 0.1, gamma: float = 0.99, noise_std: float = 0.1):
        self.kernel, self.dim, self.nu, self.gamma = kernel, dim, nu, gamma
        self.noise_var = float(noise_std) ** 2
        self.D = np.zeros((0, dim))
        self.L = np.zeros((0, 0))  # Cholesky of K_DD + jitter
        self.S = np.zeros((0, 0))
        self.b = np.zeros(0)
        self.Ainv = np.zeros((0, 0))  # (I + L'SL)^-1
        self._since_refresh = 0
        self.tested = 0
        self.retained = 0
        self.negative_variances = 0
        self.t = 0
        self._last_next: tuple[np.ndarray, np.ndarray] | None = None  # (x', a(x')) of the previous transition
        self._beta: np.ndarray | None = np.zeros(0)  # A^-1 L'b, computed when a mean is next asked for

    @property
    def retention(self) -> float:
        return self.retained / self.tested if self.tested else 0.0

    def _coeffs(self, x: np.ndarray) -> np.ndarray:
        """ALD test; returns a(x) in the (possibly grown) dictionary basis."""
        self.tested += 1
        kxx = float(self.kernel.diag(x[None])[0])
        m = len(self.D)
        if m:
            kd = self.kernel(self.D, x[None])[:, 0]
            v = solve_triangular(self.L, kd, lower=True, check_finite=False)
            a = solve_triangular(self.L, v, lower=True, trans="T", check_finite=False)
            delta = kxx - float(v @ v)
        else:
            kd, v, a, delta = np.zeros(0), np.zeros(0), np.zeros(0), kxx
        if delta > self.nu:
            self.retained += 1
            d = np.sqrt(max(delta, 0.0) + JITTER * self.kernel.signal_var)
            L = np.zeros((m + 1, m + 1))
            L[:m, :m], L[m, :m], L[m, m] = self.L, v, d
            self.L = L
            self.D = np.vstack([self.D, x[None]])
            self.S = np.pad(self.S, ((0, 1), (0, 1)))
            self.b = np.pad(self.b, (0, 1))
            self.Ainv = np.pad(self.Ainv, ((0, 1), (0, 1)))
            self.Ainv[m, m] = 1.0
            if self._last_next is not None:
                self._last_next = (self._last_next[0], np.pad(self._last_next[1], (0, 1)))
            a = np.zeros(m + 1)
            a[m] = 1.0
        return a

    def update(self, tr: Transition) -> None:
        tr.check(self.dim)
        gam = 0.0 if tr.terminal else self.gamma
        if self._last_next is not None and np.array_equal(self._last_next[0], tr.x):
            a = self._last_next[1]  # the chain continues: x is the previous transition's x'
        else:
            a = self._coeffs(tr.x)
        an = self._coeffs(tr.x_next)
        m = len(self.D)
        a = np.pad(a, (0, m - len(a)))
        h = a - gam * an
        self.S += np.outer(h, h) / self.noise_var
        self.b += h * tr.r / self.noise_var
        u = self.L.T @ h / np.sqrt(self.noise_var)
        Au = self.Ainv @ u
        self.Ainv -= np.outer(Au, Au) / (1.0 + float(u @ Au))
        self._since_refresh += 1
        if self._since_refresh >= REFRESH:
            self._refresh()
        self._last_next = None if tr.terminal else (tr.x_next.copy(), an)
        self.t += 1
        self._beta = None

    def _refresh(self) -> None:
        """A^-1 = (I + L'SL)^-1 from S by a Cholesky, so Sherman-Morrison round-off does not accumulate."""
        m = len(self.D)
        self.Ainv = np.ascontiguousarray(cho_solve(cho_factor(np.eye(m) + self.L.T @ self.S @ self.L, lower=True),
                                                   np.eye(m)))
        self._since_refresh = 0

    def _weights(self) -> np.ndarray:
        """beta = A^-1 L'b: mean = v' beta for v = L^-1 k*."""
        if self._beta is None:
            self._beta = self.Ainv @ (self.L.T @ self.b)
        return self._beta

    def predict_mean(self, Xq: np.ndarray) -> np.ndarray:
        """Posterior mean a*' mu at query features Xq (n, d), without the variance."""
        Xq = np.atleast_2d(np.asarray(Xq, dtype=float))
        if len(self.D) == 0:
            return np.zeros(len(Xq))
        V = solve_triangular(self.L, self.kernel(self.D, Xq), lower=True, check_finite=False)
        return V.T @ self._weights()

    def predict(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Xq = np.atleast_2d(np.asarray(Xq, dtype=float))
        prior = self.kernel.diag(Xq)
        if len(self.D) == 0:
            return np.zeros(len(Xq)), prior
        V = solve_triangular(self.L, self.kernel(self.D, Xq), lower=True, check_finite=False)  # L^-1 k*
        var = prior - (V * V).sum(0) + (V * (self.Ainv @ V)).sum(0)
        self.negative_variances += int((var < 0).sum())
        return V.T @ self._weights(), var

    # ------------------------------------------------------------------ the learner interface
    def hyperparameters(self) -> dict[str, np.ndarray | float]:
        return {"log_params": self.kernel.log_params.copy(), "noise_std": float(np.sqrt(self.noise_var))}

    def set_hyperparameters(self, log_params: np.ndarray | None = None, noise_std: float | None = None) -> None:
        """New kernel parameters or noise. Only before the first transition: the low-rank learner keeps its
        dictionary and sufficient statistics, not the transitions it would need to redo them."""
        if self.t:
            raise ValueError("low-rank GP-Sarsa keeps no history: set its hyperparameters before the first update")
        if log_params is not None:
            self.kernel.log_params = np.asarray(log_params, dtype=float)
        if noise_std is not None:
            self.noise_var = float(noise_std) ** 2

    def to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(JSON-able meta, arrays): everything that rebuilds this learner exactly (what save() stores)."""
        last = self._last_next
        meta = {"dim": self.dim, "nu": self.nu, "gamma": self.gamma, "noise_var": self.noise_var,
                "groups": list(self.kernel.groups), "tested": self.tested, "retained": self.retained, "t": self.t,
                "negative_variances": self.negative_variances, "has_last": last is not None,
                "since_refresh": self._since_refresh}
        return meta, dict(log_params=self.kernel.log_params, D=self.D, L=self.L, S=self.S, b=self.b, Ainv=self.Ainv,
                          last_x=last[0] if last else np.zeros(0), last_a=last[1] if last else np.zeros(0))

    @classmethod
    def from_arrays(cls, meta: dict, z: dict[str, np.ndarray]) -> LowRankGPSarsa:
        self = cls(SEKernel(meta["groups"], z["log_params"]), meta["dim"], meta["nu"], meta["gamma"],
                   float(np.sqrt(meta["noise_var"])))
        self.D, self.L, self.S, self.b = z["D"], z["L"], z["S"], z["b"]
        self.tested, self.retained, self.t = meta["tested"], meta["retained"], meta["t"]
        self.negative_variances = meta["negative_variances"]
        self._last_next = (z["last_x"], z["last_a"]) if meta["has_last"] else None
        if "Ainv" in z:
            self.Ainv, self._since_refresh = z["Ainv"], meta["since_refresh"]
        else:  # a file of the first version, which kept no A^-1
            self._refresh()
        self._beta = None
        return self

    def save(self, path: str) -> None:
        save_npz(path, KIND, *self.to_arrays())

    @classmethod
    def load(cls, path: str) -> LowRankGPSarsa:
        return cls.from_arrays(*load_npz(path, KIND))
