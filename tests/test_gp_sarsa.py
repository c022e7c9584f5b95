"""GP-Sarsa family (dissertation ch. 5): exactness relations, episodic chains, persistence, gradients, fitting and
bad input. Mechanisms only; the dissertation's claims live in `murk reproduce fig5_*`."""

import numpy as np
import pytest

from learning.gp_sarsa import FactorFull, GPSarsa, bytes_for, capacity_for
from learning.kernels import Featurizer, SEKernel
from learning.lowrank_gp_sarsa import LowRankGPSarsa
from learning.spgp_sarsa import FIT_GTOL, SPGPSarsa
from learning.transition import Transition


def chains(rng, n_chains=3, length=12, dim=2):
    """Random-walk chains of (x, r, x'); the last transition of each chain but one is terminal."""
    out = []
    for c in range(n_chains):
        x = rng.normal(size=dim)
        for i in range(length):
            xn = x + 0.4 * rng.normal(size=dim)
            out.append(Transition(x, float(np.sin(x[0]) + 0.1 * rng.normal()), xn,
                                  terminal=(i == length - 1 and c < n_chains - 1)))
            x = xn
    return out


def kernel(dim=2, ls=0.8):
    return SEKernel(list(range(dim)), np.array([np.log(ls)] * dim + [0.0]))


def chain_inputs(trs):
    """Every input of the chains, each chain's last (s', a') included."""
    pts = []
    for i, tr in enumerate(trs):
        if i == 0 or not np.array_equal(trs[i - 1].x_next, tr.x):
            pts.append(tr.x)
        pts.append(tr.x_next)
    return np.array(pts)


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    return chains(rng), rng.normal(size=(25, 2)) * 1.2


def test_spgp_with_every_chain_input_as_pseudo_input_equals_exact(data):
    trs, Xq = data  # length scale 0.4 against steps of 0.4: K_qq is well conditioned
    exact = GPSarsa(kernel(ls=0.4), 2, gamma=0.9, noise_std=0.3)
    spgp = SPGPSarsa(kernel(ls=0.4), chain_inputs(trs), gamma=0.9, noise_std=0.3)
    for tr in trs:
        exact.update(tr)
        spgp.update(tr)
    me, ve = exact.predict(Xq)
    ms, vs = spgp.predict(Xq)
    assert np.allclose(ms, me, rtol=1e-6, atol=1e-9) and np.allclose(vs, ve, rtol=1e-6, atol=1e-9)
    spgp.rebuild()  # the batch rebuild gives the same statistics as the rank-1 updates
    ms2, vs2 = spgp.predict(Xq)
    assert np.allclose(ms2, me, rtol=1e-6, atol=1e-9) and np.allclose(vs2, ve, rtol=1e-6, atol=1e-9)


def dense_reference(trs, kern, gamma, noise_var):
    """K_rr + sigma^2 I built whole from (5.3) and its fresh Cholesky factor, y = L^-1 r, alpha = C^-1 r."""
    X = np.stack([tr.x for tr in trs])
    Xn = np.stack([tr.x_next for tr in trs])
    g = np.array([0.0 if tr.terminal else gamma for tr in trs])
    r = np.array([tr.r for tr in trs])
    C = kern(X, X) - g[None, :] * kern(X, Xn) - g[:, None] * kern(Xn, X) + np.outer(g, g) * kern(Xn, Xn)
    C += (noise_var + 1e-9 * kern.signal_var) * np.eye(len(trs))
    L = np.linalg.cholesky(C)
    return X, Xn, g, L, np.linalg.solve(L, r), np.linalg.solve(C, r)


def test_exact_incremental_update_equals_a_fresh_cholesky_solve(data):
    """Row appends on the packed factor, the incremental forward solve and the lazy backward solve give the
    factor, L^-1 r, C^-1 r and the posterior moments of one Cholesky of the whole matrix (three chains, two of
    them ended by a terminal transition)."""
    trs, Xq = data
    exact = GPSarsa(kernel(), 2, gamma=0.9, noise_std=0.3, capacity=len(trs))
    for i, tr in enumerate(trs):
        exact.update(tr)
        if i in (0, 11, 20):  # asking for a mean half-way must not change what follows
            exact.predict_mean(Xq)
    X, Xn, g, L, y, alpha = dense_reference(trs, kernel(), 0.9, 0.09)
    assert np.allclose(exact.factor(), L, rtol=1e-10, atol=1e-12)
    assert np.allclose(exact.y[: exact.t], y, rtol=1e-9, atol=1e-11)
    assert np.allclose(exact.alpha, alpha, rtol=1e-8, atol=1e-10)
    k = kernel()
    Kr = k(X, Xq) - g[:, None] * k(Xn, Xq)
    mean, var = exact.predict(Xq)
    V = np.linalg.solve(L, Kr)
    assert np.allclose(mean, Kr.T @ alpha, rtol=1e-8, atol=1e-10)
    assert np.allclose(var, k.diag(Xq) - (V * V).sum(0), rtol=1e-8, atol=1e-10)
    assert np.array_equal(exact.predict_mean(Xq), mean)
    batch = GPSarsa(kernel(), 2, gamma=0.9, noise_std=0.3, capacity=len(trs))
    batch.extend(trs)  # one dense Cholesky
    assert np.allclose(batch.factor(), L, rtol=1e-10, atol=1e-12)
    assert np.allclose(batch.predict(Xq)[0], mean, rtol=1e-8, atol=1e-10)


def test_exact_buffers_are_allocated_once_up_to_the_memory_cap(data):
    trs, Xq = data
    cap = bytes_for(20, 2)
    exact = GPSarsa(kernel(), 2, gamma=0.9, noise_std=0.3, memory_cap=cap)
    assert exact.capacity == capacity_for(cap, 2) == 20
    assert bytes_for(capacity_for(1e9, 6), 6) <= 1e9 < bytes_for(capacity_for(1e9, 6) + 1, 6)
    buffers = [exact.P, exact.X, exact.y]
    for tr in trs[:20]:
        exact.update(tr)
    assert exact.full and all(a is b for a, b in zip(buffers, [exact.P, exact.X, exact.y], strict=True))
    before = exact.predict(Xq)
    with pytest.raises(FactorFull, match="capacity of 20"):
        exact.update(trs[20])
    after = exact.predict(Xq)
    assert exact.t == 20 and np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    with pytest.raises(ValueError, match="over memory_cap"):
        GPSarsa(kernel(), 2, capacity=21, memory_cap=cap)


def test_every_learner_predicts_the_same_mean_alone(data):
    trs, Xq = data
    learners = (GPSarsa(kernel(), 2, 0.9, 0.3), SPGPSarsa(kernel(), np.random.default_rng(1).normal(size=(6, 2)), 0.9,
                                                          0.3), LowRankGPSarsa(kernel(), 2, 0.1, 0.9, 0.3))
    for learner in learners:
        assert np.array_equal(learner.predict_mean(Xq), learner.predict(Xq)[0])  # before any data: the prior
        for tr in trs:
            learner.update(tr)
        assert np.array_equal(learner.predict_mean(Xq), learner.predict(Xq)[0])


def test_exact_reads_the_dense_factor_files_of_its_first_version(data, tmp_path):
    trs, Xq = data
    a = GPSarsa(kernel(), 2, 0.9, 0.3)
    for tr in trs:
        a.update(tr)
    meta, z = a.to_arrays()
    old = {"dim": meta["dim"], "gamma": meta["gamma"], "noise_var": meta["noise_var"], "groups": meta["groups"]}
    old_z = dict(X=z["X"], Xn=z["Xn"], g=z["g"], r=z["r"], L=a.factor(), alpha=a.alpha, log_params=z["log_params"])
    b = GPSarsa.from_arrays(old, old_z)
    assert np.allclose(b.predict(Xq)[0], a.predict(Xq)[0], rtol=1e-10) and b.capacity >= a.t


def test_lowrank_with_nu_to_zero_equals_exact(data):
    trs, Xq = data
    exact = GPSarsa(kernel(), 2, gamma=0.9, noise_std=0.3)
    low = LowRankGPSarsa(kernel(), 2, nu=1e-12, gamma=0.9, noise_std=0.3)
    for tr in trs:
        exact.update(tr)
        low.update(tr)
    me, ve = exact.predict(Xq)
    ml, vl = low.predict(Xq)
    assert low.retention == 1.0
    assert np.allclose(ml, me, rtol=1e-6, atol=1e-8) and np.allclose(vl, ve, rtol=1e-6, atol=1e-8)
    coarse = LowRankGPSarsa(kernel(), 2, nu=0.5, gamma=0.9, noise_std=0.3)
    for tr in trs:
        coarse.update(tr)
    assert 0 < coarse.retention < 1.0


def test_lowrank_running_inverse_equals_a_fresh_one():
    """Sherman-Morrison on (I + L'SL)^-1 across dictionary growth and a refresh agrees with the inverse built from
    S and L afresh, and with the dense posterior Sigma = L (I + L'SL)^-1 L'."""
    low = LowRankGPSarsa(kernel(), 2, 0.05, 0.9, 0.3)
    for tr in chains(np.random.default_rng(4), n_chains=4, length=160):  # 640 transitions: one refresh at 500
        low.update(tr)
    assert 10 < len(low.D) < 640 and low._since_refresh == 140
    A = np.eye(len(low.D)) + low.L.T @ low.S @ low.L
    assert np.allclose(low.Ainv @ A, np.eye(len(low.D)), atol=1e-8)
    Xq = np.random.default_rng(5).normal(size=(7, 2))
    Sigma = low.L @ np.linalg.solve(A, low.L.T)
    Kinv_k = np.linalg.solve(low.L @ low.L.T, kernel()(low.D, Xq))
    mean, var = low.predict(Xq)
    assert np.allclose(mean, Kinv_k.T @ (Sigma @ low.b), rtol=1e-7, atol=1e-9)
    kq = kernel()(low.D, Xq)
    assert np.allclose(var, 1.0 - (kq * Kinv_k).sum(0) + (Kinv_k * (Sigma @ Kinv_k)).sum(0), rtol=1e-6, atol=1e-8)


def test_terminal_transitions_do_not_bootstrap():
    """A terminal chain of one transition: Q(x) is observed directly through r = Q(x) + eps."""
    x, xn = np.array([0.0, 0.0]), np.array([5.0, 5.0])
    for learner in (GPSarsa(kernel(), 2, 0.9, 0.1), SPGPSarsa(kernel(), np.array([x, xn]), 0.9, 0.1),
                    LowRankGPSarsa(kernel(), 2, 1e-12, 0.9, 0.1)):
        learner.update(Transition(x, 2.0, xn, terminal=True))
        m, _ = learner.predict(x[None])
        assert m[0] == pytest.approx(2.0 / (1 + 0.01), rel=1e-5)  # sigma_f^2 / (sigma_f^2 + sigma^2) * r


@pytest.mark.parametrize("cls", ["gp", "spgp", "low"])
def test_save_load_round_trips_exactly(data, tmp_path, cls):
    trs, Xq = data
    make = {"gp": lambda: GPSarsa(kernel(), 2, 0.9, 0.3),
            "spgp": lambda: SPGPSarsa(kernel(), np.random.default_rng(1).normal(size=(6, 2)), 0.9, 0.3),
            "low": lambda: LowRankGPSarsa(kernel(), 2, 0.1, 0.9, 0.3)}[cls]
    a = make()
    for tr in trs[:20]:
        a.update(tr)
    path = tmp_path / "learner.npz"
    a.save(str(path))
    b = type(a).load(str(path))
    for tr in trs[20:]:
        a.update(tr)
        b.update(tr)
    assert np.array_equal(a.predict(Xq)[0], b.predict(Xq)[0]) and np.array_equal(a.predict(Xq)[1], b.predict(Xq)[1])
    with pytest.raises(ValueError, match="not"):
        (GPSarsa if cls != "gp" else SPGPSarsa).load(str(path))


def test_marginal_likelihood_gradient_matches_finite_differences(data):
    trs, _ = data
    spgp = SPGPSarsa(kernel(), np.random.default_rng(2).normal(size=(5, 2)), gamma=0.9, noise_std=0.4)
    for tr in trs:
        spgp.update(tr)
    theta = spgp._pack()
    _, grad = spgp.log_marginal_likelihood(theta, grad=True)
    eps = 1e-6
    for i in range(len(theta)):  # kernel log-params, log noise, every coordinate of Z
        e = np.zeros_like(theta)
        e[i] = eps
        fd = (spgp.log_marginal_likelihood(theta + e) - spgp.log_marginal_likelihood(theta - e)) / (2 * eps)
        assert grad[i] == pytest.approx(fd, rel=1e-5, abs=1e-6), i


def test_the_sparse_likelihood_with_every_input_as_a_pseudo_input_is_the_exact_one():
    """With Z = every input, Q = K and Lambda = the noise: (5.12) is exact GP-Sarsa's likelihood. On fig5_2's random
    walk (101 inputs, many near-duplicates: cond K_ZZ ~9e18) the K_ZZ + B^T Lambda^-1 B form gave -2.30 x the exact
    value; the whitened form I + V Lambda^-1 V^T gives it to 1e-6, and the gradient stays finite."""
    from learning.experiments.fig5_2 import GAMMA, NOISE, T, dataset, exact_log_likelihood

    x, trs = dataset(0)
    exact = exact_log_likelihood(x, trs)
    for idx in (np.arange(T + 1), np.random.default_rng(1040).choice(T + 1, size=40, replace=False)):
        sp = SPGPSarsa(SEKernel([0], np.array([0.0, 0.0])), x[idx], gamma=GAMMA, noise_std=NOISE, capacity=T)
        for tr in trs:
            sp.update(tr)
        if len(idx) == T + 1:
            assert sp.log_marginal_likelihood() == pytest.approx(exact, rel=1e-6)
        else:  # 40 of them along a walk at length scale 1: the sparse likelihood is the exact one to 0.1%
            assert sp.log_marginal_likelihood() == pytest.approx(exact, rel=1e-3)
        assert np.all(np.isfinite(sp.log_marginal_likelihood(grad=True)[1]))


def test_fit_improves_the_objective_and_ends_at_a_stationary_point(data):
    trs, _ = data
    spgp = SPGPSarsa(kernel(ls=2.0), np.random.default_rng(3).normal(size=(5, 2)), gamma=0.9, noise_std=1.0)
    for tr in trs:
        spgp.update(tr)
    res = spgp.fit(max_iter=500)
    assert res.objective_after > res.objective_before
    assert res.projected_grad < FIT_GTOL * 10, res  # L-BFGS-B stops at gtol on the projected gradient
    m, v = spgp.predict(np.zeros((1, 2)))
    assert np.isfinite(m).all() and (v > 0).all()


def test_robustness_duplicates_tiny_length_scale_bad_rewards():
    x = np.array([0.3, -0.2])
    dup = [Transition(x, 1.0, x, terminal=False) for _ in range(30)]
    for learner in (GPSarsa(kernel(), 2, 0.9, 0.1), SPGPSarsa(kernel(), np.array([x, x + 1e-9]), 0.9, 0.1),
                    LowRankGPSarsa(kernel(), 2, 1e-6, 0.9, 0.1)):
        for tr in dup:
            learner.update(tr)
        m, v = learner.predict(x[None])
        assert np.isfinite(m).all() and np.isfinite(v).all()
    tiny = SPGPSarsa(kernel(ls=1e-6), np.random.default_rng(0).normal(size=(4, 2)), 0.9, 0.1)
    for tr in chains(np.random.default_rng(5)):
        tiny.update(tr)
    assert np.isfinite(tiny.predict(np.zeros((3, 2)))[0]).all()
    for learner in (GPSarsa(kernel(), 2, 0.9, 0.1), SPGPSarsa(kernel(), np.zeros((2, 2)) + [[0, 0], [1, 1]], 0.9, 0.1),
                    LowRankGPSarsa(kernel(), 2, 0.1, 0.9, 0.1)):
        learner.update(Transition(x, 1.0, x + 0.1))
        before = learner.predict(x[None])
        for bad in (float("nan"), float("inf")):
            with pytest.raises(ValueError, match="reward must be finite"):
                learner.update(Transition(x, bad, x + 0.1))
        with pytest.raises(ValueError, match="shape"):
            learner.update(Transition(np.zeros(3), 1.0, np.zeros(3)))
        after = learner.predict(x[None])
        assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])


@pytest.mark.slow
def test_spgp_takes_1e5_transitions():
    rng = np.random.default_rng(7)
    spgp = SPGPSarsa(kernel(), rng.normal(size=(20, 2)), gamma=0.95, noise_std=0.3)
    x = rng.normal(size=2)
    for _ in range(100_000):
        xn = 0.9 * x + 0.3 * rng.normal(size=2)
        spgp.update(Transition(x, float(np.cos(x[0])), xn))
        x = xn
    fresh = SPGPSarsa.from_arrays(*spgp.to_arrays())
    fresh.set_hyperparameters()  # the same hyperparameters: the statistics rebuilt from the history alone
    q = rng.normal(size=(10, 2))
    assert np.allclose(spgp.predict(q)[0], fresh.predict(q)[0], rtol=1e-6, atol=1e-8)


def test_featurizer_angles_and_one_hot_actions():
    f = Featurizer(state_dim=3, n_actions=4, angle_dims=(2,))
    x = f([1.0, 2.0, np.pi / 2], 2)
    assert np.allclose(x, [1.0, 2.0, 0.0, 1.0, 0, 0, 1, 0], atol=1e-12)
    assert f.length_scale_groups() == [0, 1, 2, 2, 3, 3, 3, 3]
    k = SEKernel.for_features(f, length_scales=[1, 1, 1, 2])
    same_state_other_action = k(f([0, 0, 0], 0)[None], f([0, 0, 0], 1)[None])[0, 0]
    assert same_state_other_action == pytest.approx(np.exp(-0.5 * 2 / 4))
    with pytest.raises(ValueError):
        f([1.0, 2.0], 0)
