"""Fig. 5.2: SPGP-Sarsa's log likelihood relative to exact GP-Sarsa's as the number of pseudo inputs m grows,
before and after optimising their locations.

A fixed synthetic set: 100 transitions along a 1-D random-walk chain, values drawn from the prior N(0, K_qq),
rewards r = Gamma q + eps (gamma 0.9, sigma 0.1). For each m and each of S random subsets of the inputs used as
pseudo inputs, the ratio L_sparse / L_exact of the log marginal likelihoods (5.12 vs the exact one): a ratio
near 1 is a close approximation. Both are positive on the default chain (L_exact = +62 at seed 0: with sigma 0.1
the densities exceed 1), so a ratio above 1 is a sparse likelihood above the exact one (FITC's is no bound on it).
Z is optimised alone (the covariance parameters fixed).
Tests (95%): more pseudo inputs bring the ratio closer to 1, Spearman's rank correlation of m with |ratio - 1|
over every subset after optimisation (one-sided, negative); optimising helps, Wilcoxon's signed-rank test of
|ratio - 1| before against after, paired by subset, at each m.
"""

from __future__ import annotations

import numpy as np

from ..kernels import SEKernel
from ..spgp_sarsa import SPGPSarsa
from ..transition import Transition

T, GAMMA, NOISE = 100, 0.9, 0.1


def dataset(seed: int):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(0.0, 0.25, T + 1))[:, None]
    k = SEKernel([0], np.array([0.0, 0.0]))
    q = np.linalg.cholesky(k(x, x) + 1e-8 * np.eye(T + 1)) @ rng.normal(size=T + 1)
    trs = [Transition(x[i], float(q[i] - GAMMA * q[i + 1] + NOISE * rng.normal()), x[i + 1]) for i in range(T)]
    return x, trs


def exact_log_likelihood(x, trs) -> float:
    k = SEKernel([0], np.array([0.0, 0.0]))
    K = k(x, x)
    G = np.zeros((T, T + 1))
    G[np.arange(T), np.arange(T)] = 1.0
    G[np.arange(T), np.arange(1, T + 1)] = -GAMMA
    C = G @ K @ G.T + NOISE ** 2 * np.eye(T)
    L = np.linalg.cholesky(C)
    r = np.array([tr.r for tr in trs])
    a = np.linalg.solve(L, r)
    return float(-0.5 * (a @ a) - np.log(np.diag(L)).sum() - 0.5 * T * np.log(2 * np.pi))


def trial(job) -> tuple[int, float, float]:
    seed, m, subset_seed = job
    x, trs = dataset(seed)
    exact = exact_log_likelihood(x, trs)
    idx = np.random.default_rng(subset_seed).choice(T + 1, size=m, replace=False)
    sp = SPGPSarsa(SEKernel([0], np.array([0.0, 0.0])), x[idx], gamma=GAMMA, noise_std=NOISE, capacity=T)
    for tr in trs:
        sp.update(tr)
    before = sp.log_marginal_likelihood()
    sp.fit(max_iter=100, only_z=True)
    after = sp.log_marginal_likelihood()
    return m, before / exact, after / exact


def main(argv: list[str] | None = None) -> list:
    """The figure: its sweep, claim table and drawing (figures/fig5_2.py, outside this trial's code hash)."""
    from .figures import fig5_2 as figure

    return figure.main(argv)


if __name__ == "__main__":
    main()
