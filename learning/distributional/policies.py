"""Policies over return distributions (dissertation 3.2, 3.4, 7.2.2). Each takes the atoms Z (n_actions, n) of
one state, in any order, and a seeded Generator, and returns an action index.

- greedy on the mean, epsilon-greedy;
- SSD (Proposition 1, eq. 3.5): a dominates b in the second order iff the partial sums of its sorted atoms are
  never below b's. A_SSD = the actions that dominate every other; when it is empty, uniform among the greedy
  actions (ERRATA: (3.5) at j = n is the mean, so SSD only departs from greedy at exact mean ties);
- tolerance-SSD (the seed's future work, 7.2.2; new in murk): dominance up to a margin m in return units,
  (1/n) sum_{i<=j} z_a[i] >= (1/n) sum_{i<=j} z_b[i] - m for all j, so an action whose mean trails by less than m
  but whose lower tail is better still counts; among the actions that m-dominate all others, the highest mean;
  margin 0 is plain SSD;
- CVaR_alpha: the mean of the worst alpha fraction of the atoms (fractional at the boundary), maximised.
"""

from __future__ import annotations

import math

import numpy as np


def _check(Z: np.ndarray) -> np.ndarray:
    Z = np.asarray(Z, dtype=float)
    if Z.ndim != 2 or Z.shape[0] < 1 or Z.shape[1] < 1:
        raise ValueError("atoms must be (n_actions, n)")
    if not np.all(np.isfinite(Z)):
        raise ValueError("atoms must be finite")
    return Z


def _argmax_random(v: np.ndarray, rng: np.random.Generator) -> int:
    best = np.flatnonzero(v == v.max())
    return int(best[rng.integers(len(best))]) if len(best) > 1 else int(best[0])


def greedy(Z, rng: np.random.Generator) -> int:
    return _argmax_random(_check(Z).mean(1), rng)


def epsilon_greedy(Z, rng: np.random.Generator, epsilon: float = 0.1) -> int:
    Z = _check(Z)
    return int(rng.integers(len(Z))) if rng.random() < epsilon else greedy(Z, rng)


def partial_sums(Z) -> np.ndarray:
    """(1/n) sum_{i<=j} z[i] of the sorted atoms, per action: (n_actions, n)."""
    Z = _check(Z)
    return np.cumsum(np.sort(Z, axis=1), axis=1) / Z.shape[1]


def dominates(za, zb, margin: float = 0.0) -> bool:
    """Proposition 1 (with a tolerance margin >= 0): does the atom set za dominate zb in the second order?"""
    s = partial_sums(np.stack([np.asarray(za, float), np.asarray(zb, float)]))
    return bool(np.all(s[0] >= s[1] - margin - 1e-12 * (1.0 + np.abs(s[1]))))


def dominant_set(Z, margin: float = 0.0) -> np.ndarray:
    """The actions that (margin-)dominate every other action."""
    S = partial_sums(Z)
    ok = np.all(S[:, None, :] >= S[None, :, :] - margin - 1e-12 * (1.0 + np.abs(S[None, :, :])), axis=2)
    np.fill_diagonal(ok, True)
    return np.flatnonzero(ok.all(1))


def ssd(Z, rng: np.random.Generator, margin: float = 0.0) -> int:
    """The SSD policy (margin 0) or tolerance-SSD (margin > 0)."""
    if margin < 0:
        raise ValueError("the tolerance margin must be >= 0")
    Z = _check(Z)
    dom = dominant_set(Z, margin)
    if len(dom) == 0:
        return greedy(Z, rng)
    means = Z.mean(1)[dom]
    return int(dom[_argmax_random(means, rng)])


def ssd_classification(Z, margin: float = 0.0) -> int:
    """The action that dominates all others, or -1 when none does (what the logs record at the split vertex)."""
    dom = dominant_set(Z, margin)
    return int(dom[0]) if len(dom) == 1 else -1


def cvar(z, alpha: float) -> float:
    """CVaR_alpha of the uniform distribution on the atoms z: (1/alpha) int_0^alpha F^-1(u) du."""
    if not 0.0 < alpha <= 1.0:
        raise ValueError("alpha must be in (0, 1]")
    z = np.sort(np.asarray(z, dtype=float))
    n = len(z)
    k = math.ceil(alpha * n - 1e-12)  # atoms wholly or partly inside the alpha tail
    full = z[: k - 1].sum() / n
    return float((full + (alpha - (k - 1) / n) * z[k - 1]) / alpha)


def cvar_policy(Z, rng: np.random.Generator, alpha: float = 0.25) -> int:
    Z = _check(Z)
    return _argmax_random(np.array([cvar(z, alpha) for z in Z]), rng)
