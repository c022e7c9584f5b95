"""Chapter 6 mechanisms behind the reproductions: the EM stopping rules, each output's fit independent
of the others (what kept the AUV's 12-output fit from going astray), the variants' common random numbers, and the
claim rows' statistical verdicts. The seed's claims themselves are results (docs/results/chapter6.md), not tests."""

import numpy as np
import pytest
from test_hetero_gp import williams

from learning.experiments.ch6_setups import SETUPS, VARIANTS
from learning.experiments.claim_tests import greater_independent, greater_paired
from learning.hetero_gp import EMRule, HeteroscedasticGP
from learning.model_based_pg import DeltaModel, crn_returns


def test_the_seeds_rule_is_euclidean_on_theta_and_ignores_z():
    rule, fast = EMRule.seed(), EMRule(tol=1e-4, max_iter=5)
    assert (rule.tol, rule.max_iter, rule.norm) == (1e-4, 1000, "euclid")
    before, after = np.zeros(4), np.full(4, 0.6e-4)  # max-norm 0.6e-4, Euclidean 1.2e-4
    assert rule.step(before, after) == pytest.approx(1.2e-4) and fast.step(before, after) == pytest.approx(0.6e-4)
    assert not rule.converged(rule.step(before, after), z_step=0.0)
    assert fast.converged(fast.step(before, after), z_step=0.0)
    assert rule.converged(0.5e-4, z_step=10.0) and not fast.converged(0.5e-4, z_step=10.0)  # z: the max rule only
    with pytest.raises(ValueError):
        EMRule(norm="l1")


def test_em_stops_at_the_first_iteration_whose_step_is_below_tol_or_at_the_cap():
    X, y, tr, _ = williams()
    diag = HeteroscedasticGP([0], 1, em=EMRule.seed(max_iter=200)).fit(X[tr], y[tr, None])
    trace = np.array(diag.em_trace)
    print(f"seed rule on Williams: {diag.em_iterations} iterations, last steps {trace[-3:]}")
    assert diag.converged and len(trace) == diag.em_iterations < 200
    assert trace[-1] < 1e-4 and np.all(trace[:-1] >= 1e-4)
    capped = HeteroscedasticGP([0], 1, em=EMRule.seed(max_iter=3)).fit(X[tr], y[tr, None])
    assert capped.em_iterations == 3 and not capped.converged and np.all(np.array(capped.em_trace) >= 1e-4)


def test_each_outputs_fit_is_independent_of_the_other_outputs():
    """The AUV guard: one output's hyperparameters come from its own optimisation, whatever the other outputs are.
    One L-BFGS over all outputs at once let the steps that suit a noise-free output (the AUV's attitude and rates,
    noise at the floor, condition numbers ~1e8) throw the x output into the white-noise mode at N = 20."""
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(20, 80, 120), rng.uniform(-1, 1, 120)])
    pos = X[:, 0] + 2.0 * X[:, 1] + rng.normal(0, 1 + 0.05 * (X[:, 0] - 20), 120)  # an offset, noisy position
    rate = np.sin(X[:, 1] * 3.0)  # observed exactly: its noise goes to the floor
    rule = EMRule(tol=0.05, max_iter=3)
    both = HeteroscedasticGP([0, 1], 2, init_length=10.0, init_signal=10.0, init_noise=1.0, em=rule)
    alone = HeteroscedasticGP([0, 1], 1, init_length=10.0, init_signal=10.0, init_noise=1.0, em=rule)
    both.fit(X, np.column_stack([pos, rate]))
    alone.fit(X, pos[:, None])
    q = np.column_stack([np.linspace(25, 75, 9), np.linspace(-0.8, 0.8, 9)])
    assert np.array_equal(both.f_params[0], alone.f_params[0])
    assert np.allclose(both.predict(q)[0][:, 0], alone.predict(q)[0][:, 0], rtol=0, atol=1e-9)
    cond = both.condition_numbers()
    assert len(cond) == 2 and all(np.isfinite(c) and c >= 1 for c in cond)
    assert cond[1] > cond[0]  # the noise-free output is the ill-conditioned one


def test_common_random_numbers_give_equal_returns_to_equal_parameters():
    s = SETUPS["point"]
    model = s.model(True, EMRule(tol=0.05, max_iter=1, start_iter=10), VARIANTS["fixes"])
    assert isinstance(model, DeltaModel) and model.inner.min_length[4] == pytest.approx(1.0)
    rng = np.random.default_rng(1)
    env = s.make_world()
    X, Y = [], []
    for k in range(3):
        o, _ = env.reset(seed=k, start=s.start(rng))
        for _ in range(10):
            a = s.action(s.theta0, o)
            o2, *_ = env.step(a)
            X.append(np.concatenate([o, a]))
            Y.append(o2)
            o = o2
    model.fit(np.array(X), np.array(Y))
    thetas = np.repeat(s.theta0[None], 4, axis=0)
    o0 = np.repeat(np.array(X)[:2, :4], 2, axis=0)[[0, 2, 0, 2]]  # halves share their starts
    for latent in (False, True):
        g = crn_returns(model, s.action, thetas, o0, 5, s.goal, s.pos, np.random.default_rng(2), latent=latent)
        assert np.array_equal(g[:2], g[2:])  # the pair differs only by its parameters, and here they are equal
        g = crn_returns(model, s.action, thetas, o0, 5, s.goal, s.pos, np.random.default_rng(2), latent=latent,
                        common=False)
        assert not np.array_equal(g[:2], g[2:])


def test_claim_verdicts_separate_ties_from_differences():
    rng = np.random.default_rng(0)
    a, b = rng.normal(1.0, 0.1, 10), rng.normal(0.0, 0.1, 10)
    assert greater_independent(a, b)[0] == "holds" and greater_independent(b, a)[0] == "does not hold"
    assert greater_independent(a, rng.normal(1.0, 0.1, 10))[0] == "not separated"
    assert greater_independent(a[:2], b[:2])[0] == "not separated"  # too few trials to separate anything
    assert greater_paired(a, a - 0.5)[0] == "holds" and greater_paired(a - 0.5, a)[0] == "does not hold"
    assert greater_paired(a, a)[0] == "not separated" and greater_paired(a[:5], b[:5])[0] == "not separated"
    verdict, line = greater_independent(a, b, "of x")
    assert "Mann-Whitney U of x, two-sided, p = " in line and "n = 10 vs 10" in line
