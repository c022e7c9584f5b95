"""The rings task (dissertation 5.5.4) measured as a new user meets it (issue 16): the shipped missions/rings.yaml
learns (seed 0, its `episodes` learning episodes of at most `max_steps` ticks, so at most 400 transitions), then
flies EVAL_STARTS greedy episodes from the perturbed starts of evaluation seed 123 (+-1 m, heading +-25 deg); the
untrained learner flies the same starts. Every episode is judged on the simulator's truth (the track entered the
goal ring). Each configuration is the shipped mission with some options overridden (CONFIGS), flown side by side:
`fit: false` (as shipped) and `fit: true` (hyperparameters and pseudo inputs refitted after each episode under the
prior centred on the initial guess, learning/spgp_prior.py, or the learner's own L2 penalty about 0), and the same
two after a demonstration (the demonstrator of fig5_7: turn to the goal, then forward) with the pseudo inputs laid
along the start-goal corridor.

    python -m autonomy.experiments.rings [--out DIR] [--configs NAME,...] [--cache DIR]

Each configuration's result is cached as JSON under --cache (one file per configuration, keyed by its mission text
and fig5_7's VEHICLE_CODE hash),
so a stopped run resumes. Writes DIR/rings.csv, DIR/rings.png (successes with Wilson 95% intervals) and prints
the markdown table docs/results/vehicle.md quotes.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import tempfile
import time

import yaml

from learning.experiments.common import write_csv

EVAL_STARTS, EVAL_SEED, LEARN_SEED = 20, 123, 0
CONFIGS: dict[str, dict] = {
    "untrained": {"learn": False, "episodes": EVAL_STARTS, "evaluate": 0, "seed": EVAL_SEED},
    "fit: false (shipped)": {"fit": False},
    "fit: true (prior weight 1)": {"fit": True, "fit_prior_weight": 1.0},
    "fit: true (no prior: L2 about 0)": {"fit": True, "fit_prior_weight": 0.0},
    # as fig5_7: a demonstration first (16 transitions, then 19 learning episodes: at most 396 transitions), the
    # pseudo inputs along the start-goal corridor
    "demonstration 16 + corridor Z": {"demonstrate": 16, "episodes": 19, "pseudo_input_layout": "corridor"},
    "demonstration 16 + corridor Z (fit: true)": {"demonstrate": 16, "episodes": 19,
                                                 "pseudo_input_layout": "corridor", "fit": True},
}
GOAL_KEY = 17  # the goal: at least 17 of 20


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def shipped_rings(overrides: dict) -> tuple[str, dict]:
    from autonomy.resources import shipped_missions

    with open(shipped_missions()["rings"]) as fh:
        doc = yaml.safe_load(fh)
    task = doc["tasks"][0]
    task.pop("save", None)
    task.update({"seed": LEARN_SEED, "learn": True, "evaluate": EVAL_STARTS, "evaluation_seed": EVAL_SEED})
    task.update(overrides)
    return yaml.safe_dump(doc, sort_keys=False), task


def fly(name: str, overrides: dict, folder: str) -> dict:
    from autonomy.logs.read import open_log
    from autonomy.run import RunOptions, run_mission

    text, task = shipped_rings(overrides)
    path = os.path.join(folder, "rings.yaml")
    with open(path, "w") as fh:
        fh.write(text)
    t0 = time.perf_counter()
    res = run_mission(RunOptions(mission=path, lockstep=True, log_dir=os.path.join(folder, "log"), quiet=True),
                      out=lambda s: None)
    wall = time.perf_counter() - t0
    if res.code != 0:
        raise RuntimeError(f"rings {name}: {res.outcome}")
    log = open_log(res.log)
    truth = [(t, d["pose"]["position"]["y"], d["pose"]["position"]["x"]) for t, d in log.messages("/nav/truth")]
    events = log.messages("/mission/events")
    t0v = events[0][0] - events[0][1]["t"]
    goal, radius = task["goal"], task["ring_radius"]
    judged = "evaluation" if task.get("evaluate") else "learning"
    reached, starts = [], []
    for _, ep in log.messages("/learning/learn_spgp/episode"):
        if ep["phase"] != judged:
            continue
        reached.append(any(math.hypot(n - goal[0], e - goal[1]) <= radius for t, n, e in truth
                           if ep["t_start"] <= t - t0v <= ep["t"]))
        starts.append(ep["start"])
    steps = log.messages("/learning/learn_spgp/step")
    return {"name": name, "overrides": overrides, "reached": [bool(r) for r in reached], "starts": starts,
            "transitions": sum(1 for _, d in steps if d["learned"]), "wall_s": wall}


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(prog="python -m autonomy.experiments.rings", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=".")
    ap.add_argument("--cache", default=None, help="folder of finished configurations (default: OUT/trials)")
    ap.add_argument("--configs", default=",".join(CONFIGS), help="comma-separated names of CONFIGS")
    args = ap.parse_args(argv)
    cache = args.cache or os.path.join(args.out, "trials")
    os.makedirs(cache, exist_ok=True)
    rows = []
    from .fig5_7 import vehicle_code

    names = [c.strip() for c in args.configs.split(",")]
    unknown = [n for n in names if n not in CONFIGS]
    if unknown:
        raise SystemExit(f"rings: unknown configuration {unknown[0]!r} (known: {', '.join(CONFIGS)})")
    for name in names:
        text, _ = shipped_rings(CONFIGS[name])
        key = hashlib.sha256((text + vehicle_code()).encode()).hexdigest()[:16]  # the mission and the code it flies
        path = os.path.join(cache, f"rings_{key}.json")
        if os.path.exists(path):
            with open(path) as fh:
                r = json.load(fh)
        else:
            with tempfile.TemporaryDirectory() as folder:
                r = fly(name, CONFIGS[name], folder)
            with open(path, "w") as fh:
                json.dump(r, fh)
        rows.append(r)
        k, n = sum(r["reached"]), len(r["reached"])
        lo, hi = wilson(k, n)
        print(f"{name}: reached {k}/{n} (Wilson 95% {lo:.2f}-{hi:.2f}) after {r['transitions']} transitions, "
              f"{r['wall_s']:.0f} s wall", flush=True)
    os.makedirs(args.out, exist_ok=True)
    table = []
    for r in rows:
        k, n = sum(r["reached"]), len(r["reached"])
        table.append([r["name"], k, n, *[f"{v:.2f}" for v in wilson(k, n)], r["transitions"]])
    write_csv(os.path.join(args.out, "rings.csv"), ["config", "reached", "starts", "wilson_lo", "wilson_hi",
                                                    "transitions"], table)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, r in enumerate(rows):
        k, n = sum(r["reached"]), len(r["reached"])
        lo, hi = wilson(k, n)
        ax.bar(i, k / n, color="tab:blue" if r["name"] != "untrained" else "grey")
        ax.errorbar(i, k / n, yerr=[[k / n - lo], [hi - k / n]], color="k", capsize=4)
    ax.axhline(GOAL_KEY / EVAL_STARTS, ls="--", color="tab:red", label=f"issue 16's goal ({GOAL_KEY}/{EVAL_STARTS})")
    ax.set_xticks(range(len(rows)), [r["name"] for r in rows], fontsize=8)
    ax.set_ylabel("reached the goal ring (truth)")
    ax.set_ylim(0, 1)
    ax.set_title(f"rings: greedy from {EVAL_STARTS} perturbed starts (evaluation seed {EVAL_SEED}), Wilson 95%")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "rings.png"), dpi=100)
    print("| configuration | reached (truth) | Wilson 95% | learned transitions |")
    print("|---|---|---|---|")
    for row in table:
        print(f"| {row[0]} | {row[1]}/{row[2]} | {row[3]}-{row[4]} | {row[5]} |")
    return rows


if __name__ == "__main__":
    main()
