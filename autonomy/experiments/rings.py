"""The rings task (dissertation 5.5.4) measured as a new user meets it: the shipped missions/rings.yaml
learns (learning seed 0 unless --learn-seeds says more; its `episodes` learning episodes of at most `max_steps`
ticks, so at most 400 transitions), then
flies EVAL_STARTS greedy episodes from the perturbed starts of evaluation seed 123 (+-1 m, heading +-25 deg); the
untrained learner flies the same starts. Every episode is judged on the simulator's truth (the track entered the
goal ring). Each configuration is the shipped mission with some options overridden (CONFIGS), flown side by side:
`fit: false` and `fit: true` (as shipped: hyperparameters and pseudo inputs refitted after each episode under the
prior centred on the initial guess, learning/spgp_prior.py, or the learner's own L2 penalty about 0), and the same
two after a demonstration (the demonstrator of fig5_7: turn to the goal, then forward) with the pseudo inputs laid
along the start-goal corridor.

    python -m autonomy.experiments.rings [--out DIR] [--configs NAME,...] [--learn-seeds 0,1,...] [--cache DIR]

`--learn-seeds` flies every learning configuration once per learning seed (the task's `seed`: its exploration,
its pseudo inputs, its jittered starts), against the same evaluation starts, so the spread between seeds is the
learning's and the Wilson interval of the pooled count is over all its evaluation episodes.

Each configuration's result is cached as JSON under --cache (one file per configuration and learning seed, keyed by
its mission text and the code it flies: `cache_key`), so a stopped run resumes. Writes DIR/rings.csv, DIR/rings.png
(successes with Wilson 95% intervals, each learning seed's rate as a dot) and prints the markdown table
docs/results/vehicle.md quotes.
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
    "fit: false": {"fit": False},
    "fit: true (shipped: prior weight 1)": {"fit": True, "fit_prior_weight": 1.0},
    "fit: true (no prior: L2 about 0)": {"fit": True, "fit_prior_weight": 0.0},
    # as fig5_7: a demonstration first (16 transitions, then 19 learning episodes: at most 396 transitions), the
    # pseudo inputs along the start-goal corridor
    "demonstration 16 + corridor Z": {"demonstrate": 16, "episodes": 19, "pseudo_input_layout": "corridor",
                                      "fit": False},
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


def shipped_rings(overrides: dict, learn_seed: int = LEARN_SEED) -> tuple[str, dict]:
    from autonomy.resources import shipped_missions

    with open(shipped_missions()["rings"]) as fh:
        doc = yaml.safe_load(fh)
    task = doc["tasks"][0]
    task.pop("save", None)
    task.update({"seed": learn_seed, "learn": True, "evaluate": EVAL_STARTS, "evaluation_seed": EVAL_SEED})
    task.update(overrides)
    return yaml.safe_dump(doc, sort_keys=False), task


def fly(name: str, overrides: dict, folder: str, learn_seed: int = LEARN_SEED) -> dict:
    from autonomy.logs.read import open_log
    from autonomy.run import RunOptions, run_mission

    text, task = shipped_rings(overrides, learn_seed)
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
    return {"name": name, "overrides": overrides, "learn_seed": task["seed"], "reached": [bool(r) for r in reached],
            "starts": starts, "transitions": sum(1 for _, d in steps if d["learned"]), "wall_s": wall}


def cache_key(text: str) -> str:
    """16 hex digits over the mission text and the code it flies: the vehicle path (fig5_7's VEHICLE_CODE) and
    every `learning` module the learn_spgp task imports (the learner, its prior, its kernels), so an edit to
    SPGP-Sarsa re-flies the rings rather than reading results of the learner before it."""
    from learning.experiments.sweep.codehash import code_hash

    from .fig5_7 import vehicle_code

    learner = code_hash("autonomy.tasks.learn_spgp").digest
    return hashlib.sha256((text + vehicle_code() + learner).encode()).hexdigest()[:16]


def run_config(name: str, learn_seed: int, cache: str) -> dict:
    """One configuration at one learning seed, from the cache when it was flown before."""
    text, _ = shipped_rings(CONFIGS[name], learn_seed)
    path = os.path.join(cache, f"rings_{cache_key(text)}.json")
    if os.path.exists(path):
        with open(path) as fh:
            r = json.load(fh)
    else:
        with tempfile.TemporaryDirectory() as folder:
            r = fly(name, CONFIGS[name], folder, learn_seed)
        with open(path, "w") as fh:
            json.dump(r, fh)
    r.setdefault("learn_seed", LEARN_SEED)  # records of before --learn-seeds flew seed 0
    k, n = sum(r["reached"]), len(r["reached"])
    lo, hi = wilson(k, n)
    print(f"{name} [learning seed {learn_seed}]: reached {k}/{n} (Wilson 95% {lo:.2f}-{hi:.2f}) after "
          f"{r['transitions']} transitions, {r['wall_s']:.0f} s wall", flush=True)
    return r


def pooled(name: str, runs: list[dict]) -> dict:
    """One configuration's runs over its learning seeds: successes pooled, the count of each seed kept."""
    k = sum(sum(r["reached"]) for r in runs)
    n = sum(len(r["reached"]) for r in runs)
    lo, hi = wilson(k, n)
    return {"name": name, "reached": k, "starts": n, "wilson": (lo, hi),
            "by_seed": [(r["learn_seed"], sum(r["reached"]), len(r["reached"])) for r in runs],
            "transitions": [r["transitions"] for r in runs]}


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(prog="python -m autonomy.experiments.rings", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=".")
    ap.add_argument("--cache", default=None, help="folder of finished configurations (default: OUT/trials)")
    ap.add_argument("--configs", default=",".join(CONFIGS), help="comma-separated names of CONFIGS")
    ap.add_argument("--learn-seeds", default=str(LEARN_SEED),
                    help="comma-separated learning seeds, each learning configuration flown once per seed")
    args = ap.parse_args(argv)
    cache = args.cache or os.path.join(args.out, "trials")
    os.makedirs(cache, exist_ok=True)
    names = [c.strip() for c in args.configs.split(",")]
    unknown = [n for n in names if n not in CONFIGS]
    if unknown:
        raise SystemExit(f"rings: unknown configuration {unknown[0]!r} (known: {', '.join(CONFIGS)})")
    try:
        seeds = [int(s) for s in args.learn_seeds.split(",")]
    except ValueError:
        raise SystemExit(f"rings: --learn-seeds takes comma-separated integers, not {args.learn_seeds!r}") from None
    results = []
    for name in names:
        learns = CONFIGS[name].get("learn", True)
        runs = [run_config(name, s, cache) for s in (seeds if learns else seeds[:1])]  # untrained: no seed to vary
        results.append(pooled(name, runs))
    os.makedirs(args.out, exist_ok=True)
    table = []
    for p in results:
        by_seed = " ".join(f"{s}:{k}/{n}" for s, k, n in p["by_seed"])
        table.append([p["name"], p["reached"], p["starts"], *[f"{v:.2f}" for v in p["wilson"]],
                      round(sum(p["transitions"]) / len(p["transitions"])), by_seed])
    write_csv(os.path.join(args.out, "rings.csv"), ["config", "reached", "starts", "wilson_lo", "wilson_hi",
                                                    "mean_transitions", "by_learning_seed"], table)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, p in enumerate(results):
        rate = p["reached"] / p["starts"]
        lo, hi = p["wilson"]
        ax.bar(i, rate, color="tab:blue" if p["name"] != "untrained" else "grey")
        ax.errorbar(i, rate, yerr=[[rate - lo], [hi - rate]], color="k", capsize=4)
        for _seed, k, n in p["by_seed"]:
            ax.plot(i, k / n, "o", color="tab:orange", ms=3)
    ax.axhline(GOAL_KEY / EVAL_STARTS, ls="--", color="tab:red", label=f"the goal ({GOAL_KEY}/{EVAL_STARTS})")
    ax.plot([], [], "o", color="tab:orange", ms=3, label="one learning seed")
    ax.set_xticks(range(len(results)), [p["name"] for p in results], fontsize=7)
    ax.set_ylabel("reached the goal ring (truth)")
    ax.set_ylim(0, 1)
    ax.set_title(f"rings: greedy from {EVAL_STARTS} perturbed starts (evaluation seed {EVAL_SEED}), "
                 f"learning seeds {args.learn_seeds}; Wilson 95%", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "rings.png"), dpi=100)
    print("| configuration | reached (truth), pooled | Wilson 95% | mean learned transitions | by learning seed |")
    print("|---|---|---|---|---|")
    for row in table:
        print(f"| {row[0]} | {row[1]}/{row[2]} | {row[3]}-{row[4]} | {row[5]} | {row[6]} |")
    return results


if __name__ == "__main__":
    main()
