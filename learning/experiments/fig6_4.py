"""Fig. 6.4: return vs policy updates with the heteroscedastic model and the homoscedastic baseline (Algorithm 9),
N = 5, 10, 20 trajectories per update, the point robot and the ship.

Each update collects N trajectories with the current (clipped linear / tiled) policy from starts +-10 m about
(40, 40), fits the model on them (warm-started, at most 400 transitions, EM capped), and takes one fixed step along
the normalised finite-difference gradient from model rollouts (PolicyGradient(normalize=True)). The curve is the
mean *true* return of each update's N trajectories (reward on the true position; the learner sees only the noisy
observations).
"""

from __future__ import annotations

import numpy as np

from .ch6_setups import pg_trial
from .common import Claim, finish, parse
from .sweep import Trial, run_trials


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig6_4", argv, __doc__)
    if args.quick:
        ns, trials, updates, em_iter, samples = [5], 1, 2, 1, 3
    else:
        ns, trials, updates, em_iter, samples = [5, 10, 20], 2, 10, 5, 10
    mode = f"{'quick' if args.quick else 'full'}, {trials} trials, {updates} updates, EM cap {em_iter}"
    jobs = [(w, het, n, updates, args.seed + 1000 * k + n, em_iter, samples, 400)
            for w in ("point", "ship") for het in (True, False) for n in ns for k in range(trials)]
    res, report = run_trials("fig6_4", pg_trial, [Trial(j, seed=j[4]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    rows, claims = [], []
    for ax, w in zip(axes, ("point", "ship"), strict=True):
        for het, style in ((True, "-"), (False, "--")):
            for n in ns:
                curves = np.array([r["returns"] for r in res if r["world"] == w and r["het"] == het and r["N"] == n])
                if not len(curves):  # every trial of this setting failed (reported above)
                    continue
                mean = curves.mean(0)
                ax.plot(range(len(mean)), mean, style, label=f"{'hetero' if het else 'homo'} N={n}")
                rows += [[w, "hetero" if het else "homo", n, u, m] for u, m in enumerate(mean)]
        ax.set_title(w)
        ax.set_xlabel("policy update")
        ax.set_ylabel("mean true return")
        ax.legend(fontsize=7)
        for n in ns:
            def final(het, n=n, w=w):
                return np.mean([r["returns"][-1] for r in res if r["world"] == w and r["het"] == het and r["N"] == n])

            first = np.mean([r["returns"][0] for r in res if r["world"] == w and r["N"] == n])
            h, b = final(True), final(False)
            claims.append(Claim(f"{w}, N={n}: the heteroscedastic model learns a better policy than the "
                                f"homoscedastic one", f"final return {h:.0f} vs {b:.0f} (initial {first:.0f})",
                                h > b, mode))
            claims.append(Claim(f"{w}, N={n}: learning with the heteroscedastic model improves the return",
                                f"{first:.0f} -> {h:.0f}", h > first, mode))
    return finish("fig6_4", args.out, fig, ["world", "model", "N", "update", "mean_true_return"], rows, claims,
                  [report])


if __name__ == "__main__":
    main()
