"""The chapter-4 trial (fig4_4, fig4_5, fig4_7, fig4_8 share it, and one sweep, `ch4_drive`): one continual QTD run
on the road network, as `murk drive` runs it (learning/distributional/continual.run, Algorithm 4), then what the
figures read off it. Kept apart from the figures' claim code so that editing a claim keeps the cached trials.

A config (a dict) names: the learner ("linear" on the 131,073-dim lidar observation, or "tabular" on the vertex:
the oracle-state baseline of 4.3.3), the target policy (greedy | ssd | tolerance), the atoms, the step size alpha
(linear: per observation, divided by the active features of the first one), the atoms' start value `init`, the
halving interval (steps; 0: a constant step size), the crosswalk variant (base | reduced), the steps and the seed.

The trial returns:
- `evals`: an evaluation every steps/EVALS steps (4.3.1: every 10,000 steps of 100,000), the target policy from
  the start vertex (the seed's 123) in a counterfactual world instance: (step, discounted return, steps, reached a
  goal, the action taken at the split (the seed's 117): 0 the left path, 1 the forward path, -1 not visited);
- at the end, the split's atoms read PROBES times (linear: fresh observations of the split, each with its dropout
  and clutter; tabular: the one table entry): their mean per action (`atoms`), the fraction of reads at which
  condition (3.5) holds at atom j in the true direction, the forward path (a2, deterministic) dominating the left
  path (a1, the crosswalk) (`tpr`), and the fraction at which the target policy picks the forward path (`forward`).
"""

from __future__ import annotations

import numpy as np

from ..distributional import policies as P
from ..distributional.continual import Schedule, chooser, linear_learner, run, tabular_learner
from ..worlds.road_network import GAMMA, OBS_DIM, RoadNetwork

EVALS = 10
PROBES = 20
MARGIN = 0.05  # tolerance-SSD's margin (return units; murk's, the seed's future work 7.2.2)
SEED_STRIDE = 100_003  # evaluation instance seeds: seed * SEED_STRIDE + step


def config(learner: str, policy: str, atoms: int, alpha: float, init: float, halve: int, seed: int,
           crosswalk: str = "base", steps: int = 100_000) -> dict:
    return {"learner": learner, "policy": policy, "atoms": atoms, "alpha": alpha, "init": init, "halve": halve,
            "crosswalk": crosswalk, "steps": steps, "seed": seed}


def drive_trial(cfg: dict) -> dict:
    import torch

    torch.set_num_threads(1)
    seed = cfg["seed"]
    linear = cfg["learner"] == "linear"
    net = RoadNetwork(0, crosswalk=cfg["crosswalk"], observing=linear)
    rng = np.random.default_rng(seed)
    obs, _ = net.reset(seed=seed)
    if linear:
        q = linear_learner(OBS_DIM, 2, cfg["atoms"], GAMMA, float(len(obs)), cfg["alpha"], cfg["init"])
        feats = None
    else:
        q = tabular_learner(len(net.vertices), 2, cfg["atoms"], GAMMA, cfg["alpha"], cfg["init"])

        def feats(o, v):
            return np.array([v])
    steps = cfg["steps"]
    sched = Schedule(steps, halve_every=cfg["halve"] or None, evaluate_every=max(steps // EVALS, 1),
                     eval_seed=lambda t: seed * SEED_STRIDE + t)
    out = run(q, net, obs, cfg["policy"], MARGIN, rng, sched, GAMMA, learner_input=feats)
    probe = net.instance(seed + 1)
    probe.state = net.split
    choose = chooser(cfg["policy"], MARGIN, rng)
    reads = []
    for _ in range(PROBES if linear else 1):
        x = probe.observe() if linear else np.array([net.split])
        reads.append(q.all_atoms(x))
    Z = np.array(reads)  # (reads, action, atom)
    S = np.array([P.partial_sums(z) for z in Z])
    return {"evals": [list(e) + [b] for e, b in zip(out.evaluations, out.split_actions, strict=True)],
            "atoms": Z.mean(0).tolist(), "tpr": (S[:, 1] >= S[:, 0]).mean(0).tolist(),
            "forward": float(np.mean([choose(z) == 1 for z in Z])), "active": float(len(obs)) if linear else 1.0}
