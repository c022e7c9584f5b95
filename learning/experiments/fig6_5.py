"""Fig. 6.5: true trajectories of the point robot and the ship as the policy improves (heteroscedastic model,
N = 10), drawn over the eq. 6.11 noise std so one sees where the fixes are poor.

The trials are fig6_4's heteroscedastic N = 10 runs (the same sweep: after fig6_4 this computes nothing), in both
variants. Each update's first trajectory is recorded; the first trial's first, middle and last are drawn. Claim
rows, per world and variant, over the trials (Wilcoxon signed-rank, paired within a trial): the last update's path
ends nearer the goal than the first's, and is shorter. `--ns 20` draws fig6_4's N = 20 runs instead of the seed's
N = 10.
"""

from __future__ import annotations

import numpy as np

from ..worlds.usbl_observed import usbl_std
from .ch6_pg import DEFAULT_TRIALS, OPTIONS_DOC, SWEEP, em_note, pre_parse, select
from .ch6_setups import SETUPS, pg_trial
from .claim_tests import greater_paired
from .common import Claim, finish, mode_name, parse
from .fig6_4 import EPISODES, QUICK_N, SAMPLES, WORLDS, jobs
from .sweep import Trial, run_trials

N = 10


def path_length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum())


def final_distance(p: np.ndarray, goal: np.ndarray) -> float:
    return float(np.linalg.norm(p[-1, :2] - goal[:2]))


def main(argv: list[str] | None = None) -> list[Claim]:
    extra, rest = pre_parse(argv)
    args = parse("fig6_5", rest, __doc__ + OPTIONS_DOC)
    if args.quick:
        n, trials, episodes, samples, updates = QUICK_N, extra.trials or 1, 5, 3, 1  # fig6_4's quick trials
        em = "quick" if extra.em == "seed" else extra.em
    else:
        n, trials, episodes, samples, updates = (N, extra.trials or DEFAULT_TRIALS, extra.episodes or EPISODES,
                                                 SAMPLES, None)
        if extra.ns:  # another batch size of fig6_4's sweep (one N: the figure's paths are of one run)
            if len(extra.ns) != 1:
                raise SystemExit("fig6_5 draws one batch size: --ns N")
            n = extra.ns[0]
        em = extra.em
    mode = f"{mode_name(args)}, {trials} trials, {episodes} episodes, N={n}, EM {em}"
    worlds = tuple(extra.worlds or WORLDS)
    todo = [j for j in jobs([n], trials, episodes, em, extra.variants, args.seed, worlds, samples=samples,
                            updates=updates) if j[1]]  # the heteroscedastic runs
    res, report = run_trials(SWEEP, pg_trial, [Trial(j, seed=j[4]) for j in todo], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(extra.variants), len(worlds), figsize=(5 * len(worlds), 4.4 * len(extra.variants)),
                             squeeze=False)
    gx, gy = np.meshgrid(np.linspace(20, 120, 60), np.linspace(20, 120, 60))
    noise = np.vectorize(usbl_std)(gx, gy)
    rows, claims = [], []
    for vi, v in enumerate(extra.variants):
        for ax, w in zip(axes[vi], worlds, strict=True):
            ran = select(res, world=w, variant=v)
            if not ran:  # every trial failed (reported above)
                ax.set_title(f"{w} ({v}): the trials failed")
                continue
            goal = SETUPS[w].goal
            paths = [[np.asarray(p) for p in r["paths"]] for r in ran]
            ax.contourf(gx, gy, noise, levels=20, cmap="Greys")
            picks = sorted({0, len(paths[0]) // 2, len(paths[0]) - 1})
            for k, u in enumerate(picks):
                p = paths[0][u]
                ax.plot(p[:, 0], p[:, 1], color=plt.cm.plasma(k / max(1, len(picks) - 1)), label=f"update {u}")
            for t, ps in enumerate(paths):
                rows += [[v, w, t, u, final_distance(p, goal), path_length(p)] for u, p in enumerate(ps)]
            ax.plot(*goal[:2], "g*", ms=12)
            ax.set_title(f"{w}, {v} (grey: eq. 6.11 std)")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.legend(fontsize=7)
            d0, d1 = [final_distance(p[0], goal) for p in paths], [final_distance(p[-1], goal) for p in paths]
            l0, l1 = [path_length(p[0]) for p in paths], [path_length(p[-1]) for p in paths]
            vm = f"{mode}, variant {v}"
            verdict, test = greater_paired(d0, d1, "final distance to the goal, first vs last update")
            claims.append(Claim(f"Fig. 6.5 {w}: \"Initially, the path is suboptimal\": the last update's path ends "
                                f"nearer the goal", f"median final distance {np.median(d0):.1f} -> "
                                                     f"{np.median(d1):.1f} m; {em_note(ran)}",
                                verdict == "holds", vm, test=test, verdict=verdict))
            verdict, test = greater_paired(l0, l1, "path length, first vs last update")
            claims.append(Claim(f"6.4.2 {w}: \"the shortening of sample trajectories\" (Fig. 6.5)",
                                f"median path length {np.median(l0):.0f} -> {np.median(l1):.0f} m",
                                verdict == "holds", vm, test=test, verdict=verdict))
    return finish("fig6_5", args.out, fig, ["variant", "world", "trial", "update", "final_distance_m",
                                            "path_length_m"], rows, claims, [report])


if __name__ == "__main__":
    main()
