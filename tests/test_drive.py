"""`murk drive`: continual QTD on the road network through the CLI; it evaluates every 10k steps, its final
evaluation return is within 20% of the optimal return from value iteration on the true graph (an untrained learner
is not), and its MCAP reads back through `murk logs summary`."""

import subprocess

import numpy as np
import pytest
from harness import MURK

from autonomy.drive import DriveConfig, evaluate
from autonomy.logs.read import open_log
from learning.distributional.qtd import LinearQTD
from learning.worlds.road_network import GAMMA, OBS_DIM, RoadNetwork


@pytest.mark.slow
def test_drive_20000_steps_learns_and_logs(tmp_path):
    log = tmp_path / "drive.mcap"
    saved = tmp_path / "qtd.npz"
    proc = subprocess.run([MURK, "drive", "--steps", "20000", "--seed", "0", "--log", str(log), "--quiet",
                           "--save", str(saved)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    evals = [ln for ln in proc.stdout.splitlines() if ln.startswith("evaluation at step")]
    assert len(evals) == 2
    run = open_log(str(log))
    ev = [d for _, d in run.messages("/drive/evaluation")]
    assert [e["step"] for e in ev] == [10000, 20000]
    optimal = ev[-1]["optimal_return"]
    assert optimal == RoadNetwork(0).value_iteration()[RoadNetwork(0).start].max()
    assert ev[-1]["reached_goal"] and ev[-1]["return"] >= 1.2 * optimal  # returns are negative: within 20%
    split = [d for _, d in run.messages("/drive/split")]
    assert split and len(split[0]["atoms_a0"]) == 32 and split[0]["ssd_class"] in (-1, 0, 1)
    summary = subprocess.run([MURK, "logs", "summary", str(log)], capture_output=True, text=True, timeout=120)
    assert summary.returncode == 0 and "completed" in summary.stdout
    q = LinearQTD.load(str(saved))  # the saved learner flies the same target policy
    assert q.updates > 15000
    assert evaluate(q, DriveConfig(progress=False), RoadNetwork(0), seed=9)[0] >= 1.2 * optimal


@pytest.mark.slow
def test_an_untrained_learner_is_not_near_optimal():
    net = RoadNetwork(0)
    optimal = net.value_iteration()[net.start].max()
    q = LinearQTD(OBS_DIM, 2, 32, gamma=GAMMA)
    q.init_bias(OBS_DIM - 1, -1.0 / (1.0 - GAMMA))  # all atoms equal: the greedy target breaks ties at random
    rets = [evaluate(q, DriveConfig(progress=False), net, seed=s)[0] for s in range(5)]
    assert np.mean(rets) < 1.2 * optimal


def test_drive_refuses_bad_options(tmp_path):
    proc = subprocess.run([MURK, "drive", "--policy", "optimistic"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    bad = tmp_path / "not_a_learner.npz"
    bad.write_bytes(b"junk")
    proc = subprocess.run([MURK, "drive", "--steps", "10", "--load", str(bad), "--quiet"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 1 and "not a murk learner file" in proc.stderr and "Traceback" not in proc.stderr
