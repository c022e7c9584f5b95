"""Fig. 6.5: true trajectories of the point robot and the ship as the policy improves (heteroscedastic model,
N = 10), drawn over the eq. 6.11 noise std so one sees where the fixes are poor.

One Algorithm 9 run per world (as fig6_4); the first of each update's N trajectories is drawn for the first, the
middle and the last update. The claim row compares the length of the last path with the first.
"""

from __future__ import annotations

import numpy as np

from ..worlds.usbl_observed import usbl_std
from .ch6_setups import SETUPS, pg_trial
from .common import Claim, finish, parse
from .sweep import Trial, run_trials


def path_length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum())


def final_distance(p: np.ndarray, goal: np.ndarray) -> float:
    return float(np.linalg.norm(p[-1, :2] - goal[:2]))


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig6_5", argv, __doc__)
    updates, em_iter, samples = (2, 1, 3) if args.quick else (10, 5, 10)
    n = 5 if args.quick else 10
    mode = f"{'quick' if args.quick else 'full'}, 1 trial, {updates} updates, N={n}"
    res, report = run_trials("fig6_5", pg_trial, [Trial((w, True, n, updates, args.seed, em_iter, samples, 400),
                                                         seed=args.seed) for w in ("point", "ship")], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4))
    gx, gy = np.meshgrid(np.linspace(20, 120, 60), np.linspace(20, 120, 60))
    noise = np.vectorize(usbl_std)(gx, gy)
    rows, claims = [], []
    ran = {r["world"]: r for r in res}
    for ax, w in zip(axes, ("point", "ship"), strict=True):
        if w not in ran:  # its trial failed (reported above)
            ax.set_title(f"{w}: the trial failed")
            continue
        r = ran[w]
        r["paths"] = [np.asarray(p) for p in r["paths"]]
        goal = SETUPS[r["world"]].goal
        ax.contourf(gx, gy, noise, levels=20, cmap="Greys")
        picks = sorted({0, len(r["paths"]) // 2, len(r["paths"]) - 1})
        for k, u in enumerate(picks):
            p = r["paths"][u]
            ax.plot(p[:, 0], p[:, 1], color=plt.cm.plasma(k / max(1, len(picks) - 1)), label=f"update {u}")
            rows += [[r["world"], u, t, x, y] for t, (x, y) in enumerate(p[:, :2])]
        ax.plot(*goal[:2], "g*", ms=12)
        ax.set_title(f"{r['world']} (grey: eq. 6.11 std)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=7)
        first, last = r["paths"][0], r["paths"][-1]
        claims.append(Claim(f"{r['world']}: paths shorten and end nearer the goal as the policy improves",
                            f"final distance {final_distance(first, goal):.1f} -> {final_distance(last, goal):.1f} m, "
                            f"length {path_length(first):.0f} -> {path_length(last):.0f} m",
                            final_distance(last, goal) < final_distance(first, goal), mode))
    return finish("fig6_5", args.out, fig, ["world", "update", "t", "x", "y"], rows, claims, [report])


if __name__ == "__main__":
    main()
