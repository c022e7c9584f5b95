"""SPGP-Sarsa (dissertation section 5.3, eq. 5.6-5.12, Algorithms 6-7): GP-Sarsa through m pseudo inputs Z.

For fixed hyperparameters and Z, each transition i (x_i, r_i, x'_i, g_i = gamma or 0 at a terminal) gives
    b_i  = k(Z, x_i) - g_i k(Z, x'_i)                     (row i of K_rq~ = Gamma K_qq~)
    Q_ii = [K_rr]_ii - b_i' K_q~q~^-1 b_i                  (5.8, the diagonal FITC correction)
    lam_i = Q_ii + sigma^2
so M = K_q~q~ + sum_i b_i b_i' / lam_i and w = sum_i b_i r_i / lam_i are running sums: one transition is a rank-1
update, O(m^2) whatever t is. We keep M^-1 by Sherman-Morrison (refreshed from M by a jittered Cholesky every
REFRESH transitions, so round-off does not accumulate) and beta = M^-1 w. Predictions (5.10, 5.11):
    mean = k*' M^-1 w,    var = k(x, x) - k*' K_q~q~^-1 k* + k*' M^-1 k*,    k* = k(Z, x).

The history (x, x', g, r) is kept (O(t d)) for fitting. The log marginal likelihood (5.12),
    log N(r | 0, Lam + B K^-1 B'),  B = K_rq~,
is evaluated in the Woodbury form in O(t m^2) - log|C| = sum log lam + log|M| - log|K|, r'C^-1 r = r'Lam^-1 r -
w'M^-1 w - and differentiated by torch autograd in the kernel log-parameters, log sigma and Z (no dense t x t
tangent matrices as in appendix 8.2). `fit()` maximises it minus PENALTY * ||log-hyperparameters||^2 (section
5.3.2's regulariser; Z is not penalised) with L-BFGS-B to a projected-gradient tolerance FIT_GTOL on the objective
divided by t, then rebuilds the running statistics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.optimize import minimize

from .kernels import SEKernel
from .persistence import load_npz, save_npz
from .transition import Transition

JITTER = 1e-10  # relative to the signal variance
REFRESH = 500
PENALTY = 0.1  # weight of the L2 penalty on log-hyperparameters (kernel log-params and log sigma)
FIT_GTOL = 1e-5
LOG_BOUNDS = (-9.0, 9.0)
KIND = "spgp_sarsa"  # the learner file's kind


@dataclass
class FitResult:
    objective_before: float
    objective_after: float
    projected_grad: float
    iterations: int
    evaluations: int
    success: bool
    message: str


class SPGPSarsa:
    def __init__(self, kernel: SEKernel, Z: np.ndarray, gamma: float = 0.99, noise_std: float = 0.1,
                 capacity: int = 1024):
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        if not np.all(np.isfinite(Z)):
            raise ValueError("pseudo inputs must be finite")
        self.kernel, self.Z, self.gamma = kernel, Z.copy(), gamma
        self.m, self.dim = Z.shape
        self.log_noise = math.log(noise_std)
        self.t = 0
        self._cap = capacity
        self.X = np.zeros((capacity, self.dim))
        self.Xn = np.zeros((capacity, self.dim))
        self.g = np.zeros(capacity)
        self.r = np.zeros(capacity)
        self._reset_statistics()

    @property
    def noise_var(self) -> float:
        return math.exp(2.0 * self.log_noise)

    # ------------------------------------------------------------------ running statistics
    def _reset_statistics(self) -> None:
        k = self.kernel
        self.Kmm = k(self.Z, self.Z) + JITTER * k.signal_var * np.eye(self.m)
        self.Lk = np.linalg.cholesky(self.Kmm)
        self.Lk_inv = np.ascontiguousarray(solve_triangular(self.Lk, np.eye(self.m), lower=True))  # K^-1 = Li'Li
        # cached for the O(m^2) paths: scaled pseudo inputs and their squared norms
        self._inv_len = 1.0 / k.lengths()
        self._Zs = self.Z * self._inv_len
        self._zz = (self._Zs * self._Zs).sum(1)
        self._sf2 = k.signal_var
        self.M = self.Kmm.copy()
        self.Minv = np.ascontiguousarray(cho_solve(cho_factor(self.M, lower=True), np.eye(self.m)))
        self.w = np.zeros(self.m)
        self.beta = np.zeros(self.m)
        self._since_refresh = 0

    def _refresh(self) -> None:
        """Recompute M^-1 from the accumulated M (jittered Cholesky), so Sherman-Morrison round-off stays small."""
        scale = np.trace(self.M) / self.m
        # C order, as a loaded file has it: the same bits in, the same bits out after save/load
        self.Minv = np.ascontiguousarray(cho_solve(cho_factor(self.M + 1e-12 * scale * np.eye(self.m), lower=True),
                                                   np.eye(self.m)))
        self.beta = self.Minv @ self.w
        self._since_refresh = 0

    def _kz(self, Xs: np.ndarray) -> np.ndarray:
        """k(Z, X) for already scaled X (X * inv_len), (m, n)."""
        d2 = self._zz[:, None] + (Xs * Xs).sum(1)[None, :] - 2.0 * self._Zs @ Xs.T
        return self._sf2 * np.exp(-0.5 * np.maximum(d2, 0.0))

    def _absorb(self, x: np.ndarray, xn: np.ndarray, gam: float, r: float) -> None:
        xs, xns = x * self._inv_len, xn * self._inv_len
        kz = self._kz(np.stack([xs, xns]))  # (m, 2)
        b = kz[:, 0] - gam * kz[:, 1]
        dx = xs - xns
        kxx = self._sf2 * (1.0 + gam * gam - 2.0 * gam * np.exp(-0.5 * float(dx @ dx)))
        v = self.Lk_inv @ b
        lam = max(kxx - float(v @ v), 0.0) + self.noise_var
        u = b / math.sqrt(lam)
        self.M += np.outer(u, u)
        Mu = self.Minv @ u
        self.Minv -= np.outer(Mu, Mu) / (1.0 + float(u @ Mu))
        self.w += b * (r / lam)
        self._since_refresh += 1
        if self._since_refresh >= REFRESH:
            self._refresh()
        else:
            self.beta = self.Minv @ self.w

    def update(self, tr: Transition) -> None:
        """Algorithm 6: take one transition (O(m^2))."""
        tr.check(self.dim)
        gam = 0.0 if tr.terminal else self.gamma
        if self.t == self._cap:
            self._grow()
        i = self.t
        self.X[i], self.Xn[i], self.g[i], self.r[i] = tr.x, tr.x_next, gam, tr.r
        self.t += 1
        self._absorb(tr.x, tr.x_next, gam, tr.r)

    def _grow(self) -> None:
        cap = 2 * self._cap
        for name in ("X", "Xn"):
            new = np.zeros((cap, self.dim))
            new[: self.t] = getattr(self, name)[: self.t]
            setattr(self, name, new)
        for name in ("g", "r"):
            new = np.zeros(cap)
            new[: self.t] = getattr(self, name)[: self.t]
            setattr(self, name, new)
        self._cap = cap

    def rebuild(self) -> None:
        """Recompute the statistics from the history (after the hyperparameters or Z changed)."""
        self._reset_statistics()
        t = self.t
        if t == 0:
            return
        k = self.kernel
        X, Xn, g, r = self.X[:t], self.Xn[:t], self.g[:t], self.r[:t]
        B = k(X, self.Z) - g[:, None] * k(Xn, self.Z)  # (t, m)
        kxn = k.pairs(X, Xn)
        kxx = k.signal_var * (1.0 + g * g) - 2.0 * g * kxn
        V = B @ self.Lk_inv.T
        lam = np.maximum(kxx - (V * V).sum(1), 0.0) + self.noise_var
        Bs = B / np.sqrt(lam)[:, None]
        self.M = self.Kmm + Bs.T @ Bs
        self.w = B.T @ (r / lam)
        self._refresh()

    # ------------------------------------------------------------------ prediction
    def predict_mean(self, Xq: np.ndarray) -> np.ndarray:
        """Posterior mean of Q at query features Xq (n, d), eq. 5.10 (O(m) each): the same numbers as predict's."""
        Xq = np.atleast_2d(np.asarray(Xq, dtype=float))
        return self._kz(Xq * self._inv_len).T @ self.beta

    def predict(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance of Q at query features Xq (n, d), eq. 5.10-5.11 (O(m^2) each)."""
        Xq = np.atleast_2d(np.asarray(Xq, dtype=float))
        Kq = self._kz(Xq * self._inv_len)  # (m, n)
        mean = Kq.T @ self.beta
        V = self.Lk_inv @ Kq
        var = self._sf2 - (V * V).sum(0) + (Kq * (self.Minv @ Kq)).sum(0)
        return mean, var

    # ------------------------------------------------------------------ marginal likelihood (5.12) and fit
    def _pack(self) -> np.ndarray:
        return np.concatenate([self.kernel.log_params, [self.log_noise], self.Z.ravel()])

    def _unpack(self, theta: np.ndarray) -> None:
        n = self.kernel.n_params
        self.kernel.log_params = np.asarray(theta[:n], dtype=float).copy()
        self.log_noise = float(theta[n])
        self.Z = np.asarray(theta[n + 1:], dtype=float).reshape(self.m, self.dim).copy()

    def log_marginal_likelihood(self, theta: np.ndarray | None = None, grad: bool = False):
        """L(Theta) = log p(r | H, Z, Theta) (5.12) at theta (default: current), and optionally dL/dtheta."""
        import torch

        theta = self._pack() if theta is None else np.asarray(theta, dtype=float)
        th = torch.tensor(theta, dtype=torch.float64, requires_grad=grad)
        n = self.kernel.n_params
        lp, log_noise = th[:n], th[n]
        Z = th[n + 1:].reshape(self.m, self.dim)
        t = self.t
        X = torch.as_tensor(self.X[:t])
        Xn = torch.as_tensor(self.Xn[:t])
        g = torch.as_tensor(self.g[:t])
        r = torch.as_tensor(self.r[:t])
        kfn = self.kernel.torch
        sig2 = torch.exp(2.0 * lp[-1])
        Kmm = kfn(Z, Z, lp) + JITTER * sig2 * torch.eye(self.m, dtype=torch.float64)
        Lk = torch.linalg.cholesky(Kmm)
        B = kfn(X, Z, lp) - g[:, None] * kfn(Xn, Z, lp)
        inv_l = torch.exp(-lp[:-1])[torch.as_tensor(self.kernel.group_index)]
        kxn = sig2 * torch.exp(-0.5 * (((X - Xn) * inv_l) ** 2).sum(1))
        kxx = sig2 * (1.0 + g * g) - 2.0 * g * kxn
        V = torch.linalg.solve_triangular(Lk, B.T, upper=False)  # (m, t): Q = V^T V, whitened by K_ZZ's factor
        lam = torch.clamp(kxx - (V * V).sum(0), min=0.0) + torch.exp(2.0 * log_noise)
        # (Q + Lambda)^-1 and its log-determinant through A = I + V Lambda^-1 V^T (Woodbury; A >= I, so its factor
        # is as good as Lambda's). The algebraically equal K_ZZ + B^T Lambda^-1 B form took log|M| - log|K_ZZ|: on
        # near-duplicate pseudo inputs (cond K_ZZ ~1e18) that difference of two huge log-determinants was wrong
        # (fig5_2's chain with every input as a pseudo input: -2.30 x the exact likelihood where it is 1).
        Vs = V / torch.sqrt(lam)[None, :]
        A = Vs @ Vs.T + torch.eye(self.m, dtype=torch.float64)
        La = torch.linalg.cholesky(A)
        a = torch.linalg.solve_triangular(La, (Vs @ (r / torch.sqrt(lam)))[:, None], upper=False)[:, 0]
        quad = (r * r / lam).sum() - a @ a
        logdet = torch.log(lam).sum() + 2.0 * torch.log(torch.diagonal(La)).sum()
        L = -0.5 * (quad + logdet + t * math.log(2.0 * math.pi))
        if not grad:
            return float(L)
        L.backward()
        return float(L.detach()), th.grad.numpy().copy()

    def _penalty(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        n = self.kernel.n_params + 1
        gpen = np.zeros_like(theta)
        gpen[:n] = 2.0 * PENALTY * theta[:n]
        return PENALTY * float(theta[:n] @ theta[:n]), gpen

    def objective(self, theta: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """The penalised objective fit() maximises, divided by t, and its gradient."""
        theta = self._pack() if theta is None else theta
        L, gL = self.log_marginal_likelihood(theta, grad=True)
        pen, gpen = self._penalty(theta)
        return (L - pen) / self.t, (gL - gpen) / self.t

    def bounds(self) -> list[tuple[float | None, float | None]]:
        n = self.kernel.n_params + 1
        return [LOG_BOUNDS] * n + [(None, None)] * (self.m * self.dim)

    def fit(self, max_iter: int = 200, only_z: bool = False) -> FitResult:
        """Maximise (5.12) - penalty over kernel parameters, noise and Z (or Z alone); then rebuild the statistics."""
        if self.t < 2:
            raise ValueError("fit needs at least two transitions")
        theta0 = self._pack()
        try:
            before = self.objective(theta0)[0]
        except RuntimeError as exc:  # torch's LinAlgError: the start itself is numerically not PD
            return FitResult(math.nan, math.nan, math.nan, 0, 0, False, f"not fitted: {exc}")
        n_hyp = self.kernel.n_params + 1
        free = slice(n_hyp, None) if only_z else slice(None)

        def f(sub):
            theta = theta0.copy()
            theta[free] = sub
            try:
                val, grad = self.objective(theta)
            except (RuntimeError, ValueError):  # a non-PD step: tell L-BFGS it is a bad place
                return 1e10, np.zeros_like(sub)
            return -val, -grad[free]

        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # small matrices: thread hand-offs cost more than they save
        try:
            res = minimize(f, theta0[free], jac=True, method="L-BFGS-B", bounds=self.bounds()[free],
                           options={"maxiter": max_iter, "gtol": FIT_GTOL})
        finally:
            torch.set_num_threads(threads)
        theta = theta0.copy()
        if -res.fun >= before:
            theta[free] = res.x
        self._unpack(theta)
        self.rebuild()
        val, grad = self.objective(theta)
        grad = grad.copy()
        if only_z:
            grad[:n_hyp] = 0.0
        return FitResult(before, val, projected_gradient(theta, grad, self.bounds()), int(res.nit), int(res.nfev),
                         bool(res.success), str(res.message))

    # ------------------------------------------------------------------ the learner interface
    def hyperparameters(self) -> dict[str, np.ndarray | float]:
        """What fit() changes: the kernel's log-parameters, log sigma and the pseudo inputs Z."""
        return {"log_params": self.kernel.log_params.copy(), "log_noise": self.log_noise, "Z": self.Z.copy()}

    def set_hyperparameters(self, log_params: np.ndarray | None = None, log_noise: float | None = None,
                            Z: np.ndarray | None = None) -> None:
        """New hyperparameters (say, from a fit in another process); the statistics are rebuilt from the history,
        so transitions that came in meanwhile count too."""
        if log_params is not None:
            self.kernel.log_params = np.asarray(log_params, dtype=float)
        if log_noise is not None:
            self.log_noise = float(log_noise)
        if Z is not None:
            Z = np.atleast_2d(np.asarray(Z, dtype=float))
            if not np.all(np.isfinite(Z)) or Z.shape[1] != self.dim:
                raise ValueError(f"pseudo inputs must be finite, (m, {self.dim})")
            self.Z, self.m = Z.copy(), len(Z)
        self.rebuild()

    def to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(JSON-able meta, arrays): everything that rebuilds this learner exactly (what save() stores)."""
        t = self.t
        meta = {"gamma": self.gamma, "log_noise": self.log_noise, "groups": list(self.kernel.groups)}
        return meta, dict(Z=self.Z, log_params=self.kernel.log_params, X=self.X[:t], Xn=self.Xn[:t], g=self.g[:t],
                          r=self.r[:t], M=self.M, Minv=self.Minv, w=self.w, beta=self.beta,
                          since_refresh=np.array(self._since_refresh))

    @classmethod
    def from_arrays(cls, meta: dict, z: dict[str, np.ndarray]) -> SPGPSarsa:
        t = len(z["r"])
        self = cls(SEKernel(meta["groups"], z["log_params"]), z["Z"], meta["gamma"], 1.0, capacity=max(t, 16))
        self.log_noise = meta["log_noise"]
        self._reset_statistics()
        self.X[:t], self.Xn[:t], self.g[:t], self.r[:t] = z["X"], z["Xn"], z["g"], z["r"]
        self.t = t
        self.M, self.Minv, self.w, self.beta = z["M"], z["Minv"], z["w"], z["beta"]
        self._since_refresh = int(z["since_refresh"])
        return self

    def save(self, path: str) -> None:
        save_npz(path, KIND, *self.to_arrays())

    @classmethod
    def load(cls, path: str) -> SPGPSarsa:
        return cls.from_arrays(*load_npz(path, KIND))


def projected_gradient(theta: np.ndarray, grad: np.ndarray, bounds) -> float:
    """Max-norm of the gradient of a maximisation, zeroed where a bound blocks the ascent direction."""
    g = grad.copy()
    for i, (lo, hi) in enumerate(bounds):
        if lo is not None and theta[i] <= lo + 1e-9 and g[i] < 0:
            g[i] = 0.0
        if hi is not None and theta[i] >= hi - 1e-9 and g[i] > 0:
            g[i] = 0.0
    return float(np.max(np.abs(g))) if len(g) else 0.0
