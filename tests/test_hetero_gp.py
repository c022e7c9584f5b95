"""Chapter 6 mechanisms: the heteroscedastic GP on Williams' (1996) data, the exp on the log noise, determinism,
persistence, and the finite-difference policy gradient against an analytic one."""


import numpy as np
import pytest

from learning.hetero_gp import EMRule, HeteroscedasticGP, HomoscedasticGP
from learning.policy_gradient import PolicyGradient, finite_difference_gradient, load_policy, model_returns, save_policy


def williams(seed=0, n=200):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, np.pi, n)
    y = np.sin(2.5 * x) * np.sin(1.5 * x) + (0.01 + 0.25 * (1 - np.sin(2.5 * x)) ** 2) * rng.normal(size=n)
    idx = rng.permutation(n)
    return x[:, None], y, idx[:180], idx[180:]


def true_std(x):
    return 0.01 + 0.25 * (1 - np.sin(2.5 * x)) ** 2


@pytest.fixture(scope="module")
def fitted():
    X, y, tr, te = williams()
    het = HeteroscedasticGP([0], 1, em=EMRule(tol=0.05, max_iter=5))
    het.fit(X[tr], y[tr, None])
    hom = HomoscedasticGP([0], 1)
    hom.fit(X[tr], y[tr, None])
    return het, hom, X, y, tr, te


def nlpd(model, X, y):
    m, v = model.predict(X)
    return float(np.mean(0.5 * np.log(2 * np.pi * v[:, 0]) + 0.5 * (y - m[:, 0]) ** 2 / v[:, 0]))


def test_williams_heteroscedastic_beats_homoscedastic_and_tracks_the_noise(fitted):
    het, hom, X, y, tr, te = fitted
    a, b = nlpd(het, X[te], y[te]), nlpd(hom, X[te], y[te])
    print(f"Williams test NLPD: heteroscedastic {a:.3f}, homoscedastic {b:.3f}")
    assert a < b - 0.5
    grid = np.linspace(0.05, np.pi - 0.05, 60)[:, None]
    sd = het.noise_std(grid)[:, 0]
    corr = np.corrcoef(sd, true_std(grid[:, 0]))[0, 1]
    ratio = float(np.median(sd / true_std(grid[:, 0])))
    print(f"noise std: correlation {corr:.3f}, median learned/true {ratio:.2f}")
    assert corr > 0.85
    assert 0.55 <= ratio <= 1.2  # ERRATA: this EM's fixed point sits near 0.8 of the true std


def test_the_log_noise_is_exponentiated(fitted):
    het, *_ = fitted
    Xq = np.linspace(0, np.pi, 7)[:, None]
    g = het.log_var(0, Xq)
    assert (g < 0).all()  # log variances of a noise far below 1
    assert np.allclose(het.noise_std(Xq)[:, 0] ** 2, np.exp(g))
    _, var = het.predict(Xq)
    assert (var[:, 0] > np.exp(g)).all() and (var[:, 0] > 0).all()  # 6.2 adds exp(g), never g itself


def test_deterministic_and_save_load_round_trip(fitted, tmp_path):
    het, hom, X, y, tr, _ = fitted
    q = np.linspace(0, np.pi, 11)[:, None]
    one, two = (HeteroscedasticGP([0], 1, em=EMRule(tol=0.05, max_iter=3)) for _ in range(2))
    for model in (one, two):
        model.fit(X[tr[:60]], y[tr[:60], None])
    assert np.array_equal(one.predict(q)[0], two.predict(q)[0]) and np.array_equal(one.predict(q)[1],
                                                                                    two.predict(q)[1])
    for model, cls in ((het, HeteroscedasticGP), (hom, HomoscedasticGP)):
        model.save(str(tmp_path / "m.npz"))
        back = cls.load(str(tmp_path / "m.npz"))
        assert np.allclose(back.predict(q)[0], model.predict(q)[0], rtol=0, atol=1e-12)
        assert np.allclose(back.predict(q)[1], model.predict(q)[1], rtol=0, atol=1e-12)
    pg = PolicyGradient(np.array([0.3, -1.0]), step=0.1, robbins_monro=True, kappa=0.8)
    save_policy(str(tmp_path / "p.npz"), pg)
    assert np.array_equal(load_policy(str(tmp_path / "p.npz")).theta, pg.theta)
    with pytest.raises(ValueError):
        HeteroscedasticGP([0], 1).fit(np.array([[np.nan]]), np.array([[1.0]]))


A, B, W, T, O0 = 1.02, 0.5, 0.1, 15, 2.0


def linear_returns(thetas, rng):
    """Noisy rollouts of o' = A o - B theta tanh(o) + w (non-quadratic in theta through tanh), r = -0.1 o^2."""
    th = thetas[:, 0]
    o = np.full(len(th), O0)
    total = np.zeros(len(th))
    for _ in range(T):
        o = A * o - B * th * np.tanh(o) + W * rng.standard_normal(len(th))
        total += -0.1 * o * o
    return total


def expected_return_torch(theta, n=20000, seed=0):
    """The same expectation by common-random-number Monte Carlo with autograd (an independent gradient)."""
    import torch

    g = torch.Generator().manual_seed(seed)
    noise = torch.randn(T, n, generator=g, dtype=torch.float64)
    o = torch.full((n,), O0, dtype=torch.float64)
    total = torch.zeros(n, dtype=torch.float64)
    for t in range(T):
        o = A * o - B * theta * torch.tanh(o) + W * noise[t]
        total = total - 0.1 * o * o
    return total.mean()


def test_finite_difference_gradient_agrees_with_autograd_within_stderr_and_bias():
    import torch

    theta0, delta = 0.8, 0.05
    est = finite_difference_gradient(linear_returns, np.array([theta0]), delta, samples=4000,
                                     rng=np.random.default_rng(3))
    th = torch.tensor(theta0, dtype=torch.float64, requires_grad=True)
    J = expected_return_torch(th)
    (g1,) = torch.autograd.grad(J, th, create_graph=True)
    (g2,) = torch.autograd.grad(g1, th, create_graph=True)
    (g3,) = torch.autograd.grad(g2, th)
    bias = delta ** 2 / 6 * abs(float(g3))  # the O(delta^2) central-difference bias
    mc_err = 0.02 * abs(float(g1.detach()))  # the autograd reference is itself a 20,000-path Monte Carlo estimate
    ref = float(g1.detach())
    bound = 3 * est.stderr[0] + bias + mc_err
    print(f"FD {est.grad[0]:.4f} +- {est.stderr[0]:.4f} vs autograd {ref:.4f}; bias bound {bias:.2e}")
    assert abs(est.grad[0] - ref) <= bound


def test_model_rollouts_and_a_policy_step():
    class Known:  # a known linear model with the sample() interface
        def sample(self, X, rng):
            return X[:, :1] + X[:, 1:] + 0.01 * rng.standard_normal((len(X), 1))

    def policy(thetas, o):
        return -thetas[:, :1] * o

    pg = PolicyGradient(np.array([0.2]), step=0.05, samples=50)
    goal = np.zeros(1)
    rng = np.random.default_rng(0)

    def returns(thetas, rng):
        return model_returns(Known(), policy, thetas, np.full((len(thetas), 1), 5.0), 10, goal, rng)

    before = returns(np.array([[0.2]] * 200), rng).mean()
    for _ in range(5):
        pg.update(returns, rng)
    after = returns(np.repeat(pg.theta[None], 200, 0), rng).mean()
    assert pg.theta[0] > 0.2 and after > before


def test_a_factor_that_rounding_breaks_gets_jitter_and_an_intact_one_none():
    # thirty copies of one input (a vehicle at rest): K is rank one, and rounding makes it not positive definite
    from learning.hetero_gp import JITTER, cholesky_jittered

    X = np.zeros((30, 1))
    K = np.exp(-0.5 * (X - X.T) ** 2)
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(K)
    L = cholesky_jittered(K, 1.0)
    assert np.abs(L @ L.T - K).max() < 1e3 * JITTER
    A = K + np.eye(30)  # positive definite: factored as it is
    assert np.array_equal(cholesky_jittered(A, 1.0), np.linalg.cholesky(A))
