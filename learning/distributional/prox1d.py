"""The proximal step (3.11) for one set of 1-D particles, in numpy: what the tabular WGF learner runs per update.

The same loss as `wgf.prox_step` (Algorithm 3 with the debiased Sinkhorn divergence of ERRATA / Alg. 11),
    L(z) = S_eps(z, z0) + 2 h F(z),   S_eps(z, z0) = OT_eps(z, z0) - (OT_eps(z, z) + OT_eps(z0, z0)) / 2,
minimised by gradient descent on the particles, but
- the gradient of OT_eps is the envelope gradient of the converged dual (Danskin):
      d OT_eps(x, y) / d x_i = 2 sum_j P_ij (x_i - y_j),   P_ij = a_i b_j exp((f_i + g_j - C_ij) / eps),
  and for the symmetric term d OT_eps(x, x) / d x_i = 4 sum_j Q_ij (x_i - x_j);
- each OT_eps is solved to a marginal error below `marginal_tol`: a cold start anneals the temperature
  (epsilon-scaling from `eps_start`, or the cost's scale, down to `eps`; appendix 8.1.3: "annealed down from
  beta^-1 = 1 to 0.25 in minimum steps of 0.5"), then a few log-domain sweeps and damped Newton steps on the
  marginal equations finish it; the next gradient step starts from these potentials (warm), and anneals again
  only if the particles moved too far for them.
No autograd graph runs through the iterations, so a gradient step costs a few small numpy calls (benchmarks/
wgf_update.py measures both solvers); the two agree to the autograd solver's own Sinkhorn accuracy
(tests/test_wgf_control.py).

Step convention: z <- z - lr * N * grad L (a per-particle step, as `wgf.prox_step`): L averages over particles.
"""

from __future__ import annotations

import math

import numpy as np

from .wgf import ProxResult

SWEEPS_PER_TEMPERATURE = 5  # epsilon-scaling sweeps at each temperature above the last
NEWTON_STEPS = 30  # at the final temperature, per solve
NEWTON_RADIUS = 0.5  # relative marginal error below which Newton starts (Sinkhorn sweeps above)
FAST_SWEEPS = 3  # warm sweeps tried before Newton
SWEEP_CONTRACTION = 0.1  # a sweep that cuts the marginal error by less hands over to Newton
EXP_MAX = 700.0  # exp overflows above ~709
RIDGE = 1e-6  # x 1/n: the Newton system's damping (relative to its diagonal, which is ~1/n)
BACKTRACKS = 12  # halvings of a Newton step that does not lower the marginal error
MAX_SWEEPS = 2000  # the fallback's cap
MARGINAL_TOL = 1e-7  # relative marginal error of a solved plan (the dual value's error is of its square)


def _lse(M: np.ndarray, axis: int) -> np.ndarray:
    m = M.max(axis=axis, keepdims=True)
    return np.squeeze(m, axis) + np.log(np.exp(M - m).sum(axis=axis))


def temperatures(eps: float, eps_start: float, scaling: float) -> list[float]:
    """eps_start, eps_start * scaling, ... down to eps (eps_start <= eps: eps alone)."""
    if not (eps > 0 and 0 < scaling < 1):
        raise ValueError("eps must be positive and scaling in (0, 1)")
    temps, e = [], eps_start
    while e > eps:
        temps.append(e)
        e *= scaling
    return temps + [eps]


class _Dual:
    """Dual potentials of OT_eps between two uniform particle sets, kept between calls (warm start). The final
    temperature is solved by Newton's method on the marginal equations (the dual is smooth and strictly concave
    up to the shift f + c, g - c, which the step leaves alone), with plain Sinkhorn sweeps as the fallback: far
    below the cost's scale Sinkhorn's contraction is near 1 and it needs hundreds of sweeps, Newton a few steps."""

    def __init__(self, n: int, m: int, symmetric: bool):
        self.f, self.g = np.zeros(n), np.zeros(m)
        self.symmetric, self.warm = symmetric, False

    def solve(self, x: np.ndarray, y: np.ndarray, eps: float, eps_start: float | None, scaling: float,
              marginal_tol: float):
        """(OT_eps(x, y), the plan P) at the final temperature eps. A cold start anneals from eps_start (None: the
        cost's scale, max C_ij, as wgf.sinkhorn) down to eps; a warm one starts at eps."""
        la, lb = -math.log(len(x)), -math.log(len(y))
        C = (x[:, None] - y[None, :]) ** 2
        f, g = self.f, self.g
        P, r1, r2, err = self._residual(f, g, C, eps, la + lb) if self.warm else (None, None, None, np.inf)
        if err >= NEWTON_RADIUS:  # cold, or the particles moved too far for the old potentials: anneal
            start = max(float(C.max()), eps) if eps_start is None else eps_start
            for t in temperatures(eps, start, scaling)[:-1]:
                f, g = self._sweeps(f, g, C, t, la, lb, SWEEPS_PER_TEMPERATURE)
            f, g = self._sweeps(f, g, C, eps, la, lb, 1)
            P, r1, r2, err = self._residual(f, g, C, eps, la + lb)
        for k in range(MAX_SWEEPS):  # sweeps while they contract fast (or until Newton's basin is reached)
            if err < marginal_tol or (k >= FAST_SWEEPS and err < NEWTON_RADIUS):
                break
            before = err
            f, g = self._sweeps(f, g, C, eps, la, lb, 1)
            P, r1, r2, err = self._residual(f, g, C, eps, la + lb)
            if err > SWEEP_CONTRACTION * before and err < NEWTON_RADIUS:
                break  # slow: Newton from here
        for _ in range(NEWTON_STEPS):
            if err < marginal_tol:
                break
            df, dg = self._newton(P, r1, r2, eps)
            for _ in range(BACKTRACKS):  # damped: take the longest step that lowers the marginal error
                cand = self._residual(f + df, g + dg, C, eps, la + lb)
                if cand[3] < err:
                    f, g = f + df, g + dg
                    P, r1, r2, err = cand
                    break
                df, dg = 0.5 * df, 0.5 * dg
            else:
                break
        if err >= marginal_tol:  # Newton did not settle (a far start): Sinkhorn, which always converges
            for _ in range(MAX_SWEEPS):
                f, g = self._sweeps(f, g, C, eps, la, lb, 1)
                P, _, _, err = self._residual(f, g, C, eps, la + lb)
                if err < marginal_tol:
                    break
        self.f, self.g, self.warm = f, g, True
        return float(f.mean() + g.mean() - eps * (P.sum() - 1.0)), P  # the dual objective (8.11)

    def _sweeps(self, f, g, C, t, la, lb, k):
        for _ in range(k):
            if self.symmetric:  # f = g at the optimum; the averaged update converges in a few sweeps
                f = 0.5 * (f - t * _lse((f[None, :] - C) / t + lb, axis=1))
                g = f
            else:
                g = -t * _lse((f[:, None] - C) / t + la, axis=0)
                f = -t * _lse((g[None, :] - C) / t + lb, axis=1)
        return f, g

    @staticmethod
    def _residual(f, g, C, eps, lab):
        """The plan, its marginals' residuals and the largest relative marginal error (inf where the plan
        overflows)."""
        K = (f[:, None] + g[None, :] - C) * (1.0 / eps) + lab
        if K.max() > EXP_MAX:
            return None, None, None, np.inf
        P = np.exp(K)
        n, m = P.shape
        r1, r2 = P.sum(1) - 1.0 / n, P.sum(0) - 1.0 / m
        return P, r1, r2, max(np.abs(r1).max() * n, np.abs(r2).max() * m)

    def _newton(self, P, r1, r2, eps):
        """The Newton direction (df, dg) for the marginal equations P 1 = a, P' 1 = b, whose Jacobian in (f, g) is
        [[diag(P 1), P], [P', diag(P' 1)]] / eps. Non-symmetric: g eliminated (the Schur complement in f, whose
        null vector 1 is the shift (f + c, g - c); the right side is orthogonal to it, so adding 1 1' / n leaves
        the solution alone)."""
        n = len(r1)
        ridge = RIDGE / n  # Levenberg-Marquardt damping: where eps is far below the particles' gaps the plan is
        # nearly a permutation, and each pair (f_i, g_pi(i)) is determined only through its sum
        if self.symmetric:  # f = g: d(P 1)_i / d f_k = (delta_ik (P 1)_i + P_ik) / eps, positive definite
            J = P.copy()
            J.flat[:: n + 1] += r1 + 1.0 / n + ridge
            d = np.linalg.solve(J, -eps * r1)
            return d, d
        d1, d2 = r1 + 1.0 / n, r2 + 1.0 / len(r2) + ridge
        PD = P / d2
        S = (d1.mean() / n) - PD @ P.T
        S.flat[:: n + 1] += d1 + ridge
        df = np.linalg.solve(S, PD @ (eps * r2) - eps * r1)
        return df, (-eps * r2 - P.T @ df) / d2


def ot_eps(x: np.ndarray, y: np.ndarray, eps: float, eps_start: float | None = None, scaling: float = 0.5,
           marginal_tol: float = 1e-9) -> float:
    """OT_eps(x, y) between uniform 1-D particle sets (cold start; for tests and one-off values)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return _Dual(len(x), len(y), False).solve(x, y, eps, eps_start, scaling, marginal_tol)[0]


def divergence(x: np.ndarray, y: np.ndarray, eps: float, eps_start: float | None = None, scaling: float = 0.5,
               marginal_tol: float = 1e-9) -> float:
    """The debiased Sinkhorn divergence S_eps(x, y) >= 0."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    xy = _Dual(len(x), len(y), False).solve(x, y, eps, eps_start, scaling, marginal_tol)[0]
    xx = _Dual(len(x), len(x), True).solve(x, x, eps, eps_start, scaling, marginal_tol)[0]
    yy = _Dual(len(y), len(y), True).solve(y, y, eps, eps_start, scaling, marginal_tol)[0]
    return xy - 0.5 * (xx + yy)


def prox_step(z0: np.ndarray, tz: np.ndarray, h: float = 1.0, eps: float = 1e-2, lr: float = 0.2,
              max_steps: int = 50, tol: float = 1e-8, eps_start: float | None = None, scaling: float = 0.5,
              marginal_tol: float = MARGINAL_TOL):
    """One JKO step (3.11) from particles z0 towards target particles tz (same length): at most `max_steps`
    gradient steps, stopping when the loss changes by less than `tol`. Returns wgf.ProxResult (particles, the loss
    before each step and after the last, steps taken). A step that makes the loss non-finite is undone and ends
    the solve, as in wgf.prox_step."""
    z0 = np.asarray(z0, float)
    tz_sorted = np.sort(np.asarray(tz, float))
    if z0.ndim != 1 or tz_sorted.shape != z0.shape:
        raise ValueError("z0 and tz must be 1-D particle sets of the same length")
    if not (np.all(np.isfinite(z0)) and np.all(np.isfinite(tz_sorted))):
        raise ValueError("particles must be finite")
    n = len(z0)
    self_z0 = _Dual(n, n, True).solve(z0, z0, eps, eps_start, scaling, marginal_tol)[0]
    cross, sym = _Dual(n, n, False), _Dual(n, n, True)

    def loss_and_grad(z: np.ndarray) -> tuple[float, np.ndarray]:
        xy, P = cross.solve(z, z0, eps, eps_start, scaling, marginal_tol)
        xx, Q = sym.solve(z, z, eps, eps_start, scaling, marginal_tol)
        order = np.argsort(z, kind="stable")
        gap = np.empty(n)
        gap[order] = z[order] - tz_sorted
        loss = xy - 0.5 * (xx + self_z0) + 2.0 * h * 0.5 * np.mean(gap ** 2)
        grad = 2.0 * (P.sum(1) * z - P @ z0) - 2.0 * (Q.sum(1) * z - Q @ z) + 2.0 * h * gap / n
        return float(loss), grad

    z = z0.copy()
    losses: list[float] = []
    steps = 0
    loss, grad = loss_and_grad(z)
    while steps < max_steps:
        steps += 1
        losses.append(loss)
        z_new = z - lr * n * grad
        new_loss, new_grad = loss_and_grad(z_new)
        if not np.isfinite(new_loss):
            break  # keep z: the step that broke it is not taken
        z, loss, grad = z_new, new_loss, new_grad
        if abs(losses[-1] - loss) < tol:
            break
    losses.append(loss)
    return ProxResult(z, losses, steps)
