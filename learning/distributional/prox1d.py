"""The proximal step (3.11) for one set of 1-D particles, compiled: what the tabular WGF learner runs per update.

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
No autograd graph runs through the iterations, and the whole step (every dual solve, every gradient step) is one
call of loops compiled by numba (eager signatures, cached on disk): on 16 x 16 plans a numpy call costs more in
dispatch than in arithmetic, and a CliffWalk trial makes ~25,000 solves (benchmarks/wgf_update.py measures the
step against the autograd solver); the two agree to the autograd solver's own Sinkhorn accuracy
(tests/test_wgf_control.py).

Step convention: z <- z - lr * N * grad L (a per-particle step, as `wgf.prox_step`): L averages over particles.
"""

from __future__ import annotations

import math

import numba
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
COST_SCALE = -1.0  # eps_start's code for "the cost's scale, max C_ij" (None in the Python signatures)
_JIT = {"cache": True, "nogil": True}


def temperatures(eps: float, eps_start: float, scaling: float) -> list[float]:
    """eps_start, eps_start * scaling, ... down to eps (eps_start <= eps: eps alone)."""
    if not (eps > 0 and 0 < scaling < 1):
        raise ValueError("eps must be positive and scaling in (0, 1)")
    temps, e = [], eps_start
    while e > eps:
        temps.append(e)
        e *= scaling
    return temps + [eps]


# ---------------------------------------------------------------------- the dual of OT_eps (compiled)
# Dual potentials (f, g) of OT_eps between two uniform particle sets, kept between calls (warm start). The final
# temperature is solved by Newton's method on the marginal equations (the dual is smooth and strictly concave up to
# the shift f + c, g - c, which the step leaves alone), with plain Sinkhorn sweeps as the fallback: far below the
# cost's scale Sinkhorn's contraction is near 1 and it needs hundreds of sweeps, Newton a few steps.
@numba.njit(**_JIT)
def _c_transform(p, C, t, l):
    """-t log sum_j exp((p_j - C_ij) / t + l) for every row i of C (stabilised by the row's largest exponent): the
    potential one half-sweep of log-domain Sinkhorn gives the other side."""
    n, m = C.shape
    out = np.empty(n)
    for i in range(n):
        mx = -np.inf
        for j in range(m):
            mx = max(mx, (p[j] - C[i, j]) / t + l)
        acc = 0.0
        for j in range(m):
            acc += math.exp((p[j] - C[i, j]) / t + l - mx)
        out[i] = -t * (mx + math.log(acc))
    return out


@numba.njit(**_JIT)
def _sweeps(f, g, C, t, la, lb, k, symmetric):
    """k log-domain Sinkhorn sweeps at temperature t (symmetric: f = g at the optimum, the averaged update)."""
    for _ in range(k):
        if symmetric:
            f = 0.5 * (f + _c_transform(f, C, t, lb))
            g = f
        else:
            g = _c_transform(f, C.T, t, la)
            f = _c_transform(g, C, t, lb)
    return f, g


@numba.njit(**_JIT)
def _residual(f, g, C, eps, lab):
    """The plan, its marginals' residuals and the largest relative marginal error (inf where the plan
    overflows)."""
    n, m = C.shape
    K = np.empty((n, m))
    inv = 1.0 / eps
    kmax = -np.inf
    for i in range(n):
        for j in range(m):
            K[i, j] = (f[i] + g[j] - C[i, j]) * inv + lab
            kmax = max(kmax, K[i, j])
    if kmax > EXP_MAX:
        return K, np.zeros(n), np.zeros(m), np.inf
    P = np.exp(K)
    r1, r2 = P.sum(axis=1) - 1.0 / n, P.sum(axis=0) - 1.0 / m
    return P, r1, r2, max(np.abs(r1).max() * n, np.abs(r2).max() * m)


@numba.njit(**_JIT)
def _newton(P, r1, r2, eps, symmetric):
    """The Newton direction (df, dg) for the marginal equations P 1 = a, P' 1 = b, whose Jacobian in (f, g) is
    [[diag(P 1), P], [P', diag(P' 1)]] / eps. Non-symmetric: g eliminated (the Schur complement in f, whose null
    vector 1 is the shift (f + c, g - c); the right side is orthogonal to it, so adding 1 1' / n leaves the solution
    alone). Levenberg-Marquardt damping (RIDGE / n): where eps is far below the particles' gaps the plan is nearly
    a permutation, and each pair (f_i, g_pi(i)) is determined only through its sum."""
    n = len(r1)
    ridge = RIDGE / n
    if symmetric:  # f = g: d(P 1)_i / d f_k = (delta_ik (P 1)_i + P_ik) / eps, positive definite
        J = P.copy()
        for i in range(n):
            J[i, i] += r1[i] + 1.0 / n + ridge
        d = np.linalg.solve(J, -eps * r1)
        return d, d
    d1, d2 = r1 + 1.0 / n, r2 + 1.0 / len(r2) + ridge
    PD = P / d2
    S = (d1.mean() / n) - PD @ P.T
    for i in range(n):
        S[i, i] += d1[i] + ridge
    df = np.linalg.solve(S, PD @ (eps * r2) - eps * r1)
    return df, (-eps * r2 - P.T @ df) / d2


@numba.njit(**_JIT)
def _solve(x, y, f, g, warm, symmetric, eps, eps_start, scaling, marginal_tol):
    """(OT_eps(x, y), the plan P, f, g) at the final temperature eps. A cold start (or particles that moved too far
    for the old potentials) anneals from eps_start (COST_SCALE: max C_ij, as wgf.sinkhorn) down to eps; a warm one
    starts at eps."""
    n, m = len(x), len(y)
    la, lb = -math.log(n), -math.log(m)
    C = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            C[i, j] = (x[i] - y[j]) ** 2
    P, r1, r2, err = C, np.zeros(n), np.zeros(m), np.inf
    if warm:
        P, r1, r2, err = _residual(f, g, C, eps, la + lb)
    if err >= NEWTON_RADIUS:  # cold, or moved too far: anneal
        e = max(C.max(), eps) if eps_start == COST_SCALE else eps_start
        while e > eps:
            f, g = _sweeps(f, g, C, e, la, lb, SWEEPS_PER_TEMPERATURE, symmetric)
            e *= scaling
        f, g = _sweeps(f, g, C, eps, la, lb, 1, symmetric)
        P, r1, r2, err = _residual(f, g, C, eps, la + lb)
    for k in range(MAX_SWEEPS):  # sweeps while they contract fast (or until Newton's basin is reached)
        if err < marginal_tol or (k >= FAST_SWEEPS and err < NEWTON_RADIUS):
            break
        before = err
        f, g = _sweeps(f, g, C, eps, la, lb, 1, symmetric)
        P, r1, r2, err = _residual(f, g, C, eps, la + lb)
        if err > SWEEP_CONTRACTION * before and err < NEWTON_RADIUS:
            break  # slow: Newton from here
    for _ in range(NEWTON_STEPS):
        if err < marginal_tol:
            break
        df, dg = _newton(P, r1, r2, eps, symmetric)
        moved = False
        for _ in range(BACKTRACKS):  # damped: take the longest step that lowers the marginal error
            cP, c1, c2, cerr = _residual(f + df, g + dg, C, eps, la + lb)
            if cerr < err:
                f, g = f + df, g + dg
                P, r1, r2, err = cP, c1, c2, cerr
                moved = True
                break
            df, dg = 0.5 * df, 0.5 * dg
        if not moved:
            break
    if err >= marginal_tol:  # Newton did not settle (a far start): Sinkhorn, which always converges
        for _ in range(MAX_SWEEPS):
            f, g = _sweeps(f, g, C, eps, la, lb, 1, symmetric)
            P, r1, r2, err = _residual(f, g, C, eps, la + lb)
            if err < marginal_tol:
                break
    return f.mean() + g.mean() - eps * (P.sum() - 1.0), P, f, g  # the dual objective (8.11)


# ---------------------------------------------------------------------- the proximal step (compiled)
@numba.njit(**_JIT)
def _prox(z0, tz_sorted, h, eps, lr, max_steps, tol, eps_start, scaling, marginal_tol):
    """Gradient descent on L(z) = S_eps(z, z0) + 2 h F(z) from z0 (module docstring); returns (z, losses, steps)."""
    n = len(z0)
    zero = np.zeros(n)
    self_z0 = _solve(z0, z0, zero.copy(), zero.copy(), False, True, eps, eps_start, scaling, marginal_tol)[0]
    cf, cg, sf = zero.copy(), zero.copy(), zero.copy()
    warm = False

    z = z0.copy()
    losses = np.empty(max_steps + 1)
    steps = 0
    # loss_and_grad(z): the cross and symmetric duals warm-started from the previous call
    xy, P, cf, cg = _solve(z, z0, cf, cg, warm, False, eps, eps_start, scaling, marginal_tol)
    xx, Q, sf, _ = _solve(z, z, sf, sf, warm, True, eps, eps_start, scaling, marginal_tol)
    warm = True
    order = np.argsort(z, kind="mergesort")
    gap = np.empty(n)
    gap[order] = z[order] - tz_sorted
    loss = xy - 0.5 * (xx + self_z0) + 2.0 * h * 0.5 * np.mean(gap ** 2)
    grad = 2.0 * (P.sum(axis=1) * z - P @ z0) - 2.0 * (Q.sum(axis=1) * z - Q @ z) + 2.0 * h * gap / n
    while steps < max_steps:
        losses[steps] = loss
        steps += 1
        z_new = z - lr * n * grad
        xy, P, nf, ng = _solve(z_new, z0, cf, cg, warm, False, eps, eps_start, scaling, marginal_tol)
        xx, Q, nsf, _ = _solve(z_new, z_new, sf, sf, warm, True, eps, eps_start, scaling, marginal_tol)
        order = np.argsort(z_new, kind="mergesort")
        gap = np.empty(n)
        gap[order] = z_new[order] - tz_sorted
        new_loss = xy - 0.5 * (xx + self_z0) + 2.0 * h * 0.5 * np.mean(gap ** 2)
        cf, cg, sf = nf, ng, nsf  # the potentials are kept even when the step is undone (as the numpy solver did)
        if not np.isfinite(new_loss):
            break  # keep z: the step that broke it is not taken
        grad = 2.0 * (P.sum(axis=1) * z_new - P @ z0) - 2.0 * (Q.sum(axis=1) * z_new - Q @ z_new) \
            + 2.0 * h * gap / n
        z, loss = z_new, new_loss
        if abs(losses[steps - 1] - loss) < tol:
            break
    losses[steps] = loss
    return z, losses[:steps + 1], steps


# ---------------------------------------------------------------------- the Python interface
def _start(eps_start: float | None) -> float:
    return COST_SCALE if eps_start is None else float(eps_start)


def _checked(x) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.ndim != 1 or not np.all(np.isfinite(x)):
        raise ValueError("particles must be a finite 1-D array")
    return x


def ot_eps(x: np.ndarray, y: np.ndarray, eps: float, eps_start: float | None = None, scaling: float = 0.5,
           marginal_tol: float = 1e-9) -> float:
    """OT_eps(x, y) between uniform 1-D particle sets (cold start; for tests and one-off values)."""
    x, y = _checked(x), _checked(y)
    temperatures(eps, 1.0, scaling)  # checks eps and scaling
    return float(_solve(x, y, np.zeros(len(x)), np.zeros(len(y)), False, False, float(eps), _start(eps_start),
                        float(scaling), float(marginal_tol))[0])


def divergence(x: np.ndarray, y: np.ndarray, eps: float, eps_start: float | None = None, scaling: float = 0.5,
               marginal_tol: float = 1e-9) -> float:
    """The debiased Sinkhorn divergence S_eps(x, y) >= 0."""
    x, y = _checked(x), _checked(y)
    temperatures(eps, 1.0, scaling)
    args = (float(eps), _start(eps_start), float(scaling), float(marginal_tol))
    xy = _solve(x, y, np.zeros(len(x)), np.zeros(len(y)), False, False, *args)[0]
    xx = _solve(x, x, np.zeros(len(x)), np.zeros(len(x)), False, True, *args)[0]
    yy = _solve(y, y, np.zeros(len(y)), np.zeros(len(y)), False, True, *args)[0]
    return float(xy - 0.5 * (xx + yy))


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
    if max_steps < 0:
        raise ValueError("max_steps must be >= 0")
    temperatures(eps, 1.0, scaling)
    z, losses, steps = _prox(np.ascontiguousarray(z0), tz_sorted, float(h), float(eps), float(lr), int(max_steps),
                             float(tol), _start(eps_start), float(scaling), float(marginal_tol))
    return ProxResult(z, [float(v) for v in losses], int(steps))
