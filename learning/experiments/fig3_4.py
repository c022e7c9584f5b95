"""Fig. 3.4: how well quantile regression (QR) and WGF recover the first two moments of a five-component Gaussian
mixture (3.8.1, appendix 8.1.1), for 5, 10, 20 and 50 atoms (ch3_regression.py: the mixture, the stream, the two
learners).

The seed's claim: "Our data shows there to be no statistical difference between QR and WGF regression", from 100
independent trials. Step sizes are tuned alike: each method's step on the same grid GRID (QR: alpha / the
mixture's std; WGF: h, at the minimum temperature EPS), chosen per atom count by TUNE_TRIALS tuning trials (seeds
apart from the evaluation's) as the grid value with the least mean squared moment error (mean and std errors
summed). Then TRIALS evaluation trials per method and atom count, both methods on the same streams.

The test, per moment and atom count: the per-trial absolute errors, WGF minus QR, paired t-test (Holm over the
four atom counts) and TOST with margin MARGIN x the mixture's std. A row holds if no difference is significant
and every atom count is equivalent within the margin; does not hold if a difference is significant; else not
separated.
"""

from __future__ import annotations

import numpy as np

from . import claim_tests as T
from .ch3_regression import ROUNDS, TRUE_MEAN, TRUE_STD, regression_trial, rmse
from .common import Claim, finish, parse, write_csv
from .sweep import Trial, run_trials

ATOMS = (5, 10, 20, 50)
GRID = (0.01, 0.03, 0.1, 0.3, 1.0)
EPS = 0.25  # beta^-1: the appendix's minimum temperature (8.1.3; Fig. 8.1 ablates it)
TRIALS, TUNE_TRIALS = 100, 10
TUNE_SEED = 50_000
MARGIN = 0.1  # x the mixture's std (0.46 return units): the equivalence margin on the mean absolute error
METHODS = ("qr", "wgf")


def tune_score(rs: list[dict]) -> float:
    return float(np.mean([r["mean_err"] ** 2 + r["std_err"] ** 2 for r in rs]))


def draw(res: list[dict], atoms, chosen: dict, trials: int):
    """Violins of the per-trial absolute error of the learned mean (left) and std (right) per atom count, QR and
    WGF side by side; the legend gives each method's tuned steps."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    fig.suptitle(f"Fig. 3.4: QR vs WGF regression of a five-component Gaussian mixture ({trials} trials per method "
                 "and atom count)", fontsize=10)
    pos = np.arange(len(atoms))
    for ax, moment in zip(axes, ("mean", "std"), strict=True):
        for k, (m, dx) in enumerate(zip(METHODS, (-0.18, 0.18), strict=True)):
            errs = [[abs(r[f"{moment}_err"]) for r in res if r["method"] == m and r["n"] == n] for n in atoms]
            if not all(len(e) > 0 for e in errs):
                continue
            bodies = ax.violinplot(errs, positions=pos + dx, widths=0.32, showmedians=True)
            for b in bodies["bodies"]:
                b.set_facecolor(f"C{k}")
            bodies["bodies"][0].set_label(f"{m.upper()} (steps " + ", ".join(f"{chosen[m, n]:g}" for n in atoms)
                                          + ")")
        ax.set_xticks(pos, [str(n) for n in atoms])
        ax.set_title(f"the learned {moment}", fontsize=9)
        ax.set_xlabel("atoms")
        ax.set_ylabel(f"|error| of the {moment} (truth {TRUE_MEAN if moment == 'mean' else TRUE_STD:.2f})")
        ax.legend(fontsize=7)
    return fig


def main(argv: list[str] | None = None) -> list[Claim]:
    import argparse

    pre = argparse.ArgumentParser(prog="murk reproduce fig3_4", add_help=False)
    pre.add_argument("--trials", type=int, default=None)
    pre.add_argument("--tune-trials", type=int, default=None)
    extra, rest = pre.parse_known_args(argv)
    for flag, v in (("--trials", extra.trials), ("--tune-trials", extra.tune_trials)):
        if v is not None and v < 2:
            pre.error(f"{flag} must be at least 2")
    args = parse("fig3_4", rest, __doc__ + f"\nAlso: --trials N (per method and atom count; default {TRIALS}), "
                 f"--tune-trials N (per grid value; default {TUNE_TRIALS}).")
    atoms, grid, trials, tune_trials, rounds = ((5, 10), (0.1, 1.0), 3, 2, 5) if args.quick else \
        (ATOMS, GRID, extra.trials or TRIALS, extra.tune_trials or TUNE_TRIALS, ROUNDS)
    kind = "quick" if args.quick else "full" if args.full else "default"
    reduced = not args.quick and (trials, tune_trials) != (TRIALS, TUNE_TRIALS)
    mode = f"{kind}, {trials} trials per method and atom count, {rounds} rounds; steps tuned on {tune_trials} " \
           f"trials per grid value" + (f" (the protocol's {TRIALS} / {TUNE_TRIALS})" if reduced else "")
    tune = [(m, n, g, EPS, rounds, 50, TUNE_SEED + 1000 * n + k) for m in METHODS for n in atoms for g in grid
            for k in range(tune_trials)]
    tres, treport = run_trials("fig3_4_grid", regression_trial, [Trial(j, seed=j[-1]) for j in tune], args.sweep)
    chosen = {}
    grid_rows = []
    for m in METHODS:
        for n in atoms:
            scores = {g: tune_score([r for r in tres if r["method"] == m and r["n"] == n and r["step"] == g])
                      for g in grid}
            chosen[m, n] = min(scores, key=scores.get)
            grid_rows += [[m, n, g, s, int(g == chosen[m, n])] for g, s in scores.items()]
    jobs = [(m, n, chosen[m, n], EPS, rounds, 50, args.seed + 1000 * n + k) for m in METHODS for n in atoms
            for k in range(trials)]
    res, report = run_trials("fig3_4", regression_trial, [Trial(j, seed=j[-1]) for j in jobs], args.sweep)
    fig = draw(res, atoms, chosen, trials)
    rows, claims = [], []
    for moment in ("mean", "std"):
        comps, parts = [], []
        for m in METHODS:
            rows += [[moment, m, n, chosen[m, n], rmse([r for r in res if r["method"] == m and r["n"] == n], moment)]
                     for n in atoms]
        for n in atoms:
            by_seed = {m: {r["seed"]: abs(r[f"{moment}_err"]) for r in res if r["method"] == m and r["n"] == n}
                       for m in METHODS}
            seeds = sorted(set(by_seed["qr"]) & set(by_seed["wgf"]))
            if len(seeds) < 2:
                continue
            c = T.difference([by_seed["wgf"][s] for s in seeds], [by_seed["qr"][s] for s in seeds], paired=True)
            comps.append(c)
            q = rmse([r for r in res if r["method"] == "qr" and r["n"] == n], moment)
            w = rmse([r for r in res if r["method"] == "wgf" and r["n"] == n], moment)
            parts.append(f"{n}: RMSE WGF {w:.3f} / QR {q:.3f}, abs err WGF - QR {c.text()}")
        margin = MARGIN * TRUE_STD
        verdict = T.no_difference_verdict(comps, margin) if comps else T.TIE
        claims.append(Claim(f"3.8.1 (Fig. 3.4): \"no statistical difference between QR and WGF regression\" in the "
                            f"{moment}", "by atoms " + "; ".join(parts), verdict == T.HOLDS, mode, verdict,
                            test=f"paired t on the trials' absolute errors, Holm over atom counts; TOST margin "
                                 f"{margin:.2f}"))
    import os

    os.makedirs(args.out, exist_ok=True)
    write_csv(os.path.join(args.out, "fig3_4_grid.csv"), ["method", "atoms", "step", "tune_mse", "chosen"], grid_rows)
    return finish("fig3_4", args.out, fig, ["moment", "method", "atoms", "step", "rmse"], rows, claims,
                  [treport, report])


if __name__ == "__main__":
    main()
