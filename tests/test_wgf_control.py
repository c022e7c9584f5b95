"""Mechanisms under the chapter 3 reproductions (never their claims): the compiled proximal step agrees with the
autograd one; TabularWGF runs the control experiment; SSD and epsilon-greedy draw the same trial when no exact
mean tie occurs; the multiple-solution events of Fig. 8.3; the envelope gradient of the network's proximal term;
the claim tests' arithmetic; LunarLander steps from the project's own install."""

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from learning.distributional import prox1d
from learning.distributional.wgf import envelope_divergence, exact_w2_squared, prox_step, sinkhorn_divergence
from learning.experiments import ch3_control as C
from learning.experiments import claim_tests as T

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.parametrize("eps", [1e-2, 0.25])
def test_numpy_prox_step_agrees_with_the_autograd_one(eps):
    torch.set_num_threads(1)
    rng = np.random.default_rng(3)
    z0, tz = rng.normal(-3.0, 1.0, 8), rng.normal(-4.0, 2.0, 8)
    a = prox_step(z0, tz, h=1.0, eps=eps, lr=0.1, max_steps=15, tol=0.0)
    b = prox1d.prox_step(z0, tz, h=1.0, eps=eps, lr=0.1, max_steps=15, tol=0.0)
    assert a.steps == b.steps == 15
    assert b.losses[0] == pytest.approx(a.losses[0], rel=1e-3)  # autograd's sweeps stop short of convergence
    assert np.abs(a.z - b.z).max() < 5e-3 * np.ptp(tz)
    assert b.losses[-1] < b.losses[0]


def test_numpy_divergence_tends_to_the_exact_w2_and_is_zero_at_equality():
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=12), rng.normal(1.0, 2.0, size=12)
    exact = exact_w2_squared(x, y)
    errs = [abs(prox1d.divergence(x, y, eps) - exact) for eps in (1.0, 0.1, 0.01)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.01 * exact
    assert abs(prox1d.divergence(x, x, 0.1)) < 1e-9
    assert prox1d.divergence(x, x + 0.5, 0.1) == pytest.approx(0.25, rel=1e-6)  # a shift costs its square
    t = float(sinkhorn_divergence(torch.tensor(x), torch.tensor(y), 0.1, 0.5, 200))
    assert prox1d.divergence(x, y, 0.1) == pytest.approx(t, rel=1e-6)


def test_prox_step_with_a_resolved_target_halves_the_gap_at_h_1():
    """In the W2 regime (particles far apart against sqrt(eps)) the JKO step (3.10) with h = 1 lands halfway
    between the sorted particles and their sorted targets, and the gradient step 0.5 / (1 + h) gets there."""
    z0 = np.linspace(-10.0, 10.0, 8)
    tz = z0[::-1] + 3.0
    res = prox1d.prox_step(z0, tz, h=1.0, eps=1e-3, lr=0.25, max_steps=50, tol=1e-12)
    assert np.allclose(np.sort(res.z), z0 + 1.5, atol=1e-3)


def test_tabular_wgf_runs_the_control_experiment_deterministically():
    job = ("wgf", 1.0, "ssd", 2, 25, 3, 7)
    r = C.control_trial(job)
    assert r == C.control_trial(job)
    assert len(r["steps"]) == len(r["returns"]) == len(r["route"]) == len(r["ties"]) == 2
    assert all(1 <= n <= 25 for n in r["steps"]) and r["grad_steps"] > 0
    assert np.all(np.isfinite(r["split_up"])) and len(r["split_right"]) == C.ATOMS
    q = C.make_learner("wgf", 1.0, 0, 48, 4, 50)
    assert q.eps == C.WGF_EPS and q.eps_start == C.WGF_EPS_START and q.lr == C.WGF_GRAD_STEP / 2


def test_ssd_and_epsilon_greedy_draw_the_same_trial_without_exact_ties():
    """SSD departs from greedy only at an exact tie of the highest means (ERRATA 3.2); with the same seed and no
    tie the two behaviour policies take the same actions, so their trials are identical step for step."""
    ssd, eg = (C.control_trial(("qr", 1.0, b, 4, 200, 50, 11)) for b in ("ssd", "egreedy"))
    assert sum(ssd["ties"]) == sum(eg["ties"]) == 0
    assert ssd["steps"] == eg["steps"] and ssd["returns"] == eg["returns"] and ssd["route"] == eg["route"]


def test_multiple_solution_events():
    tie_dominated = np.array([[-1.0, -1.0, -1.0], [-2.0, -1.0, 0.0], [-9.0, -9.0, -9.0]])  # 0 dominates 1
    assert C.events(tie_dominated) == (1, 1, 1)
    tie_neither = np.array([[-1.0, -1.0, -1.0], [-1.0, -1.0, -1.0], [-5.0, -5.0, -5.0]])  # identical: both dominate
    assert C.events(tie_neither) == (1, 0, 1)
    apart = np.array([[-1.0, -1.0], [-1.1, -1.1]])
    assert C.events(apart) == (0, 0, 0)
    close = np.array([[-1.0, -1.0], [-1.0 - 0.5 * C.NEAR_TIE, -1.0 - 0.5 * C.NEAR_TIE]])
    assert C.events(close) == (0, 0, 1)


def test_route_fraction_and_step_choice():
    r = {"route": [0, 2, 2, -1, 0, 1]}
    assert C.route_fraction(r, "top", 1, 6) == pytest.approx(2 / 6)
    assert C.route_fraction(r, "bottom", 2, 3) == 1.0
    rows = [C.GridRow("qr", 1.0, 0, 5, 3.0, 1.0, 1.0), C.GridRow("qr", 0.1, 0, 5, 5.0, 0.1, 0.1)]
    assert C.choose_step(rows) == (1.0, False)  # none resolves: the smallest value error
    rows.append(C.GridRow("qr", 0.01, 4, 5, 9.0, 1e-4, 3e-3))
    assert C.choose_step(rows) == (0.01, True)


def test_envelope_gradient_matches_autograd_through_converged_sinkhorn():
    rng = np.random.default_rng(0)
    x = torch.tensor(rng.normal(0.0, 3.0, (4, 6)), requires_grad=True)
    y = torch.tensor(rng.normal(1.0, 2.0, (4, 6)))
    (g_auto,) = torch.autograd.grad(sinkhorn_divergence(x, y, 0.5, 0.3, 300).sum(), x)
    (g_env,) = torch.autograd.grad(envelope_divergence(x, y, 0.5, 0.3, 300).sum(), x)
    assert (g_auto - g_env).abs().max() < 1e-3 * g_auto.abs().max()


def test_claim_tests():
    assert T.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    same = T.difference([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], paired=True)
    assert same.diff == 0 and same.p == 1.0 and same.equivalent(0.1)
    rng = np.random.default_rng(1)
    a, b = rng.normal(0.0, 1.0, 200), rng.normal(1.0, 1.0, 200)
    c = T.difference(b, a)
    assert c.p < 1e-6 and c.lo95 < c.diff < c.hi95 and c.lo95 < c.lo90
    assert T.greater_verdict([c]) == T.HOLDS and T.greater_verdict([T.difference(a, b)]) == T.FAILS
    assert T.no_difference_verdict([c], 0.5) == T.FAILS
    assert T.no_difference_verdict([T.difference(a, rng.normal(0.0, 1.0, 200))], 0.5) == T.HOLDS


def test_lunar_lander_steps_from_the_project_install():
    """gym_envs.make builds LunarLander-v3 from the box2d wheel (pyproject) without importing pygame."""
    code = ("import sys; from learning.experiments.gym_envs import make; e = make('LunarLander-v3'); "
            "o, _ = e.reset(seed=0); rs = [e.step(e.action_space.sample())[1] for _ in range(30)]; "
            "print(len(o), e.spec.max_episode_steps, 'pygame' in sys.modules, all(map(float.__eq__, rs, rs)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": REPO})
    assert out.returncode == 0, out.stderr
    n_obs, limit, pygame, finite = out.stdout.split()
    assert (n_obs, limit, finite) == ("8", "1000", "True")
    if importlib.util.find_spec("pygame") is None:
        assert pygame == "False"
