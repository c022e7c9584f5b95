"""Fig. 5.6's set-up (learning/experiments/ch5_control.py) and its tests (ch5_stats.py): pseudo inputs inside the
worlds' declared bounds, exact GP-Sarsa stopping at its capacity, the optimistic choice, the verdict rules.
Mechanisms only; the claims are `murk reproduce fig5_6` / `fig5_6_optimism` rows."""

import math

import numpy as np
import pytest

from learning.experiments import ch5_control as C
from learning.experiments import ch5_stats as S
from learning.gp_policies import best_gains, optimistic
from learning.worlds.asv import ASV, GOAL, GOAL_RADIUS


def decode(world: str, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Features back to (states, actions): angles from (cos, sin), the one-hot block to an index."""
    w = C.WORLDS[world]
    if world == "mountain_car":
        return Z[:, :2], Z[:, 2:]
    n = w.feat.state_dim
    states = np.column_stack([Z[:, 0], Z[:, 1], np.arctan2(Z[:, 3], Z[:, 2]), Z[:, 4:n + 1]])
    return states, Z[:, n + 1:]


@pytest.mark.parametrize("world", list(C.WORLDS))
def test_pseudo_inputs_lie_inside_the_declared_bounds_with_actions_from_the_action_set(world):
    w = C.WORLDS[world]
    rng = np.random.default_rng(0)
    Z = np.vstack([C.pseudo_inputs(world, rng) for _ in range(40)])
    assert Z.shape == (40 * w.m, w.feat.dim)
    states, actions = decode(world, Z)
    lo, hi = w.bounds[:, 0], w.bounds[:, 1]
    assert np.all(states >= lo - 1e-12) and np.all(states <= hi + 1e-12)
    span = (states.max(0) - states.min(0)) / (hi - lo)
    assert np.all(span > 0.9)  # uniform over the whole range, not a corner of it
    if w.actions is None:
        assert np.all(actions.sum(1) == 1.0) and set(np.unique(actions)) == {0.0, 1.0}
        assert set(actions.argmax(1)) == {0, 1, 2}
    else:
        assert all(any(np.array_equal(a, g) for g in w.actions) for a in actions)
    wide_states, _ = decode(world, C.pseudo_inputs(world, rng, "wide"))
    if world != "mountain_car":  # the first version's draw: yaw rates far outside +-15 deg/s
        assert np.mean(np.abs(wide_states[:, 3]) > hi[3]) > 0.9


def test_the_asv_bounds_hold_a_turning_run_to_the_goal():
    env = ASV()
    s, _ = env.reset(seed=3)
    for _ in range(env.max_steps):
        assert np.all(s >= C.WORLDS["asv"].bounds[:, 0]) and np.all(s <= C.WORLDS["asv"].bounds[:, 1]), s
        s, _, done, _, _ = env.step([1.0])
        if done:
            break
    assert done and np.hypot(*(GOAL - s[:2])) <= GOAL_RADIUS


def test_effective_m_counts_pseudo_inputs_in_reach_of_the_data():
    k = C.kernel("mountain_car")
    X = np.array([C.WORLDS["mountain_car"].feat([-0.5, 0.0], 1)])
    near = C.WORLDS["mountain_car"].feat([-0.45, 0.005], 1)  # corr exp(-0.5 (0.05/0.3)^2 - 0.5 (0.005/0.02)^2)
    far = C.WORLDS["mountain_car"].feat([0.5, 0.06], 1)
    assert C.effective_m(k, np.stack([near, far, near]), X) == 2
    assert C.effective_m(k, np.stack([far]), X) == 0 and C.effective_m(k, np.stack([near]), X[:0]) == 0


def test_exact_gp_sarsa_stops_learning_at_its_cap_and_says_where():
    r = C.trial(C.arm("mountain_car", "gp_sarsa", 0, 2, exact_cap=70, max_steps=50))
    assert (r["stopped_at"], r["stopped_episode"], r["transitions"]) == (70, 1, 70)
    assert r["lengths"] == [50, 50] and r["exact_cap"] == 70
    free = C.trial(C.arm("mountain_car", "gp_sarsa", 0, 1, max_steps=50))
    assert free["stopped_at"] is None and free["transitions"] == 50 and "exact_cap" not in free


def test_arms_share_configs_where_their_learners_agree():
    base = C.arm("asv", "spgp_sarsa", 3, 100)
    assert base == C.arm("asv", "spgp_sarsa", 3, 100, exact_cap=500, m=50, refit="z")
    assert C.arm("asv", "lowrank", 3, 100, pseudo="wide") == C.arm("asv", "lowrank", 3, 100)
    assert C.arm("asv", "spgp_sarsa", 3, 100, refit="none")["refit"] == "none"


class Posterior:
    """A learner whose posterior at a query is given by its first feature: mean = -x0, var = x0^2."""

    def predict(self, X):
        X = np.atleast_2d(X)
        return -X[:, 0], X[:, 0] ** 2

    def predict_mean(self, X):
        return self.predict(X)[0]


def test_optimism_prefers_the_uncertain_action_greed_the_known_one():
    grid = np.array([[0.0], [1.0], [3.0]])
    feat = lambda s, g: np.asarray(g, float)  # noqa: E731
    assert best_gains(Posterior(), feat, None, grid)[0] == 0.0  # mean 0 > -1 > -3
    assert best_gains(Posterior(), feat, None, grid, kappa=2.0)[0] == 3.0  # -3 + 2*3 = 3 > 1 > 0
    onehot = lambda s, a: np.array([float(a)])  # noqa: E731
    assert optimistic(Posterior(), onehot, None, 3, 2.0, np.random.default_rng(0)) == 2


def test_verdict_rules():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.0, 1.0, 10), rng.normal(5.0, 1.0, 10)
    assert S.higher(S.welch(b, a)) == S.HOLDS and S.higher(S.welch(a, b)) == S.DOES_NOT_HOLD
    same = rng.normal(0.0, 1.0, 10)
    w = S.welch(same, a)
    assert not w.separated and S.higher(w) == S.NOT_SEPARATED
    assert S.as_well_as(w, margin=5.0) == S.HOLDS  # the 90% interval lies inside +-5
    assert S.as_well_as(w, margin=0.05) == S.NOT_SEPARATED
    assert S.as_well_as(S.welch(a, b), margin=100.0) == S.DOES_NOT_HOLD
    one = S.welch([1.0], [2.0])
    assert math.isnan(one.p) and S.higher(one) == S.NOT_SEPARATED and S.as_well_as(one, 10.0) == S.NOT_SEPARATED
    curves = np.vstack([np.r_[np.zeros(10), np.full(10, 3.0)] + rng.normal(0, 0.1, 20) for _ in range(5)])
    assert S.higher(S.still_improving(curves, 10)) == S.HOLDS
    assert S.window_means(curves, 10, 20) == pytest.approx(np.full(5, 3.0), abs=0.1)


def test_worlds_option_picks_a_subset_in_order_and_refuses_an_unknown_world(capsys):
    from learning.experiments.fig5_6 import pick

    assert pick(None, list(C.WORLDS), "--worlds") == list(C.WORLDS)
    assert pick("auv, mountain_car", list(C.WORLDS), "--worlds") == ["mountain_car", "auv"]
    with pytest.raises(SystemExit) as exc:
        pick("mountain_car,cartpole", list(C.WORLDS), "--worlds")
    assert exc.value.code == 2 and "cartpole" in capsys.readouterr().err
