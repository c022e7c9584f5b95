"""Fig. 4.5: greedy vs SSD target policies on the road network (Algorithm 4 as `murk drive` runs it: behaviour
0.7 / 0.3, 32 atoms, the step size halving every 10k steps): the counterfactual evaluation return ten times per
run (once in quick mode) against the optimal return from value iteration on the true graph. Also tolerance-SSD
(margin MARGIN, the seed's future work 7.2.2) against plain SSD: after learning, how often each target policy sends
the robot down the deterministic branch at the split (the two branches have equal value; the sidewalk one is
noisier), over 200 fresh observations of the split vertex."""

from __future__ import annotations

import numpy as np

from .common import Claim, finish, parse
from .sweep import Trial, run_trials

MARGIN = 0.05
POLICIES = ("greedy", "ssd", "tolerance")


def drive_trial(job) -> dict:
    policy, steps, seed, n_evals = job
    import torch

    from ..distributional.continual import Schedule, pessimistic_learner, run, target_choice
    from ..worlds.road_network import GAMMA, OBS_DIM, RoadNetwork

    torch.set_num_threads(1)
    net = RoadNetwork(0)
    rng = np.random.default_rng(seed)
    obs, _ = net.reset(seed=seed)
    q = pessimistic_learner(OBS_DIM, 2, 32, GAMMA, len(obs))
    every = max(steps // n_evals, 1)
    sched = Schedule(steps, evaluate_every=every, eval_seed=lambda t: seed * 100 + t)
    out = run(q, net, obs, policy, MARGIN, rng, sched, GAMMA)
    evals = [(t, ret) for t, ret, _, _ in out.evaluations]
    probe = net.instance(seed + 999)
    safe = 1 - next(a for a in (0, 1) if any(v.sidewalk for v in [net.vertices[net.succ[net.split][a]]]))
    picks = []
    for _ in range(200):  # the target policy at the split, on fresh (dropout + clutter) observations
        probe.state = net.split
        picks.append(target_choice(q, probe.observe(), policy, MARGIN, rng)[0] == safe)
    return {"policy": policy, "seed": seed, "evals": evals, "optimal": float(net.value_iteration()[net.start].max()),
            "safe_fraction": float(np.mean(picks))}


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig4_5", argv, __doc__)
    steps, seeds, n_evals = (200, 1, 1) if args.quick else (100_000, 3, 10)
    mode = f"{'quick' if args.quick else 'full'}, {seeds} seeds, {steps} steps"
    jobs = [(p, steps, args.seed + s, n_evals) for p in POLICIES for s in range(seeds)]
    res, report = run_trials("fig4_5", drive_trial, [Trial(j, seed=j[2]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.8))
    rows, final, safe = [], {}, {}
    opt = res[0]["optimal"]
    for p, style in (("greedy", "o-"), ("ssd", "s--"), ("tolerance", "^:")):
        ev = np.array([[v for _, v in r["evals"]] for r in res if r["policy"] == p])
        if not len(ev):  # every trial of this policy failed (reported above)
            final[p] = safe[p] = float("nan")
            continue
        ts = [t for t, _ in res[0]["evals"]]
        ax.plot(ts, ev.mean(0), style, label=p)
        rows += [[p, t, v] for t, v in zip(ts, ev.mean(0), strict=True)]
        final[p] = float(ev[:, -1].mean())
        safe[p] = float(np.mean([r["safe_fraction"] for r in res if r["policy"] == p]))
    ax.axhline(opt, color="k", lw=0.8, label="optimal (value iteration)")
    ax.set_xlabel("step")
    ax.set_ylabel("evaluation return (discounted)")
    ax.legend()
    claims = [Claim("the SSD target policy preserves the greedy policy's performance",
                    f"final evaluation return SSD {final['ssd']:.2f}, greedy {final['greedy']:.2f}, optimal {opt:.2f}",
                    abs(final["ssd"] - final["greedy"]) <= 0.1 * abs(opt), mode),
              Claim("continual QTD on 131,073-dim lidar learns a near-optimal target policy",
                    f"greedy {final['greedy']:.2f} vs optimal {opt:.2f}", final["greedy"] >= 1.1 * opt, mode),
              Claim(f"(murk's) tolerance-SSD, margin {MARGIN}, prefers the deterministic branch more than SSD",
                    f"deterministic branch at the split: tolerance {safe['tolerance']:.2f}, SSD {safe['ssd']:.2f}, "
                    f"greedy {safe['greedy']:.2f}; final return tolerance {final['tolerance']:.2f}",
                    safe["tolerance"] > safe["ssd"], mode)]
    return finish("fig4_5", args.out, fig, ["policy", "step", "mean_evaluation_return"], rows, claims, [report])


if __name__ == "__main__":
    main()
