"""Fig. 5.5's sweep, claim table and drawing; its protocol and trial: learning/experiments/fig5_5.py."""

from __future__ import annotations

import numpy as np

from .. import fig5_5 as protocol
from ..common import Claim, finish, parse
from ..sweep import Trial, run_trials

TRIALS = 10
REPLICATES = 0.9  # the landscape correlation read as "nearly replicates"
X_RANGE, V_RANGE = (-1.2, 0.6), (-0.07, 0.07)  # Mountain Car's position and velocity: the landscape's grid


def compare(v: np.ndarray, v_exact: np.ndarray) -> tuple[float, float]:
    """Correlation with the exact landscape and the RMS difference normalised by its std."""
    corr = float(np.corrcoef(v.ravel(), v_exact.ravel())[0, 1])
    nrmse = float(np.sqrt(np.mean((v - v_exact) ** 2)) / (v_exact.std() + 1e-12))
    return corr, nrmse


def draw(v_exact: np.ndarray, v_before: np.ndarray, v_after: np.ndarray, Z: np.ndarray, n: int, seed: int):
    """The three value landscapes of one seed side by side, each with its colour bar; the optimised pseudo inputs
    on the last (those that moved off the plot are counted in its title, as the seed's move off it too)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.9))
    fig.suptitle(f"Fig. 5.5: Mountain Car value landscapes, max over actions of the posterior mean ({n} "
                 f"transitions, seed {seed})", fontsize=10)
    extent = (*X_RANGE, *V_RANGE)
    inside = (Z[:, 0] >= X_RANGE[0]) & (Z[:, 0] <= X_RANGE[1]) & (Z[:, 1] >= V_RANGE[0]) & (Z[:, 1] <= V_RANGE[1])
    titles = (f"GP-Sarsa ({n}x{n} inversion)", f"SPGP-Sarsa m={len(Z)}, before optimising Z",
              f"SPGP-Sarsa m={len(Z)}, after ({int(inside.sum())} of {len(Z)} pseudo inputs in view)")
    for ax, v, title in zip(axes, (v_exact, v_before, v_after), titles, strict=True):
        im = ax.imshow(v, origin="lower", extent=extent, aspect="auto")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("position x")
        ax.set_ylabel("velocity x_dot")
        fig.colorbar(im, ax=ax).set_label("max_a Q(s, a)")
    if inside.any():
        axes[2].plot(Z[inside, 0], Z[inside, 1], "rx", label="optimised pseudo inputs")
        axes[2].legend(fontsize=7, loc="lower right")
    axes[2].set_xlim(*X_RANGE)
    axes[2].set_ylim(*V_RANGE)
    return fig


def main(argv: list[str] | None = None) -> list[Claim]:
    from scipy import stats

    args = parse("fig5_5", argv, protocol.__doc__)
    n, res, trials = (150, 15, 1) if args.quick else (300, 40, TRIALS)
    mode = f"{'quick' if args.quick else 'full'}, {n} transitions, {trials} seeds"
    out, report = run_trials("fig5_5", protocol.trial, [Trial((n, res, args.seed + k), seed=args.seed + k)
                                                         for k in range(trials)], args.sweep)
    xs, vs = np.linspace(*X_RANGE, res), np.linspace(*V_RANGE, res)
    v_exact, v_before, v_after, Z = (np.asarray(out[0][k]) for k in ("exact", "before", "after", "z"))
    before = np.array([compare(np.asarray(o["before"]), np.asarray(o["exact"])) for o in out])
    after = np.array([compare(np.asarray(o["after"]), np.asarray(o["exact"])) for o in out])
    fig = draw(v_exact, v_before, v_after, Z, n, args.seed)
    ca, cb = after[:, 0], before[:, 0]
    if len(ca) >= 2 and ca.std() > 0:
        lo, hi = stats.t.interval(0.95, len(ca) - 1, loc=ca.mean(), scale=stats.sem(ca))
        verdict = "holds" if lo > REPLICATES else "does not hold" if hi < REPLICATES else "not separated"
        gain = stats.ttest_rel(ca, cb)
        test = (f"95% t interval [{lo:.2f}, {hi:.2f}] against {REPLICATES}; after - before {np.mean(ca - cb):+.2f}, "
                f"paired t p={gain.pvalue:.2g}")
    else:
        verdict, test = "not separated", "one seed: no interval"
    claims = [Claim("\"With only a 5x5 matrix inversion, SPGP-Sarsa nearly replicates the true value landscape\" "
                    "(Fig. 5.5; after optimising the pseudo inputs)",
                    f"landscape correlation with GP-Sarsa's, mean over seeds {ca.mean():.2f} (before optimising "
                    f"{cb.mean():.2f}), normalised RMS difference {after[:, 1].mean():.2f} (before "
                    f"{before[:, 1].mean():.2f}); {test}; like the seed's, our pseudo inputs move beyond the plot",
                    verdict == "holds", mode, verdict)]
    rows = [[x, v, a, b, c] for j, v in enumerate(vs) for i, x in enumerate(xs)
            for a, b, c in [(v_exact[j, i], v_before[j, i], v_after[j, i])]]
    return finish("fig5_5", args.out, fig, ["x", "x_dot", "gp_sarsa", "spgp_before", "spgp_after"], rows, claims,
                  [report])
