"""The rings mission (dissertation 5.5.4) on the simulator over MAVLink: a learner that has learned beats its own
untrained self from the same perturbed starts (judged on truth), and fits off the tick path never miss a deadline."""

import glob
import math
import os
import subprocess

import numpy as np
from harness import MURK, fly_mission
from intervals import wilson

K = 20
GOAL, RADIUS = (8.0, 0.0), 2.5
BASE = """
name: {name}
safety: {{geofence: {{radius: 60}}, max_depth: 10, max_duration: 4000}}
tasks:
  - {{kind: learn_spgp, start: [0, 0], goal: [8, 0], ring_radius: 2.5, depth: 2, episodes: {episodes}, max_steps: 20,
     pseudo_inputs: 30, epsilon: 0.1, seed: {seed}, heading_jitter_deg: 25, {extra}}}
"""


def run(tmp_path, name, *args, **fmt):
    return fly_mission(tmp_path, name, BASE.format(name=name, **fmt), *args)


def reached_on_truth(topics) -> list[bool]:
    truth = [(t, d["pose"]["position"]["y"], d["pose"]["position"]["x"]) for t, d in topics["/nav/truth"]]
    t0 = topics["/mission/events"][0][0] - topics["/mission/events"][0][1]["t"]
    out = []
    for _, ep in topics["/learning/learn_spgp/episode"]:
        inside = [math.hypot(n - GOAL[0], e - GOAL[1]) <= RADIUS for t, n, e in truth
                  if ep["t_start"] <= t - t0 <= ep["t"]]
        out.append(any(inside))
    return out


def test_trained_learner_beats_the_untrained_one_from_perturbed_starts(tmp_path):
    saved = tmp_path / "rings.npz"
    learn = run(tmp_path, "learn", "--lockstep", "--save", str(saved), episodes=20, seed=0, extra="learn: true")
    steps = learn["/learning/learn_spgp/step"]
    assert len(steps) > 100 and all("value_mean" in d and "value_var" in d for _, d in steps)
    assert os.path.exists(saved)
    trained = run(tmp_path, "trained", "--lockstep", episodes=K, seed=123, extra=f"learn: false, load: {saved}")
    untrained = run(tmp_path, "untrained", "--lockstep", episodes=K, seed=123, extra="learn: false")
    a, b = reached_on_truth(trained), reached_on_truth(untrained)
    assert len(a) == len(b) == K
    ci_a, ci_b = wilson(sum(a), K), wilson(sum(b), K)
    print(f"rings, K={K} perturbed starts: trained {sum(a)}/{K} (95% CI {ci_a[0]:.2f}-{ci_a[1]:.2f}), "
          f"untrained {sum(b)}/{K} (95% CI {ci_b[0]:.2f}-{ci_b[1]:.2f})")
    assert ci_a[0] > ci_b[1]
    # the value maps can be rebuilt from the log: every step logs state, action, reward, value moments
    assert {"state", "action", "reward", "value_mean", "value_var", "next_state"} <= set(steps[0][1])


def test_free_running_rings_with_fits_has_at_most_one_percent_deadline_misses(tmp_path):
    topics = run(tmp_path, "fast", "--speedup", "20", episodes=4, seed=1, extra="learn: true, fit: true")
    finished = [d for _, d in topics["/mission/events"] if d["event"] == "finished"][0]["detail"]
    assert finished["outcome"] == "completed"
    assert finished["deadline_misses"] <= 0.01 * finished["ticks"]
    models = topics.get("/learning/learn_spgp/model", [])
    assert models and all("Z" in d for _, d in models)  # at least one fit came back from the fitting process
    assert np.isfinite([v for _, d in models for v in d["log_params"]]).all()


def test_replay_of_a_logged_run_reproduces_the_online_learner(tmp_path):
    from autonomy.logs.read import open_log
    from autonomy.logs.replay import replay
    from learning.spgp_sarsa import SPGPSarsa

    saved = tmp_path / "online.npz"
    run(tmp_path, "online", "--lockstep", "--save", str(saved), episodes=4, seed=5, extra="learn: true, fit: true")
    log_path = glob.glob(str(tmp_path / "online" / "*.mcap"))[0]
    res = replay(open_log(log_path), "learn_spgp")
    online = SPGPSarsa.load(str(saved))
    probe = np.random.default_rng(0).normal(size=(30, online.dim))
    assert res.learner.t == online.t
    mo, vo = online.predict(probe)
    mr, vr = res.learner.predict(probe)
    assert np.allclose(mr, mo, rtol=1e-9, atol=1e-9) and np.allclose(vr, vo, rtol=1e-9, atol=1e-9)
    out = subprocess.run([MURK, "logs", "replay", log_path, "--task", "learn_spgp", "--load", str(saved),
                          "--no-learn", "--save", str(tmp_path / "again.npz"), "--out", str(tmp_path / "v.csv")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert os.path.exists(tmp_path / "again.npz") and len(open(tmp_path / "v.csv").read().splitlines()) > 10
    bad = subprocess.run([MURK, "logs", "replay", log_path, "--task", "nope"], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 1 and "replay knows the tasks learn_spgp" in bad.stderr
    # the value maps `murk logs plot` draws are the online learner's, evaluated independently here
    import matplotlib.pyplot as plt

    from autonomy.logs.plots import spgp_value_maps
    from learning.kernels import Featurizer

    fig, (a1, a2) = plt.subplots(1, 2)
    data = spgp_value_maps(open_log(log_path), a1, a2, resolution=6)
    plt.close(fig)
    feat = Featurizer(4, n_actions=5, angle_dims=(3,))
    expect = np.array([[max(online.predict(feat([n, e, 0.3, math.atan2(GOAL[1] - e, GOAL[0] - n)], a)[None])[0][0]
                            for a in range(5)) for e in data["east"]] for n in data["north"]])
    assert np.allclose(data["value_mean"], expect, rtol=1e-9, atol=1e-9)
    assert np.array_equal(data["Z"], online.Z)
