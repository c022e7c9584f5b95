"""Shared by fig4_5, fig4_7 and fig4_8: continual QTD runs on the road network (as `murk drive`, Algorithm 4).

`split_trial` learns with the behaviour policy (0.7 / 0.3) and a greedy target, linear on the lidar observation or
tabular on the vertex (the seed's comparison; the tabular learner is told the hidden state, the linear one never
is), and at every visit of the split vertex records whether condition (3.5) holds at each atom index j in the
direction the true return distributions imply: action 0 (the branch without the sidewalk) dominates action 1
(equal mean, more spread). The true-positive rate per j is over the second half of the visits.
"""

from __future__ import annotations

import numpy as np

from ..distributional import policies as P
from ..distributional.continual import Schedule, pessimistic_learner, run
from ..distributional.qtd import TabularQTD
from ..worlds.road_network import GAMMA, OBS_DIM, RoadNetwork


def split_trial(job) -> dict:
    kind, atoms, steps, seed = job
    import torch

    torch.set_num_threads(1)
    net = RoadNetwork(0)
    rng = np.random.default_rng(seed)
    obs, _ = net.reset(seed=seed)
    if kind == "linear":
        q = pessimistic_learner(OBS_DIM, 2, atoms, GAMMA, len(obs))

        def feats(o, v):
            return o
    else:
        q = TabularQTD(len(net.vertices), 2, atoms, gamma=GAMMA, alpha=0.5)
        q.W[:] = -1.0 / (1.0 - GAMMA)

        def feats(o, v):
            return np.array([v])
    hits = []

    def at_split(q, x, step):
        S = P.partial_sums(q.all_atoms(x))
        hits.append(S[0] >= S[1])

    run(q, net, obs, "greedy", 0.0, rng, Schedule(steps, halve_every=None), GAMMA, at_split=at_split,
        learner_input=feats)
    late = np.array(hits[len(hits) // 2:]) if hits else np.zeros((0, atoms))
    return {"kind": kind, "atoms": atoms, "seed": seed, "visits": len(hits),
            "tpr": late.mean(0).tolist() if len(late) else [float("nan")] * atoms}


def tpr_figure(name: str, atoms: int, argv, doc: str):
    from .common import Claim, finish, parse
    from .sweep import Trial, run_trials

    args = parse(name, argv, doc)
    steps, seeds = (400, 1) if args.quick else (30000, 3)
    mode = f"{'quick' if args.quick else 'full'}, {seeds} seeds, {steps} steps"
    jobs = [(k, atoms, steps, args.seed + s) for k in ("linear", "tabular") for s in range(seeds)]
    res, report = run_trials(name, split_trial, [Trial(j, seed=j[3]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.8))
    rows, means = [], {}
    for k, style in (("linear", "o-"), ("tabular", "s--")):
        runs = [r["tpr"] for r in res if r["kind"] == k]
        if not runs:  # every trial of this learner failed (reported above)
            means[k] = float("nan")
            continue
        t = np.nanmean(np.array(runs), 0)
        means[k] = float(np.nanmean(t))
        ax.plot(range(1, atoms + 1), t, style, label=k)
        rows += [[k, j + 1, v] for j, v in enumerate(t)]
    ax.set_xlabel("atom index j")
    ax.set_ylabel("true-positive rate of (3.5) at j")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(f"SSD at the split vertex, {atoms} atoms")
    ax.legend()
    claims = [Claim(f"{atoms} atoms: linear SSD misclassifies at the split vertex (the seed's own finding)",
                    f"mean TPR over j: linear {means['linear']:.2f}, tabular {means['tabular']:.2f}",
                    means["linear"] < 0.9, mode),
              Claim(f"{atoms} atoms: the tabular learner classifies better than the linear one",
                    f"{means['tabular']:.2f} vs {means['linear']:.2f}", means["tabular"] > means["linear"], mode)]
    return finish(name, args.out, fig, ["learner", "j", "tpr"], rows, claims, [report])
