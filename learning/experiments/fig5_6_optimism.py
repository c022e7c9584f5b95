"""Optimism in the face of uncertainty against epsilon-greedy (the seed's future work, 7.2.3), Fig. 5.6 style:
SPGP-Sarsa on Mountain Car, the ASV and the AUV, 100 episodes, the same learner and set-up as fig5_6
(ch5_control.py), acting either epsilon-greedily on the posterior mean (epsilon = 0.1, fig5_6's SPGP-Sarsa trials,
shared through the cache) or on mean + KAPPA * std (KAPPA = 1, the posterior std; no random actions).

The claim row: "optimism learns faster", tested by Welch's t at 95% on the per-trial mean return over all episodes
(the area under the learning curve); the last tenth of the episodes is reported beside it.
"""

from __future__ import annotations

import numpy as np

from . import ch5_stats as S
from .ch5_control import KAPPA, WORLDS, arm, run
from .common import Claim, finish, parse
from .fig5_6 import pick

DEFAULT_TRIALS, FULL_TRIALS = 5, 10
POLICIES = {"egreedy": "epsilon-greedy (0.1)", "optimistic": f"mean + {KAPPA:g} std"}


def main(argv: list[str] | None = None) -> list[Claim]:
    import argparse

    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--episodes", type=int, default=None)
    pre.add_argument("--trials", type=int, default=None)
    pre.add_argument("--worlds", default=None, help="comma-separated subset of the worlds")
    extra, rest = pre.parse_known_args(argv)
    args = parse("fig5_6_optimism", rest, __doc__ + "\nAlso: --episodes N, --trials N (in any mode), --worlds W,W "
                                                    "(a subset of mountain_car,asv,auv; default all).",
                 full=f"100 episodes x {FULL_TRIALS} trials (the default runs {DEFAULT_TRIALS} trials)")
    if args.quick:
        worlds, episodes, trials, steps = ["mountain_car"], extra.episodes or 3, extra.trials or 1, 60
    else:
        worlds, episodes, steps = pick(extra.worlds, list(WORLDS), "--worlds"), extra.episodes or 100, None
        trials = extra.trials or (FULL_TRIALS if args.full else DEFAULT_TRIALS)
    jobs = [arm(w, "spgp_sarsa", args.seed + k, episodes, policy=p, max_steps=steps) for w in worlds
            for p in POLICIES for k in range(trials)]
    res, report = run(args, jobs)
    mode = f"{'quick' if args.quick else 'full' if args.full else 'default'}, {episodes} episodes x {trials} trials"
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(worlds), figsize=(5 * len(worlds), 3.8), squeeze=False)
    rows, claims = [], []
    width = max(1, episodes // 10)
    for ax, w in zip(axes[0], worlds, strict=True):
        R = {p: np.array([r["returns"] for r in res if r["world"] == w and r["policy"] == p]) for p in POLICIES}
        for p, ret in R.items():
            if not len(ret):
                continue
            mean, std = ret.mean(0), ret.std(0)
            ax.plot(mean, label=POLICIES[p])
            ax.fill_between(np.arange(len(mean)), mean - std, mean + std, alpha=0.2)
            rows += [[w, p, ep, float(mean[ep]), float(std[ep]), len(ret)] for ep in range(len(mean))]
        ax.set_title(f"{w}: SPGP-Sarsa")
        ax.set_xlabel("episode")
        ax.legend(fontsize=7)
        if not all(len(R[p]) for p in POLICIES):
            continue
        auc = {p: R[p].mean(1) for p in POLICIES}
        tail = {p: S.window_means(R[p], episodes - width, episodes) for p in POLICIES}
        c, t = S.welch(auc["optimistic"], auc["egreedy"]), S.welch(tail["optimistic"], tail["egreedy"])
        verdict = S.higher(c)
        claims.append(Claim(f"{w}: optimism in the face of uncertainty learns faster than epsilon-greedy (7.2.3: "
                            f"\"expected to be useful in low-data regimes\")",
                            f"mean return over all {episodes} episodes, optimistic {auc['optimistic'].mean():.1f} vs "
                            f"epsilon-greedy {auc['egreedy'].mean():.1f}: {c.text()}; last {width} episodes "
                            f"{tail['optimistic'].mean():.1f} vs {tail['egreedy'].mean():.1f}: {t.text()}",
                            verdict == S.HOLDS, f"{mode}, kappa {KAPPA:g}", verdict))
    axes[0][0].set_ylabel("total reward per episode")
    return finish("fig5_6_optimism", args.out, fig, ["world", "policy", "episode", "mean_return", "std_return",
                                                     "trials"], rows, claims, [report])


if __name__ == "__main__":
    main()
