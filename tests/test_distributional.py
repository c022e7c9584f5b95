"""Chapter 3-4 mechanisms: SSD (Proposition 1) against its integral definition, tolerance-SSD, CVaR, and tabular
QTD recovering analytic quantiles."""

import numpy as np
import pytest
from scipy.stats import norm

from learning.distributional import policies as P
from learning.distributional.qtd import LinearQTD, TabularQTD, quantile_levels


def integral_ssd(za, zb) -> bool:
    """Second-order dominance by definition: int_{-inf}^t F_a <= int_{-inf}^t F_b for all t. For uniform atoms
    the integral is (1/n) sum_i max(t - z_i, 0), piecewise linear with kinks at the atoms: checking them suffices."""
    ts = np.union1d(za, zb)
    ia = np.maximum(ts[:, None] - np.asarray(za)[None], 0).mean(1)
    ib = np.maximum(ts[:, None] - np.asarray(zb)[None], 0).mean(1)
    return bool(np.all(ia <= ib + 1e-12))


def test_fig_3_2_cases():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    assert P.dominates(x, x - 0.5) and not P.dominates(x - 0.5, x)  # a: first order (a shift) implies second
    det, risky = np.zeros(4), np.array([-1.0, -1.0, 1.0, 1.0])
    assert P.dominates(det, risky) and not P.dominates(risky, det)  # b: second order, not first
    a, b = np.array([-1.0, -1.0, 3.0, 3.0]), np.array([0.0, 0.0, 1.0, 1.0])
    assert not P.dominates(a, b) and not P.dominates(b, a)  # c: neither
    rng = np.random.default_rng(0)
    assert P.ssd(np.stack([risky, det]), rng) == 1
    assert P.ssd_classification(np.stack([a, b])) == -1


def test_proposition_1_matches_the_integral_definition():
    rng = np.random.default_rng(1)
    outcomes = []
    for _ in range(2000):
        n = int(rng.integers(2, 12))
        za = rng.normal(size=n)
        kind = rng.integers(3)
        if kind == 0:  # a mean-preserving spread plus a small shift: dominance either way or none
            zb = za + rng.normal(scale=rng.uniform(0.1, 2.0), size=n) - rng.uniform(-0.3, 0.6)
        elif kind == 1:
            zb = np.mean(za) + 0.5 * (za - np.mean(za)) + rng.uniform(-0.2, 0.2)
        else:
            zb = rng.normal(size=n)
        prop = P.dominates(za, zb)
        assert prop == integral_ssd(za, zb)
        outcomes.append(prop)
    assert 0.05 < np.mean(outcomes) < 0.95  # both answers were exercised


def test_tolerance_ssd_at_zero_margin_is_ssd():
    rng = np.random.default_rng(2)
    for _ in range(300):
        Z = rng.normal(size=(3, 8))
        if rng.random() < 0.5:
            Z[1] = Z[0].mean() + 0.3 * (Z[0] - Z[0].mean())
        assert np.array_equal(P.dominant_set(Z, 0.0), P.dominant_set(Z))
        s = np.random.default_rng(7)
        t = np.random.default_rng(7)
        assert P.ssd(Z, s, margin=0.0) == P.ssd(Z, t)


def test_a_hair_below_greedy_ssd_and_tolerance_ssd():
    """ERRATA: with learned means a hair apart, SSD equals greedy; tolerance-SSD with a margin above the gap picks
    the deterministic action, with a margin below it does not."""
    gap = 1e-3
    stochastic = np.array([-3.0, -1.0, 1.0, 3.0])  # mean 0
    deterministic = np.full(4, -gap)
    Z = np.stack([deterministic, stochastic])
    rng = np.random.default_rng(3)
    assert P.greedy(Z, rng) == 1
    assert P.ssd(Z, rng) == 1
    assert P.ssd(Z, rng, margin=2 * gap) == 0
    assert P.ssd(Z, rng, margin=0.5 * gap) == 1


def test_cvar_against_a_direct_computation():
    rng = np.random.default_rng(4)
    for _ in range(200):
        n = int(rng.integers(1, 20))
        z = rng.normal(size=n)
        alpha = float(rng.uniform(0.01, 1.0))
        # direct: expand each atom into 10,000 equal copies and average the worst alpha fraction
        reps = 10000
        big = np.repeat(np.sort(z), reps)
        m = alpha * len(big)
        k = int(np.floor(m))
        direct = (big[:k].sum() + (m - k) * big[k if k < len(big) else -1]) / m
        assert P.cvar(z, alpha) == pytest.approx(direct, abs=1e-9)
    assert P.cvar(np.array([1.0, 2.0, 3.0, 4.0]), 0.25) == 1.0
    assert P.cvar(np.array([1.0, 2.0, 3.0, 4.0]), 1.0) == 2.5
    Z = np.stack([np.array([-10.0, 5.0, 5.0, 5.0]), np.array([0.0, 1.0, 1.0, 1.0])])
    assert P.cvar_policy(Z, rng, alpha=0.25) == 1 and P.greedy(Z, rng) == 0


def test_policies_refuse_bad_atoms():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        P.greedy(np.array([[np.nan, 1.0]]), rng)
    with pytest.raises(ValueError):
        P.ssd(np.zeros((2, 3)), rng, margin=-1.0)


@pytest.mark.slow
def test_tabular_qtd_two_state_chain_recovers_the_analytic_quantiles():
    """s0 -> s1 with reward 0, s1 -> terminal with reward N(1, 0.5^2): the return from s1 has quantiles
    1 + 0.5 Phi^-1(tau_i), from s0 gamma times those. Constant step 0.01 over 60k visits: tolerance 0.06."""
    n, gamma = 8, 0.9
    q = TabularQTD(2, 1, n, gamma=gamma, alpha=0.01)
    rng = np.random.default_rng(5)
    for _ in range(60000):
        q.step(0, 0, 0.0, 1, 0)
        q.step(1, 0, float(rng.normal(1.0, 0.5)), 0, 0, done=True)
    expect = 1.0 + 0.5 * norm.ppf(quantile_levels(n))
    assert np.allclose(np.sort(q.state_atoms(1, 0)), expect, atol=0.06)
    assert np.allclose(np.sort(q.state_atoms(0, 0)), gamma * expect, atol=0.06)


def test_linear_qtd_sparse_equals_dense_and_plain():
    """The torch sparse path, the dense path and the plain numpy path make the same update."""
    dim, rng = 50, np.random.default_rng(6)
    a, b, c = (LinearQTD(dim, 2, 4, gamma=0.9, alpha=0.05) for _ in range(3))
    for _ in range(200):
        x = np.sort(rng.choice(dim, 6, replace=False)).astype(np.int64)
        x2 = np.sort(rng.choice(dim, 6, replace=False)).astype(np.int64)
        act, act2, r = int(rng.integers(2)), int(rng.integers(2)), float(rng.normal())
        dx, dx2 = np.zeros(dim), np.zeros(dim)
        dx[x], dx2[x2] = 1.0, 1.0
        a.update(x, act, r, x2, act2)
        b.update(dx, act, r, dx2, act2)
        c.update_plain(x, act, r, x2, act2)
    assert np.allclose(a.W.numpy(), b.W.numpy(), atol=1e-5)
    assert np.allclose(a.W.numpy(), c.W.numpy(), atol=1e-5)
    with pytest.raises(ValueError):
        a.update(x, 0, float("nan"), x2, 0)


@pytest.mark.parametrize("policy", ["greedy", "ssd", "tolerance"])
def test_continual_update_equals_update_with_the_target_policy(policy):
    """The loop's hot path (atoms at x carried from the previous step, one gather, one scatter-add) makes the same
    choices (the same draws) and the same weights as update() with a' from the policies module, terminal steps
    included, when consecutive observations share features (a third of the steps repeat x: braking)."""
    from learning.distributional.continual import chooser

    dim, rng = 40, np.random.default_rng(8)
    a, b = LinearQTD(dim, 2, 4, gamma=0.9, alpha=0.05), LinearQTD(dim, 2, 4, gamma=0.9, alpha=0.05)
    r1, r2 = np.random.default_rng(1), np.random.default_rng(1)
    choose = chooser(policy, 0.05, r1)
    x = np.sort(rng.choice(dim, 5, replace=False)).astype(np.int64)
    for t in range(300):
        x2 = np.sort(rng.choice(dim, 5, replace=False)).astype(np.int64) if t % 3 else x.copy()
        act, r, done = int(rng.integers(2)), float(rng.normal()), t % 7 == 0
        a2 = a.continual_update(x, act, r, x2, done, choose)
        Z = b.all_atoms(x2)
        assert a2 == (P.greedy(Z, r2) if policy == "greedy" else P.ssd(Z, r2, 0.05 if policy == "tolerance" else 0))
        b.update(x, act, r, x2, a2, done=done)
        x = x2
    assert np.allclose(a.W.numpy(), b.W.numpy(), atol=1e-5)


def test_tabular_continual_update_equals_update():
    from learning.distributional.continual import chooser

    rng = np.random.default_rng(3)
    a, b = TabularQTD(6, 2, 8, gamma=0.9, alpha=0.1), TabularQTD(6, 2, 8, gamma=0.9, alpha=0.1)
    r1, r2 = np.random.default_rng(4), np.random.default_rng(4)
    choose, s = chooser("ssd", 0.0, r1), 0
    for t in range(500):
        s2, act, r, done = int(rng.integers(6)), int(rng.integers(2)), float(rng.normal()), t % 5 == 0
        a2 = a.continual_update(np.array([s]), act, r, np.array([s2]), done, choose)
        assert a2 == P.ssd(b.all_atoms(np.array([s2])), r2)
        b.step(s, act, r, s2, a2, done)
        s = s2
    assert np.allclose(a.W.numpy(), b.W.numpy(), atol=1e-5)
