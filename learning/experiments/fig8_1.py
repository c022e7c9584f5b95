"""Fig. 8.1 (appendix 8.1.2): ablation of the proximal loss's minimum temperature beta^-1 and step size h, on the
regression comparison of Fig. 3.4 (ch3_regression.py: the same mixture, stream and WGF learner): the RMSE of the
learned atoms' mean and std over TRIALS trials per cell, at ATOMS atoms (the seed does not say how many).

The seed's grids: beta^-1 in {0.01, 0.1, 0.2, 0.25, 0.5, 0.9}, h in {0.01, 0.1, 0.5, 1, 10}; 50 trials. The seed
states no result beyond "Ablations informed the parameterization of the proximal loss" (3.8.1). The claim rows
read that as "the parameterisation matters", per moment and per parameter: at the other parameter's best value,
the per-trial absolute errors of the best and the worst value on the grid, Welch test (holds: a significant
difference; does not hold: none, the parameter does not matter on this grid). The best cell is reported beside
the setting fig3_4 uses (beta^-1 = 0.25, h tuned).
"""

from __future__ import annotations

import numpy as np

from . import claim_tests as T
from .ch3_regression import ROUNDS, TRUE_MEAN, TRUE_STD, regression_trial, rmse
from .common import Claim, finish, parse
from .sweep import Trial, run_trials

TEMPERATURES = (0.01, 0.1, 0.2, 0.25, 0.5, 0.9)
STEPS = (0.01, 0.1, 0.5, 1.0, 10.0)
ATOMS, TRIALS = 10, 50
MOMENTS = ("mean", "std")


def draw(grids: dict[str, np.ndarray], temps, steps, trials: int):
    """One heat map per moment (name -> RMSE over beta^-1 x h), each cell's RMSE written in it."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(grids), figsize=(11, 4.2))
    fig.suptitle(f"Fig. 8.1: WGF's minimum temperature and step size ablated ({ATOMS} atoms, {trials} trials per "
                 "cell)", fontsize=10)
    for ax, (moment, grid) in zip(axes, grids.items(), strict=True):
        im = ax.imshow(grid, cmap="viridis", aspect="auto")
        for i in range(len(temps)):
            for j in range(len(steps)):
                ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", color="w", fontsize=7)
        ax.set_xticks(range(len(steps)), [f"{h:g}" for h in steps])
        ax.set_yticks(range(len(temps)), [f"{e:g}" for e in temps])
        ax.set_xlabel("step size h")
        ax.set_ylabel("minimum temperature beta^-1")
        ax.set_title(f"RMSE of the {moment} (truth {TRUE_MEAN if moment == 'mean' else TRUE_STD:.2f})", fontsize=9)
        fig.colorbar(im, ax=ax).set_label(f"RMSE of the learned {moment}")
    return fig


def main(argv: list[str] | None = None) -> list[Claim]:
    import argparse

    pre = argparse.ArgumentParser(prog="murk reproduce fig8_1", add_help=False)
    pre.add_argument("--trials", type=int, default=None)
    extra, rest = pre.parse_known_args(argv)
    if extra.trials is not None and extra.trials < 2:
        pre.error("--trials must be at least 2")
    args = parse("fig8_1", rest, __doc__ + f"\nAlso: --trials N (per cell; default {TRIALS}).")
    temps, steps, trials, rounds = ((0.1, 0.9), (0.1, 1.0), 2, 4) if args.quick else \
        (TEMPERATURES, STEPS, extra.trials or TRIALS, ROUNDS)
    kind = "quick" if args.quick else "full" if args.full else "default"
    mode = f"{kind}, {trials} trials per cell" + ("" if args.quick or trials == TRIALS else f" (the seed's {TRIALS})") \
        + f", {ATOMS} atoms, {rounds} rounds"
    jobs = [("wgf", ATOMS, h, e, rounds, 50, args.seed + k) for e in temps for h in steps for k in range(trials)]
    res, report = run_trials("fig8_1", regression_trial, [Trial(j, seed=j[-1]) for j in jobs], args.sweep)
    cell = {(e, h): [r for r in res if r["eps"] == e and r["step"] == h] for e in temps for h in steps}
    grids = {moment: np.array([[rmse(cell[e, h], moment) for h in steps] for e in temps]) for moment in MOMENTS}
    fig = draw(grids, temps, steps, trials)
    rows, claims = [], []
    for moment, grid in grids.items():
        rows += [[moment, e, h, grid[i, j]] for i, e in enumerate(temps) for j, h in enumerate(steps)]
        if not np.isfinite(grid).any():
            continue
        bi, bj = np.unravel_index(np.nanargmin(grid), grid.shape)
        for name, values, line in (("h", steps, grid[bi]), ("beta^-1", temps, grid[:, bj])):
            lo, hi = int(np.nanargmin(line)), int(np.nanargmax(line))
            cells = [cell[temps[bi], v] for v in steps] if name == "h" else [cell[v, steps[bj]] for v in temps]
            best = [abs(r[f"{moment}_err"]) for r in cells[lo]]
            worst = [abs(r[f"{moment}_err"]) for r in cells[hi]]
            if len(best) < 2 or len(worst) < 2:
                continue
            c = T.difference(worst, best)
            verdict = T.HOLDS if c.p < T.ALPHA and c.diff > 0 else T.FAILS
            at = f"beta^-1 = {temps[bi]:g}" if name == "h" else f"h = {steps[bj]:g}"
            claims.append(Claim(f"3.8.1 / 8.1.2 (Fig. 8.1): \"Ablations informed the parameterization of the proximal "
                                f"loss\": {name} matters for the {moment}",
                                f"at {at}: RMSE from {line[lo]:.3f} ({name} = {values[lo]:g}) to {line[hi]:.3f} "
                                f"({name} = {values[hi]:g}); abs err worst - best {c.text()} (Welch); best cell "
                                f"beta^-1 = {temps[bi]:g}, h = {steps[bj]:g}", verdict == T.HOLDS, mode, verdict))
    return finish("fig8_1", args.out, fig, ["moment", "beta_inv", "h", "rmse"], rows, claims, [report])


if __name__ == "__main__":
    main()
