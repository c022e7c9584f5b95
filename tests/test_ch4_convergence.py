"""Issue 18's convergence test: the tabular QTD learner of the chapter-4 experiments, started from the experiments'
own stated initial atoms and step size (learning/experiments/ch4_drive.SETTINGS, picked by fig4_4), within the
printed budget (4.3.1: 100,000 steps, the step size halving every 10,000), learns at the split (the seed's 117,
our vertex 5) the goal-terminated return distributions: each action's atom mean within 5% of -2.9701 (value
iteration), the left path's (the crosswalk) atom std within 25% of the std of the true distribution's tau_i
quantiles (Monte Carlo: 0.289 for 4 atoms, 0.336 for 32), the forward path's (deterministic) below a tenth of it.
One seeded continual run per atom count, the loop `murk drive` runs (continual.run). Slow (tests/conftest.py)."""

import numpy as np
import pytest

from learning.experiments.ch4_drive import SETTINGS, chosen, split_reading, truth_mean, truth_std
from learning.experiments.ch4_trials import drive_trial


def test_the_truth_it_is_checked_against():
    assert truth_mean() == pytest.approx(-(1 + 0.99 + 0.99 ** 2), abs=1e-9)
    assert truth_std(4) == pytest.approx(0.289, abs=0.003) and truth_std(32) == pytest.approx(0.336, abs=0.003)


THIRTY_TWO = ("32 atoms: no cell of fig4_4's ablation (steps 0.5-8, halving every 10k / 20k / 40k, start 0) "
              "collapses the forward branch to a Dirac within 100k steps (best: step 2, halving every 20k, atom "
              "std ~0.13 against the 0.034 required; docs/results/chapter4.md): the extreme atoms move by alpha "
              "tau_i = alpha / 64 per update and the forward path gets ~220 updates. Strict: passes once one does")


@pytest.mark.slow
@pytest.mark.parametrize("atoms", [4, pytest.param(32, marks=pytest.mark.xfail(strict=True, reason=THIRTY_TWO))])
def test_tabular_split_atoms_converge_to_the_goal_terminated_returns(atoms):
    alpha, init, halve = SETTINGS[("tabular", atoms)]
    assert halve % 10_000 == 0 and init == 0.0  # a start at the upper bound of every goal-terminated return
    cfg = chosen("tabular", "ssd", atoms, seed=0)
    assert cfg["steps"] == 100_000
    r = split_reading(drive_trial(cfg))
    mean, std, ref = r["mean"], r["std"], r["ref"]
    assert np.all(np.abs(mean - truth_mean()) <= 0.05 * abs(truth_mean())), mean
    assert abs(std[0] - ref) <= 0.25 * ref, (std, ref)  # the crosswalk branch: the true spread
    assert std[1] < 0.1 * ref, (std, ref)  # the forward branch: a Dirac
    assert r["converged"]
