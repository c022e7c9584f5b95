"""Fig. 6.4: return vs policy updates with the heteroscedastic model and the homoscedastic baseline (Algorithm 9),
N = 5, 10, 20 trajectories per update, the point robot and the ship, in two variants (ch6_setups.VARIANTS: as
printed, and with murk's vehicle fixes).

Each update collects N trajectories with the current (clipped linear / tiled) policy from starts +-10 m about
(40, 40), fits the model on them (warm-started, at most 400 transitions, the EM rule of --em), and takes one fixed
step along the normalised finite-difference gradient from model rollouts (PolicyGradient(normalize=True)). The
seed's episode budget is 200 ("achieves convergence within 200 episodes", 6.4.2): updates = 200 / N. The curve is
the mean *true* return of each update's N trajectories (reward on the true position; the learner sees only the
noisy observations). Claim rows: Mann-Whitney U across trials (hetero vs homo; N = 20 vs 5), Wilcoxon signed-rank
within trials (final vs initial); see claim_tests.
"""

from __future__ import annotations

import numpy as np

from .ch6_pg import (
    DEFAULT_TRIALS,
    OPTIONS_DOC,
    SWEEP,
    better_model,
    faster_with_n,
    improves,
    model_name,
    pre_parse,
    select,
)
from .ch6_setups import pg_trial
from .common import finish, mode_name, parse
from .sweep import Trial, run_trials

EPISODES = 200  # the seed's budget (6.4.2)
SAMPLES, MAX_FIT = 10, 400
WORLDS = ("point", "ship")
QUICK_N = 3  # the quick mode's trajectories per update (8 trials, both variants: under 10 s)


def jobs(ns, trials, episodes, em, variants, seed, worlds=WORLDS, samples=SAMPLES, max_fit=MAX_FIT, updates=None):
    """The Algorithm 9 trials of fig6_4 (fig6_5 draws its own from the same list)."""
    return [(w, het, n, updates or max(1, episodes // n), seed + 1000 * k + n, em, samples, max_fit, v)
            for v in variants for w in worlds for het in (True, False) for n in ns for k in range(trials)]


def main(argv: list[str] | None = None):
    extra, rest = pre_parse(argv)
    args = parse("fig6_4", rest, __doc__ + OPTIONS_DOC)
    if args.quick:
        ns, trials, episodes, samples, updates = extra.ns or [QUICK_N], extra.trials or 1, 5, 3, 1
        em = "quick" if extra.em == "seed" else extra.em  # the quick mode is a smoke test, under 10 s
    else:
        ns, trials, episodes, samples, updates = (extra.ns or [5, 10, 20], extra.trials or DEFAULT_TRIALS,
                                                  extra.episodes or EPISODES, SAMPLES, None)
        em = extra.em
    mode = f"{mode_name(args)}, {trials} trials, {episodes} episodes, EM {em}"
    worlds = tuple(extra.worlds or WORLDS)
    todo = jobs(ns, trials, episodes, em, extra.variants, args.seed, worlds, samples=samples, updates=updates)
    res, report = run_trials(SWEEP, pg_trial, [Trial(j, seed=j[4]) for j in todo], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(extra.variants), len(worlds), figsize=(5 * len(worlds), 3.6 * len(extra.variants)),
                             squeeze=False)
    rows, claims = [], []
    for vi, v in enumerate(extra.variants):
        for ax, w in zip(axes[vi], worlds, strict=True):
            for het, style in ((True, "-"), (False, "--")):
                for n in ns:
                    curves = [r["returns"] for r in select(res, world=w, het=het, N=n, variant=v)]
                    if not curves:  # every trial of this setting failed (reported above)
                        continue
                    mean = np.array(curves).mean(0)
                    ax.plot(np.arange(len(mean)) * n, mean, style, label=f"{model_name(het)} N={n}")
                    rows += [[v, w, model_name(het), n, u, u * n, m, np.median(np.array(curves)[:, u])]
                             for u, m in enumerate(mean)]
            ax.set_title(f"{w} ({v})")
            ax.set_xlabel("episodes (N per update)")
            ax.set_ylabel("mean true return")
            ax.set_yscale("symlog")
            ax.legend(fontsize=7)
            vm = f"{mode}, variant {v}"
            for n in ns:
                claims.append(better_model(res, vm, f"Fig. 6.4 {w}, N={n}: \"outperforms the baseline\" (hetero "
                                                    f"final return > homo)", world=w, N=n, variant=v))
                claims.append(improves(res, vm, f"Fig. 6.4 {w}, N={n}: \"achieves convergence within 200 episodes"
                                                f"\" (hetero final > initial return)", world=w, N=n, het=True,
                                       variant=v))
                claims.append(improves(res, vm, f"Fig. 6.4 {w}, N={n}: homo final > initial return (the seed: "
                                                f"\"can lead to divergence\")", world=w, N=n, het=False, variant=v))
            if min(ns) < max(ns):
                at = min(max(1, episodes // n) for n in ns)
                claims.append(faster_with_n(res, vm, f"6.4.2 {w}: \"as N increases so does the rate of "
                                                     f"convergence\" (hetero, return after {at} updates)",
                                            min(ns), max(ns), at, world=w, het=True, variant=v))
    return finish("fig6_4", args.out, fig, ["variant", "world", "model", "N", "update", "episodes",
                                            "mean_true_return", "median_true_return"], rows, claims, [report])


if __name__ == "__main__":
    main()
