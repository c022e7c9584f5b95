"""The rings mission (dissertation 5.5.4) on the simulator over MAVLink: a learner that has learned beats its own
untrained self from the same perturbed starts (judged on truth), fits off the tick path never miss a deadline, the
run ends with the greedy evaluation `make run` prints, and eight demonstrated transitions (fig5_7) seat the
pseudo inputs and carry the goal bonus."""

import glob
import math
import os
import subprocess

import numpy as np
import pytest
import yaml
from harness import MISSIONS, MURK, fly_mission, murk, murk_run
from intervals import wilson

K = 20
GOAL, RADIUS = (8.0, 0.0), 2.5
LEARNING_SEEDS = (0, 1)  # docs/results/vehicle.md's first two; pooled: one of them may fail on a machine
MAX_TRANSITIONS = 400  # what the learning run took before the action-scale prior (20 episodes of at most 20 ticks)
BASE = """
name: {name}
safety: {{geofence: {{radius: 60}}, max_depth: 10, max_duration: 4000}}
tasks:
  - {{kind: learn_spgp, start: [0, 0], goal: [8, 0], ring_radius: 2.5, depth: 2, episodes: {episodes}, max_steps: 20,
     pseudo_inputs: 30, epsilon: 0.1, seed: {seed}, heading_jitter_deg: 25, {extra}}}
"""


def run(tmp_path, name, *args, **fmt):
    return fly_mission(tmp_path, name, BASE.format(name=name, **fmt), *args)


def shipped_rings(name: str, **overrides) -> str:
    """missions/rings.yaml with its learn_spgp task's options overridden (and no save: unless given)."""
    with open(os.path.join(MISSIONS, "rings.yaml")) as fh:
        doc = yaml.safe_load(fh)
    task = doc["tasks"][0]
    task.pop("save", None)
    task.update(overrides)
    doc["name"] = name
    return yaml.safe_dump(doc, sort_keys=False)


def reached_on_truth(topics, phase: str | None = None) -> list[bool]:
    truth = [(t, d["pose"]["position"]["y"], d["pose"]["position"]["x"]) for t, d in topics["/nav/truth"]]
    t0 = topics["/mission/events"][0][0] - topics["/mission/events"][0][1]["t"]
    out = []
    for _, ep in topics["/learning/learn_spgp/episode"]:
        if phase is not None and ep["phase"] != phase:
            continue
        inside = [math.hypot(n - GOAL[0], e - GOAL[1]) <= RADIUS for t, n, e in truth
                  if ep["t_start"] <= t - t0 <= ep["t"]]
        out.append(any(inside))
    return out


@pytest.mark.slow
def test_trained_learners_beat_the_untrained_one_from_perturbed_starts(tmp_path):
    """The shipped rings task learns at LEARNING_SEEDS, each then flying K greedy episodes from the evaluation seed's
    perturbed starts; the untrained learner flies the same starts (the starts have their own random stream). Pooled
    over the learning seeds, because one learning flight is a coin flip on the machine's rounding
    (docs/results/vehicle.md: seed 0 reached 17/20 on an Intel Xeon, 0/20 on an AMD EPYC)."""
    reached, learned_counts = [], []
    for seed in LEARNING_SEEDS:
        saved = tmp_path / f"rings{seed}.npz"
        learn = fly_mission(tmp_path, f"learn{seed}", shipped_rings(f"learn{seed}", seed=seed, learn=True, evaluate=K,
                                                                    evaluation_seed=123), "--lockstep",
                            "--save", str(saved))
        steps = learn["/learning/learn_spgp/step"]
        learned = [d for _, d in steps if d["learned"]]
        assert 100 < len(learned) <= MAX_TRANSITIONS
        assert all("value_mean" in d and "value_var" in d for _, d in steps)
        assert os.path.exists(saved)
        reached.append(reached_on_truth(learn, "evaluation"))
        learned_counts.append(len(learned))
    untrained = fly_mission(tmp_path, "untrained", shipped_rings("untrained", seed=123, learn=False, episodes=K,
                                                                 evaluate=0), "--lockstep")
    b = reached_on_truth(untrained)
    assert [len(a) for a in reached] == [K] * len(LEARNING_SEEDS) and len(b) == K
    starts = [[d["start"] for _, d in topics["/learning/learn_spgp/episode"] if d["phase"] == phase]
              for topics, phase in ((learn, "evaluation"), (untrained, "learning"))]
    assert starts[0] == starts[1]  # the same perturbed starts
    n_a, k_a = K * len(LEARNING_SEEDS), sum(map(sum, reached))
    ci_a, ci_b = wilson(k_a, n_a), wilson(sum(b), K)
    print(f"rings, learning seeds {LEARNING_SEEDS} x K={K} perturbed starts after {learned_counts} transitions: "
          f"trained {k_a}/{n_a} (by seed {[sum(a) for a in reached]}; 95% CI {ci_a[0]:.2f}-{ci_a[1]:.2f}), "
          f"untrained {sum(b)}/{K} (95% CI {ci_b[0]:.2f}-{ci_b[1]:.2f})")
    assert ci_a[0] > ci_b[1]
    # the value maps can be rebuilt from the log: every step logs state, action, reward, value moments
    assert {"state", "action", "reward", "value_mean", "value_var", "next_state"} <= set(steps[0][1])


@pytest.mark.slow
def test_the_run_ends_with_the_greedy_evaluation(tmp_path):
    """`make run`'s last words: the greedy policy's "reached k of n" and the learning curve's PNG, and `murk logs
    summary` shows the evaluation too."""
    m = tmp_path / "short.yaml"
    m.write_text(shipped_rings("short", episodes=1, max_steps=3, evaluate=2, demonstrate=0))
    proc, log = murk_run(m, tmp_path / "short", "--lockstep")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("learn_spgp: greedy policy"))
    assert " of 2 from perturbed starts" in line and "after 1 learning episodes" in line
    curve = next(ln for ln in proc.stdout.splitlines() if ln.startswith("learning curve: ")).split(": ", 1)[1]
    assert curve.endswith("_learning_learn_spgp.png") and os.path.getsize(curve) > 2000
    summary = murk("logs", "summary", log)
    assert summary.returncode == 0 and "  evaluation: reached " in summary.stdout and " of 2 " in summary.stdout


def test_eight_demonstrated_transitions_seat_the_pseudo_inputs_and_carry_the_goal_bonus():
    """fig5_7's mechanism (lockstep): SPGP-Sarsa learns from exactly eight demonstrated transitions, its m = 2
    pseudo inputs are seated on demonstrated inputs, and under `reward: goal` (every reward -0.1 but the +5 for
    entering the goal ring) its value is positive somewhere: the goal bonus propagated. Where the value peaks is
    fig5_7's claim row (it need not be at the goal), not pinned here."""
    from autonomy.experiments.fig5_7 import DEMO_TRANSITIONS, M, trial

    r = trial({"policy": "learner", "seed": 0, "evaluate": 0})
    assert r["transitions"] == DEMO_TRANSITIONS and len(r["Z"]) == M
    demo_positions = np.array(r["demo_track"][:-1])  # the demonstrated inputs' (n, e); the last entry is a next state
    for z in np.array(r["Z"]):
        assert np.min(np.linalg.norm(demo_positions - z[:2], axis=1)) < 1e-9
    assert np.isfinite(r["value"]).all() and np.max(r["value"]) > 0.05
    assert len(r["update_s"]) == DEMO_TRANSITIONS and all(u < 1.0 for u in r["update_s"])


@pytest.mark.serial
def test_free_running_rings_with_fits_has_at_most_one_percent_deadline_misses(tmp_path):
    # 10x: at 20x the vehicle's pilot-input failsafe (3 vehicle s = 150 ms wall) tripped once right after arming on a
    # quiet machine ("Lost manual control"): an open keepalive defect at 20x, in the closing note of 2026-12-16
    topics = run(tmp_path, "fast", "--speedup", "10", episodes=4, seed=1, extra="learn: true, fit: true")
    finished = [d for _, d in topics["/mission/events"] if d["event"] == "finished"][0]["detail"]
    assert finished["outcome"] == "completed"
    assert finished["deadline_misses"] <= 0.01 * finished["ticks"]
    models = topics.get("/learning/learn_spgp/model", [])
    assert models and all("Z" in d for _, d in models)  # at least one fit came back from the fitting process
    assert np.isfinite([v for _, d in models for v in d["log_params"]]).all()


@pytest.mark.slow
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


def test_the_rings_experiment_refuses_bad_options_with_one_line(tmp_path, capsys):
    """`python -m autonomy.experiments.rings`: a learning seed that is not an integer and an unknown configuration
    each stop it with one line naming the fault, before anything flies; every configuration can be named in
    --configs (a comma in a name would split it)."""
    import pytest

    from autonomy.experiments import rings

    assert all("," not in name for name in rings.CONFIGS)
    for argv, said in ((["--learn-seeds", "0,x"], "--learn-seeds takes comma-separated integers"),
                       (["--configs", "fit: maybe"], "unknown configuration 'fit: maybe'")):
        with pytest.raises(SystemExit) as stop:
            rings.main(["--out", str(tmp_path), *argv])
        assert said in str(stop.value) and "\n" not in str(stop.value)
    assert not list(tmp_path.glob("trials/*.json"))  # nothing flew


@pytest.mark.slow
def test_sixty_demonstrated_transitions_and_thirty_pseudo_inputs_take_the_first_m_fallback(tmp_path):
    """C(60, 30) is about 1.2e17 subsets: the demonstration layout counts them before listing any (it once built the
    list, and the mission hung), and takes the documented first-m fallback: Z on the first 30 demonstrated inputs."""
    text = shipped_rings("many", demonstrate=60, pseudo_inputs=30, pseudo_input_layout="demonstration", episodes=1,
                         max_steps=1, evaluate=0, fit=False)
    topics = fly_mission(tmp_path, "many", text, "--lockstep", timeout=300)
    seated = [d for _, d in topics.get("/learning/learn_spgp/model", []) if d.get("seated_on_demonstration")]
    assert seated and len(seated[0]["Z"]) == 30
