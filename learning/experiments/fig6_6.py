"""Fig. 6.6: the 6-DOF AUV (worlds/auv6.py) learning to navigate, heteroscedastic vs homoscedastic model,
return on a log scale.

N = 10 trajectories of T = 180 one-second steps per update (ERRATA: the printed T = 100 x 0.2 s cannot reach the
goal), each model trained on 300 of the 1,800 transitions (a random subset: the GP's cubic cost), EM capped.
The seed reports good early returns that degrade as model bias grows, for both models.
"""

from __future__ import annotations

import numpy as np

from .ch6_setups import pg_trial
from .common import Claim, finish, parse
from .sweep import Trial, run_trials


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig6_6", argv, __doc__)
    n, trials, updates, em_iter, samples, max_fit = (2, 1, 1, 1, 2, 60) if args.quick else (10, 3, 8, 3, 5, 300)
    mode = f"{'quick' if args.quick else 'full'}, {trials} trials, {updates} updates, N={n}, {max_fit} fit points"
    jobs = [("auv", het, n, updates, args.seed + k, em_iter, samples, max_fit) for het in (True, False)
            for k in range(trials)]
    res, report = run_trials("fig6_6", pg_trial, [Trial(j, seed=j[4]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    rows, curves = [], {}
    for het in (True, False):
        runs = [r["returns"] for r in res if r["het"] == het]
        if not runs:  # every trial of this model failed (reported above): nan claims, no curve
            curves[het] = np.full(1, np.nan)
            continue
        c = curves[het] = np.array(runs).mean(0)
        ax.semilogy(range(len(c)), -c, "-o" if het else "--s", label="heteroscedastic" if het else "homoscedastic")
        rows += [["hetero" if het else "homo", u, v] for u, v in enumerate(c)]
    ax.set_xlabel("policy update")
    ax.set_ylabel("-(mean true return)  (log)")
    ax.set_title("6-DOF AUV")
    ax.legend()
    h, b = curves[True], curves[False]
    best = int(np.argmax(h))
    claims = [
        Claim("AUV: the heteroscedastic model does well early, then degrades as model bias grows",
              f"hetero return {h[0]:.3g} -> best {h[best]:.3g} (update {best}) -> final {h[-1]:.3g}",
              best < len(h) - 1 and h[best] > h[0] and h[-1] < h[best], mode),
        Claim("AUV: both models end with poor asymptotic returns",
              f"final hetero {h[-1]:.3g}, homo {b[-1]:.3g} vs initial {h[0]:.3g}", h[-1] <= h[0] and b[-1] <= b[0],
              mode),
    ]
    return finish("fig6_6", args.out, fig, ["model", "update", "mean_true_return"], rows, claims, [report])


if __name__ == "__main__":
    main()
