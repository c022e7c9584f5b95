"""Fig. 5.7: SPGP-Sarsa recovers a near-optimal value and policy for the simulated BlueROV from a demonstration of
eight transitions between two rings, m = 2 pseudo inputs (section 5.5.4), flown over MAVLink in lockstep.

One repetition (a trial) flies `learn_spgp` (autonomy/tasks/learn_spgp.py) on the embedded simulator, rings of
2.5 m radius 6 m apart (the seed gives no sizes; 8 ticks of 1 s cover the 3.5 m from the start ring's centre to
the goal ring at the pulses' 0.3-0.9 m/s): the demonstrator (from a start facing the goal ring; it drives
forward, turning back towards the goal when more than 10 deg off) flies DEMO_TRANSITIONS transitions into the
goal ring while SPGP-Sarsa takes each one online; the m = 2 pseudo inputs are then seated on the
demonstrated inputs of highest evidence (5.12) among every pair of them (the `demonstration` layout; the seed
plots them on the trajectory) and the
hyperparameters stay at the task's initial guess (no evidence maximisation on eight transitions). The greedy
policy then flies from EVAL_STARTS perturbed starts (+-1 m, heading +-25 deg, evaluation seed 123), each judged on
the simulator's truth (entering the goal ring within the episode's 20 ticks). The reference is the simulator's own
value: the demonstrator flown from the same starts (`policy: demonstrator`), its discounted return (gamma 0.9, the
task's rewards) per start a Monte-Carlo value of a near-optimal policy for this task (it reaches the ring from every
start: a heading correction, then a straight run).

The reward. The seed does not give this experiment's reward; its value map peaks at the goal, as the distance-
and goal-based rewards of its other navigation tasks make it. The rings task's default reward (`reward:
progress`: metres closed + a bonus on entering) makes the true value nearly flat along the straight run (the
demonstrator's discounted return from the start ring, ~5.5-6.1, is about what the last step into the ring earns,
0.9 + 5), so a value "concentrated around the goal" could not appear whatever was learned; fig5_7 flies `reward:
goal` (0.1 per tick, 5 on entering the goal ring), whose value rises towards the goal.

Claims. "Near-optimal value and policy from 8 transitions" is read as three measurements: (value) the learned value
map (max over actions, heading towards the goal, surge 0.3 m/s) peaks inside the goal ring or within one tick's
travel (AROUND_GOAL_M) outside it, where the true value of this task peaks (the ring is terminal) (in how many
repetitions); (policy) the greedy policy's success rate from the 20 starts is not separated from the
demonstrator's (Fisher's exact test, two-sided, 5%, all repetitions pooled) and its mean discounted return is at
least NEAR_OPTIMAL of the demonstrator's. "Policy updates take 0.013 +- 7e-4 s" (2.8 GHz i7): our wall time of
one SPGP-Sarsa update (Algorithm 6) plus the next greedy choice, per demonstrated transition, on this machine.

--quick flies the demonstration alone (no evaluation, no reference flight): the simulator's start, the preflight,
the dive and one reposition already take ~40 ticks, several seconds even in lockstep, so it cannot keep the
quick-mode budget of 10 s on a loaded machine; its rows say what it did not measure.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import tempfile

import numpy as np

from learning.experiments.common import Claim, finish, mode_name, parse
from learning.experiments.sweep import Trial, run_trials

DEMO_TRANSITIONS, M = 8, 2
EVAL_STARTS, EVAL_SEED = 20, 123
START, GOAL, RADIUS, DEPTH = (0.0, 0.0), (6.0, 0.0), 2.5, 2.0  # 3.5 m from the start to the goal ring
GAMMA = 0.9  # the task's discount
SEED_UPDATE_S = 0.013
AROUND_GOAL_M = 1.0  # one tick's travel at the pulses' top speed (0.9 m/s): the states that enter the ring next
NEAR_OPTIMAL = 0.9  # of the demonstrator's mean discounted return
DEFAULT_REPS, FULL_REPS = 3, 20  # the seed repeated the experiment twenty times
MAP_SPEED, MAP_RES = 0.3, 33
MAP_N, MAP_E = (-4.0, 12.0), (-6.0, 6.0)
ACTIONS = ("forward", "backward", "yaw_left", "yaw_right")  # the seed's: "yaw and translate forward and backward"
# the sweep engine's cache key hashes only `learning` modules; these decide what a trial flies too, so a hash of
# them goes into every trial's config (an edit to one recomputes the trials instead of reusing stale ones)
VEHICLE_CODE = ("autonomy.tasks.learn_spgp", "autonomy.tasks.perturbed_start", "autonomy.estimator",
                "autonomy.executor", "vehicle_sim.vehicle", "vehicle_sim.dynamics", "vehicle_sim.autopilot",
                "vehicle_sim.controllers")
MISSION = """name: fig5_7_{tag}
safety: {{geofence: {{radius: 60}}, max_depth: 10, max_duration: 4000}}
finish: hold
tasks:
  - {{kind: learn_spgp, start: [0, 0], goal: [6, 0], ring_radius: 2.5, depth: 2, max_steps: 20, seed: {seed},
     pseudo_inputs: {m}, heading_jitter_deg: 25, start_jitter: 1.0, actions: "{actions}", reward: goal, {extra}}}
"""


def vehicle_code() -> str:
    """16 hex digits over the sources of VEHICLE_CODE."""
    h = hashlib.sha256()
    for name in VEHICLE_CODE:
        with open(importlib.util.find_spec(name).origin, "rb") as fh:
            h.update(name.encode() + b"\n" + fh.read().replace(b"\r\n", b"\n"))
    return h.hexdigest()[:16]


def _fly(text: str, folder: str, tag: str, seed: int, save: str | None = None):
    from autonomy.logs.read import open_log
    from autonomy.run import RunOptions, run_mission

    path = os.path.join(folder, f"{tag}.yaml")
    with open(path, "w") as fh:
        fh.write(text)
    res = run_mission(RunOptions(mission=path, lockstep=True, log_dir=os.path.join(folder, tag), seed=seed,
                                 quiet=True, save=save), out=lambda s: None)
    if res.code != 0:
        raise RuntimeError(f"{tag}: {res.outcome}")
    return open_log(res.log)


def episodes_on_truth(log) -> list[dict]:
    """Every episode of the log: its phase, whether the truth track entered the goal ring, its discounted return."""
    truth = [(t, d["pose"]["position"]["y"], d["pose"]["position"]["x"]) for t, d in log.messages("/nav/truth")]
    events = log.messages("/mission/events")
    t0 = events[0][0] - events[0][1]["t"]  # log time - vehicle time
    steps = [d for _, d in log.messages("/learning/learn_spgp/step")]
    out = []
    for _, ep in log.messages("/learning/learn_spgp/episode"):
        inside = [math.hypot(n - GOAL[0], e - GOAL[1]) <= RADIUS for t, n, e in truth
                  if ep["t_start"] <= t - t0 <= ep["t"]]
        rewards = [d["reward"] for d in steps if d["episode"] == ep["episode"]]
        out.append({"phase": ep["phase"], "reached": bool(any(inside)), "steps": ep["steps"],
                    "return": float(sum(GAMMA ** k * r for k, r in enumerate(rewards)))})
    return out


def value_maps(learner, actions: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(value mean, greedy action) over the plane, heading towards the goal, surge MAP_SPEED (as Fig. 5.7)."""
    from learning.kernels import Featurizer

    feat = Featurizer(state_dim=4, n_actions=len(actions), angle_dims=(3,))
    ns, es = np.linspace(*MAP_N, MAP_RES), np.linspace(*MAP_E, MAP_RES)
    states = [[n, e, MAP_SPEED, math.atan2(GOAL[1] - e, GOAL[0] - n)] for n in ns for e in es]
    X = np.stack([feat(s, a) for s in states for a in range(len(actions))])
    mean = learner.predict(X)[0].reshape(len(states), len(actions))
    return mean.max(1).reshape(MAP_RES, MAP_RES), mean.argmax(1).reshape(MAP_RES, MAP_RES)


def trial(cfg: dict) -> dict:
    """One repetition: cfg = {"policy": "learner" | "demonstrator", "seed": S, "evaluate": K} (and vehicle_code,
    which only keys the cache)."""
    from learning.spgp_sarsa import SPGPSarsa

    actions = list(ACTIONS)
    with tempfile.TemporaryDirectory() as folder:
        if cfg["policy"] == "demonstrator":  # the reference: the demonstrator from the evaluation's starts
            extra = f"learn: false, policy: demonstrator, episodes: {cfg['evaluate']}"
            text = MISSION.format(tag="reference", seed=EVAL_SEED, m=M, extra=extra, actions=",".join(ACTIONS))
            log = _fly(text, folder, "reference", cfg["seed"])
            return {"policy": "demonstrator", "seed": cfg["seed"], "episodes": episodes_on_truth(log)}
        saved = os.path.join(folder, "learner.npz")
        extra = (f"learn: true, demonstrate: {DEMO_TRANSITIONS}, episodes: 0, evaluate: {cfg['evaluate']}, "
                 f"evaluation_seed: {EVAL_SEED}, pseudo_input_layout: demonstration")
        log = _fly(MISSION.format(tag="learner", seed=cfg["seed"], m=M, extra=extra,
                                  actions=",".join(ACTIONS)), folder, "learner",
                   cfg["seed"], save=saved)
        learner = SPGPSarsa.load(saved)
    steps = [d for _, d in log.messages("/learning/learn_spgp/step")]
    demo = [d for d in steps if d["phase"] == "demonstration"]
    vmap, greedy = value_maps(learner, actions)
    return {"policy": "learner", "seed": cfg["seed"], "transitions": learner.t, "Z": learner.Z.tolist(),
            "update_s": [d["update_s"] for d in demo], "episodes": episodes_on_truth(log),
            "demo_track": [d["state"][:2] for d in demo] + [demo[-1]["next_state"][:2]] if demo else [],
            "value": vmap.tolist(), "greedy": greedy.tolist(), "actions": actions}


def fisher_two_sided(a: int, n1: int, b: int, n2: int) -> float:
    """Fisher's exact test of a/n1 against b/n2 (two-sided p)."""
    from scipy.stats import fisher_exact

    return float(fisher_exact([[a, n1 - a], [b, n2 - b]])[1])


def value_peak_distance(vmap: np.ndarray) -> float:
    """The value map's peak: its distance (m) from the goal ring's centre."""
    ns, es = np.linspace(*MAP_N, MAP_RES), np.linspace(*MAP_E, MAP_RES)
    i, j = np.unravel_index(int(np.argmax(vmap)), vmap.shape)
    return math.hypot(ns[i] - GOAL[0], es[j] - GOAL[1])


def value_peak_near_goal(vmap: np.ndarray) -> bool:
    """'Concentrated around the goal': the peak is inside the goal ring or within AROUND_GOAL_M outside it. The
    ring is terminal (no bootstrap from inside it), so the true value is highest on the states one tick before it."""
    return value_peak_distance(vmap) <= RADIUS + AROUND_GOAL_M


def main(argv: list[str] | None = None) -> list[Claim]:
    import argparse

    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--reps", type=int, default=None)
    extra, rest = pre.parse_known_args(argv)
    args = parse("fig5_7", rest, __doc__ + "\nAlso: --reps N (repetitions, in any mode).",
                 full=f"the seed's {FULL_REPS} repetitions (the default runs {DEFAULT_REPS})")
    reps = extra.reps or (1 if args.quick else FULL_REPS if args.full else DEFAULT_REPS)
    evaluate = 0 if args.quick else EVAL_STARTS
    code = vehicle_code()
    jobs = [{"policy": "learner", "seed": args.seed + k, "evaluate": evaluate, "vehicle_code": code}
            for k in range(reps)]
    if not args.quick:
        jobs.append({"policy": "demonstrator", "seed": args.seed, "evaluate": EVAL_STARTS, "vehicle_code": code})
    res, report = run_trials("fig5_7", trial, [Trial(j, seed=j["seed"]) for j in jobs], args.sweep)
    learned = [r for r in res if r["policy"] == "learner"]
    ref = next((r for r in res if r["policy"] == "demonstrator"), None)
    mode = f"{mode_name(args)}, {len(learned)} repetitions x {evaluate} starts"
    fig = draw(learned[0], ref, len(learned)) if learned else nothing_learned()
    rows, claims = [], []
    if learned:
        for r in learned:  # every episode, demonstration included (quick mode flies only those)
            for phase in ("demonstration", "evaluation"):
                ep = [e for e in r["episodes"] if e["phase"] == phase]
                rows += [["learner", r["seed"], phase, k, int(e["reached"]), e["return"], e["steps"]]
                         for k, e in enumerate(ep)]
        if ref:
            rows += [["demonstrator", ref["seed"], "evaluation", k, int(e["reached"]), e["return"], e["steps"]]
                     for k, e in enumerate(ref["episodes"])]
        claims += _claims(learned, ref, mode, args.quick)
    return finish("fig5_7", args.out, fig, ["policy", "seed", "phase", "start", "reached_on_truth",
                                            "discounted_return", "steps"], rows, claims, [report])


def _claims(learned: list[dict], ref: dict | None, mode: str, quick: bool) -> list[Claim]:
    peaks = sum(value_peak_near_goal(np.array(r["value"])) for r in learned)
    dist = [value_peak_distance(np.array(r["value"])) for r in learned]
    t = [r["transitions"] for r in learned]
    ev = [e for r in learned for e in r["episodes"] if e["phase"] == "evaluation"]
    k, n = sum(e["reached"] for e in ev), len(ev)
    ret = float(np.mean([e["return"] for e in ev])) if ev else float("nan")
    claims = [Claim("Fig. 5.7: from eight transitions 'the highest value is concentrated around the goal'",
                    f"value-map peak within {AROUND_GOAL_M:g} m outside the goal ring (or inside it) in {peaks} of "
                    f"{len(learned)} repetitions (peak {min(dist):.1f}..{max(dist):.1f} m from the goal centre, ring "
                    f"radius {RADIUS:g} m, start centre {math.dist(START, GOAL):g} m away; t = {min(t)}..{max(t)} "
                    f"transitions, m = {M})", peaks == len(learned), mode)]
    if ref is not None:
        rk = sum(e["reached"] for e in ref["episodes"])
        rn = len(ref["episodes"])
        rret = float(np.mean([e["return"] for e in ref["episodes"]]))
        p = fisher_two_sided(k, n, rk, rn)
        ratio = ret / rret if rret > 0 else float("nan")
        claims.append(Claim("Fig. 5.7: SPGP-Sarsa recreates 'a near-optimal ... policy' from eight transitions",
                            f"greedy policy reached the goal ring (truth) from {k}/{n} perturbed starts vs the "
                            f"demonstrator's {rk}/{rn} (Fisher p = {p:.2g}); mean discounted return {ret:.2f} vs "
                            f"{rret:.2f} ({ratio:.0%}; near-optimal: >= {NEAR_OPTIMAL:.0%} and not separated)",
                            p > 0.05 and ratio >= NEAR_OPTIMAL, mode))
    elif quick:
        claims.append(Claim("Fig. 5.7: a near-optimal policy from eight transitions",
                            "quick: the demonstration only; no evaluation and no reference flight (not judged)",
                            False, mode))
    upd = np.array([u for r in learned for u in r["update_s"]])
    claims.append(Claim("5.5.4: 'the average policy update time took 0.013 +- 7e-4 s' (2.8 GHz i7)",
                        f"mean {upd.mean():.2g} +- {upd.std():.1g} s (median {np.median(upd):.2g} s) per update + "
                        f"greedy choice over {len(upd)} demonstrated transitions, m = {M} (this machine, shared); "
                        f"holds if the mean is at most the seed's", bool(upd.mean() <= SEED_UPDATE_S), mode))
    return claims


def draw(r: dict, ref: dict | None, repetitions: int):
    """Fig. 5.7's layout for one repetition: the demonstration (top-left), the rings (bottom-left), value
    (top-right), greedy policy (bottom-right); trajectory and pseudo inputs in gold."""
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap

    fig, axes = plt.subplots(2, 2, figsize=(11, 9.4))
    fig.suptitle(f"Fig. 5.7: SPGP-Sarsa (m = {M}) from {DEMO_TRANSITIONS} demonstrated transitions between two rings, "
                 f"the simulated BlueROV\n(repetition with seed {r['seed']}, the first of {repetitions})", fontsize=10)
    extent = (MAP_E[0], MAP_E[1], MAP_N[0], MAP_N[1])
    track = np.array(r["demo_track"]).reshape(-1, 2)
    Z = np.array(r["Z"])
    (a_demo, a_val), (a_rings, a_pol) = axes
    for ax in (a_demo, a_rings, a_val, a_pol):
        for c, label, colour in ((START, "start ring", "k"), (GOAL, "goal ring", "tab:red")):
            ax.add_patch(mpatches.Circle((c[1], c[0]), RADIUS, fill=False, ls="--", color=colour, label=label))
        ax.plot(track[:, 1], track[:, 0], "-o", color="gold", ms=3, label="demonstration")
        ax.plot(Z[:, 1], Z[:, 0], "*", color="gold", ms=14, mec="k", label="pseudo inputs")
        ax.set_xlim(*MAP_E)
        ax.set_ylim(*MAP_N)
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
    a_demo.set_title(f"demonstration: {r['transitions']} transitions", fontsize=9)
    a_demo.legend(fontsize=7, loc="lower right")
    reached = sum(e["reached"] for e in r["episodes"] if e["phase"] == "evaluation")
    n = sum(1 for e in r["episodes"] if e["phase"] == "evaluation")
    ref_txt = f"; demonstrator {sum(e['reached'] for e in ref['episodes'])}/{len(ref['episodes'])}" if ref else ""
    a_rings.set_title(f"greedy from perturbed starts: {reached}/{n} reached (truth){ref_txt}", fontsize=9)
    im = a_val.imshow(np.array(r["value"]), origin="lower", extent=extent, aspect="equal", cmap="viridis")
    a_val.figure.colorbar(im, ax=a_val).set_label("learned value, max over actions")
    a_val.set_title(f"value (heading to the goal, u = {MAP_SPEED} m/s)", fontsize=9)
    names = r["actions"]  # one colour per action, named on the colour bar
    cmap = ListedColormap([plt.get_cmap("tab10")(k) for k in range(len(names))])
    norm = BoundaryNorm(np.arange(len(names) + 1) - 0.5, len(names))
    im = a_pol.imshow(np.array(r["greedy"]), origin="lower", extent=extent, aspect="equal", cmap=cmap, norm=norm)
    bar = a_pol.figure.colorbar(im, ax=a_pol, ticks=range(len(names)))
    bar.ax.set_yticklabels(names)
    bar.set_label("greedy action")
    a_pol.set_title("greedy policy (heading to the goal)", fontsize=9)
    return fig


def nothing_learned():
    """The figure when no learner trial finished (the failed ones are reported): a titled, empty panel."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.set_title("Fig. 5.7: no learner trial finished (the sweep reports the failed ones)", fontsize=9)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    return fig

if __name__ == "__main__":
    main()
