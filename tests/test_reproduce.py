"""Every `murk reproduce` figure runs in --quick mode through the CLI (`murk reproduce all --quick`: each figure in
turn, as one would reproduce them all), writes its PNG and CSV and prints a claim table (whether a claim holds is
a result, not a test)."""

import os
import re
import subprocess

import pytest
from harness import MURK

from autonomy.reproduce import FIGURES


@pytest.fixture(scope="module")
def quick_all(tmp_path_factory):
    """`murk reproduce all --quick` into one folder: (that folder, stdout per figure)."""
    out = tmp_path_factory.mktemp("all")
    proc = subprocess.run([MURK, "reproduce", "all", "--quick", "--out", str(out)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert f"all: {len(FIGURES)} of {len(FIGURES)} figures complete" in proc.stdout
    parts = re.split(r"^== (\w+) ==$", proc.stdout, flags=re.M)
    return out, dict(zip(parts[1::2], parts[2::2], strict=True))


@pytest.mark.slow
@pytest.mark.parametrize("figure", ["fig5_2", "fig5_3", "fig5_5", "fig5_6", "fig5_6_optimism", "fig6_3", "fig6_4",
                                    "fig6_5", "fig6_6", "fig3_3", "fig3_4", "fig3_5", "fig3_6", "fig3_7", "fig8_1",
                                    "fig8_3", "fig4_5", "fig4_7", "fig4_8", "fig5_7"])
def test_quick_reproduction_writes_png_csv_and_claims(quick_all, figure):
    out, stdout = quick_all
    assert os.path.getsize(out / f"{figure}.png") > 2000
    lines = open(out / f"{figure}.csv").read().splitlines()
    assert len(lines) >= 2
    # a table of yes/no rows, or of rows with their statistical test and verdict (claim_tests: chapter 6)
    assert re.search(r"^\| dissertation's claim \| ours \| (holds\?|test \| verdict) \| mode \|$", stdout[figure],
                     flags=re.M)
    assert "quick" in stdout[figure]
    assert re.search(r"trials: \d+ computed, \d+ cached, 0 failed", stdout[figure])


@pytest.mark.slow
def test_figures_3_6_3_7_and_8_3_share_their_trials(quick_all):
    _, stdout = quick_all
    assert re.search(r"ch3_control: 20 trials: 20 computed, 0 cached", stdout["fig3_6"])
    for figure in ("fig3_7", "fig8_3"):
        assert re.search(r"ch3_control: 20 trials: 0 computed, 20 cached", stdout[figure])
        assert re.search(r"ch3_control_grid: 2 trials: 0 computed, 2 cached", stdout[figure])


def test_unknown_figure_is_a_usage_error():
    proc = subprocess.run([MURK, "reproduce", "fig9_9"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "available: fig5_2" in proc.stderr
