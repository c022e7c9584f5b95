"""Every `murk reproduce` figure whose drawing was checked (figs. 3.3, 3.4, 4.5, 4.7, 4.8, 5.2, 5.3, 5.5, 5.7,
8.1, 8.3), drawn from small synthetic results: each Axes titled and labelled, each colour bar labelled, each legend
entry a drawn artist (test_first_hour.walk). And the figures whose trial shares its module with the figure's entry
point keep their presentation (learning/experiments/figures/) outside the trial's code hash, so a title or a
claim's wording changes without moving the committed trials to a new cache folder."""

from __future__ import annotations

import importlib
import os
import shutil

import numpy as np
import pytest
from test_first_hour import walk

from autonomy.reproduce import LEARNING_MODULES

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPLIT = ("fig3_3", "fig5_2", "fig5_3", "fig5_5")  # trial in learning/experiments/FIG.py, figure in figures/FIG.py


def load(module: str):
    """The module, or a skip where it needs the learning extra (a core install)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] in LEARNING_MODULES:
            pytest.skip(f"{module} needs the learning extra ({exc.name})")
        raise


@pytest.fixture
def checked():
    """check(fig): the figure walks clean; every figure drawn is closed after the test."""
    import matplotlib.pyplot as plt

    def check(fig):
        assert not walk(fig), walk(fig)
        return fig

    yield check
    plt.close("all")


def legend_of(ax) -> list[str]:
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


def test_fig3_3(checked):
    rng = np.random.default_rng(0)
    r = {"losses": list(np.linspace(50, 5, 30)), "errors": [900.0, 300.0, 40.0, 6.0], "loss_first": [50, 30, 20],
         "loss_last": [30, 20, 5], "z": rng.normal(-20, 5, 16), "truth": rng.normal(-20, 30, 500), "v_true": -21.5}
    fig = checked(load("learning.experiments.figures.fig3_3").draw(r))
    assert legend_of(fig.axes[2]) == ["sampled returns (500)", "WGF particles (16)"]


def test_fig3_4(checked):
    rng = np.random.default_rng(1)
    atoms = (5, 10)
    res = [{"method": m, "n": n, "seed": k, "mean_err": rng.normal(0, 0.3), "std_err": rng.normal(0, 0.5)}
           for m in ("qr", "wgf") for n in atoms for k in range(4)]
    chosen = {(m, n): 0.1 for m in ("qr", "wgf") for n in atoms}
    fig = checked(load("learning.experiments.fig3_4").draw(res, atoms, chosen, 4))
    assert legend_of(fig.axes[0]) == ["QR (steps 0.1, 0.1)", "WGF (steps 0.1, 0.1)"]


def test_fig4_5(checked):
    evals = [[(t, -10.0 - 5 * np.exp(-t / 100), 8, True, 0) for t in (100, 200, 300)] for _ in range(2)]
    by = {"greedy": [{"evals": e} for e in evals], "ssd": [{"evals": evals[0]}], "tolerance": []}
    fig = checked(load("learning.experiments.fig4_5").draw(by, -2.97, "tabular", 4))
    assert legend_of(fig.axes[0]) == ["optimal (value iteration)", "greedy (2 trials)", "ssd (1 trial)"]


@pytest.mark.parametrize("name, atoms, title", [("fig4_7", 4, "Fig. 4.7: "), ("fig4_8", 32, "Fig. 4.8: ")])
def test_fig4_7_and_4_8_with_and_without_the_linear_learner(checked, name, atoms, title):
    ch4 = load("learning.experiments.ch4_drive")
    rng = np.random.default_rng(2)
    trials = [{"tpr": list(rng.uniform(0, 1, atoms))} for _ in range(6)]
    for linear in (trials, []):  # the quick mode runs the tabular learner alone
        fig = checked(ch4.draw_tpr(name, atoms, {("linear", "base"): linear, ("tabular", "base"): trials}, rng))
        assert fig.get_suptitle().startswith(title)
        ticks = [t.get_text() for t in fig.axes[1].get_xticklabels()]
        assert ticks == [str(j) for j in range(1, atoms + 1, 1 if atoms <= 8 else 4)]  # the atom each tick is at
    assert fig.axes[0].get_title().endswith("no trials in this mode")


def test_fig5_2(checked):
    rng = np.random.default_rng(3)
    ms = [2, 8]
    before = [list(rng.normal(1.2, 0.2, 5)) for _ in ms]
    after = [list(rng.normal(1.05, 0.05, 5)) for _ in ms]
    fig = checked(load("learning.experiments.figures.fig5_2").draw(ms, before, after, 5))
    assert legend_of(fig.axes[0]) == ["before optimising Z", "after optimising Z", "exact GP-Sarsa (ratio 1)"]


def test_fig5_3(checked):
    figure = load("learning.experiments.figures.fig5_3")
    rng = np.random.default_rng(4)
    nus = len(load("learning.experiments.fig5_3").NUS)
    retained = {"Mountain Car": rng.uniform(0, 100, (6, nus)), "prior": rng.uniform(0, 30, (6, nus))}
    fig = checked(figure.draw(retained, 6, 60))
    assert [ax.get_title() for ax in fig.axes] == ["Mountain Car: retained experience vs nu",
                                                   "prior: retained experience vs nu"]


def test_fig5_5_lists_the_pseudo_inputs_only_where_some_are_in_view(checked):
    figure = load("learning.experiments.figures.fig5_5")
    rng = np.random.default_rng(5)
    v = [rng.normal(size=(15, 15)) for _ in range(3)]
    some = np.array([[-0.5, 0.0], [0.2, 0.03], [3.0, 0.5], [-4.0, 0.0], [0.0, 0.2]])
    fig = checked(figure.draw(*v, some, 150, 0))
    landscapes = [ax for ax in fig.axes if getattr(ax, "_colorbar", None) is None]
    assert "2 of 5 pseudo inputs in view" in landscapes[2].get_title()
    assert legend_of(landscapes[2]) == ["optimised pseudo inputs"]
    fig = checked(figure.draw(*v, some + 10.0, 150, 0))
    assert legend_of([ax for ax in fig.axes if getattr(ax, "_colorbar", None) is None][2]) == []


def test_fig5_7(checked):
    fig5_7 = load("autonomy.experiments.fig5_7")
    rng = np.random.default_rng(6)
    r = {"seed": 0, "transitions": 8, "Z": [[1.0, 0.0], [3.0, 0.2]], "demo_track": [[0.1 * k, 0.0] for k in range(9)],
         "episodes": [{"phase": "evaluation", "reached": k % 2 == 0, "return": 1.0, "steps": 9} for k in range(4)],
         "value": rng.normal(size=(fig5_7.MAP_RES, fig5_7.MAP_RES)).tolist(),
         "greedy": rng.integers(0, 4, (fig5_7.MAP_RES, fig5_7.MAP_RES)).tolist(), "actions": list(fig5_7.ACTIONS)}
    ref = {"episodes": [{"phase": "evaluation", "reached": True, "return": 1.2, "steps": 8}] * 4}
    fig = checked(fig5_7.draw(r, ref, 3))
    bars = [ax for ax in fig.axes if getattr(ax, "_colorbar", None) is not None]
    assert [t.get_text() for t in bars[1].get_yticklabels()] == list(fig5_7.ACTIONS)  # the policy's colours named
    checked(fig5_7.nothing_learned())


def test_fig8_1(checked):
    rng = np.random.default_rng(7)
    grids = {"mean": rng.uniform(0.1, 1, (2, 3)), "std": rng.uniform(0.5, 3, (2, 3))}
    checked(load("learning.experiments.fig8_1").draw(grids, (0.1, 0.9), (0.1, 1.0, 10.0), 2))


def test_fig8_3(checked):
    fig8_3 = load("learning.experiments.fig8_3")
    rng = np.random.default_rng(8)
    res = [{"learner": lr, "policy": b, **{k: list(rng.integers(0, 4, 5)) for k in fig8_3.EVENTS}}
           for lr in ("qr", "wgf") for b in ("egreedy", "ssd") for _ in range(3)]
    fig = checked(fig8_3.draw(res))
    assert legend_of(fig.axes[0]) == ["QR egreedy", "QR ssd", "WGF egreedy", "WGF ssd"]


def test_a_claim_cell_with_a_bar_stays_one_cell():
    from learning.experiments.common import Claim, claim_table

    table = claim_table([Claim("median |ratio - 1| falls", "from |0.3| to |0.1|", True, "quick")])
    header, _, row = table.splitlines()
    assert row.replace("\\|", "").count("|") == header.count("|")


@pytest.mark.parametrize("figure", SPLIT)
def test_a_figures_presentation_is_outside_its_trials_code_hash(tmp_path, figure):
    from learning.experiments.sweep.codehash import code_hash

    load(f"learning.experiments.{figure}")  # a core install cannot run these figures: nothing to hash for it
    shutil.copytree(os.path.join(ROOT, "learning"), tmp_path / "learning", ignore=shutil.ignore_patterns("__pycache__"))
    module = f"learning.experiments.{figure}"
    base = code_hash(module, str(tmp_path))
    assert module in base.modules and not [m for m in base.modules if ".figures" in m]
    drawn = tmp_path / "learning" / "experiments" / "figures" / f"{figure}.py"
    drawn.write_text(drawn.read_text().replace("fontsize=", "fontsize=1 + ") + "\n# a new title\n")
    assert code_hash(module, str(tmp_path)).digest == base.digest
    protocol = tmp_path / "learning" / "experiments" / f"{figure}.py"
    protocol.write_text(protocol.read_text() + "\n# an edit to the trial's file\n")
    assert code_hash(module, str(tmp_path)).digest != base.digest
    assert callable(importlib.import_module(f"learning.experiments.figures.{figure}").main)
