"""Fig. 5.5: Mountain Car value landscapes of GP-Sarsa and of SPGP-Sarsa with 5 pseudo inputs, before and after
optimising the pseudo inputs (the covariance parameters shared and fixed).

Experience: episodes of an energy-pumping policy (push along the velocity) with 30% random actions, the noisy
reward of ERRATA. The landscape is max_a of the posterior mean over a grid of (x, x_dot). The seed says SPGP-Sarsa
"nearly replicates" GP-Sarsa with a 5 x 5 inversion: we report the correlation of the two landscapes and their
normalised RMS difference, over TRIALS seeds (the figure draws the first): "nearly replicates" is read as a
correlation above REPLICATES (0.9), tested by the 95% t interval of the mean correlation after optimisation
(holds: above 0.9; does not hold: below; else not separated), and the gain from optimising by a paired t-test.
"""

from __future__ import annotations

import numpy as np

from ..gp_sarsa import GPSarsa
from ..kernels import Featurizer, SEKernel
from ..spgp_sarsa import SPGPSarsa
from ..transition import Transition
from ..worlds.mountain_car import MountainCar
from .common import Claim, finish, parse
from .sweep import Trial, run_trials

FEAT = Featurizer(2, n_actions=3)
LENGTHS = [0.3, 0.02, 1.0]
TRIALS = 10
REPLICATES = 0.9  # the landscape correlation read as "nearly replicates"


def experience(seed: int, n: int) -> list[Transition]:
    env, rng = MountainCar(max_steps=200), np.random.default_rng(seed)
    out = []
    s, _ = env.reset(seed=seed)

    def act(state):
        return int(rng.integers(3)) if rng.random() < 0.3 else (2 if state[1] >= 0 else 0)

    a = act(s)
    while len(out) < n:
        s2, r, done, trunc, _ = env.step(a)
        a2 = act(s2)
        out.append(Transition(FEAT(s, a), r, FEAT(s2, a2), terminal=done))
        if done or trunc:
            s, _ = env.reset()
            a = act(s)
        else:
            s, a = s2, a2
    return out


def landscape(learner, xs, vs) -> np.ndarray:
    grid = np.array([[x, v] for v in vs for x in xs])
    vals = np.stack([learner.predict(np.stack([FEAT(g, a) for g in grid]))[0] for a in range(3)])
    return vals.max(0).reshape(len(vs), len(xs))


def trial(job) -> dict:
    """The three landscapes on a res x res grid from n transitions of one seed (the figure is one trial)."""
    n, res, seed = job
    trs = experience(seed, n)
    kern = SEKernel.for_features(FEAT, length_scales=LENGTHS, signal_std=5.0)
    exact = GPSarsa(kern, FEAT.dim, gamma=0.95, noise_std=0.5, capacity=n)
    exact.extend(trs)
    rng = np.random.default_rng(seed + 1)
    Z = np.stack([FEAT([rng.uniform(-1.2, 0.6), rng.uniform(-0.07, 0.07)], int(rng.integers(3))) for _ in range(5)])
    sparse = SPGPSarsa(SEKernel.for_features(FEAT, length_scales=LENGTHS, signal_std=5.0), Z, 0.95, 0.5)
    for tr in trs:
        sparse.update(tr)
    xs, vs = np.linspace(-1.2, 0.6, res), np.linspace(-0.07, 0.07, res)
    v_exact, v_before = landscape(exact, xs, vs), landscape(sparse, xs, vs)
    fit = sparse.fit(max_iter=150, only_z=True)
    v_after = landscape(sparse, xs, vs)
    return {"exact": v_exact, "before": v_before, "after": v_after, "z": sparse.Z, "fit_iterations": fit.iterations}


def compare(v: np.ndarray, v_exact: np.ndarray) -> tuple[float, float]:
    """Correlation with the exact landscape and the RMS difference normalised by its std."""
    corr = float(np.corrcoef(v.ravel(), v_exact.ravel())[0, 1])
    nrmse = float(np.sqrt(np.mean((v - v_exact) ** 2)) / (v_exact.std() + 1e-12))
    return corr, nrmse


def main(argv: list[str] | None = None) -> list[Claim]:
    from scipy import stats

    args = parse("fig5_5", argv, __doc__)
    n, res, trials = (150, 15, 1) if args.quick else (300, 40, TRIALS)
    mode = f"{'quick' if args.quick else 'full'}, {n} transitions, {trials} seeds"
    out, report = run_trials("fig5_5", trial, [Trial((n, res, args.seed + k), seed=args.seed + k)
                                                for k in range(trials)], args.sweep)
    xs, vs = np.linspace(-1.2, 0.6, res), np.linspace(-0.07, 0.07, res)
    v_exact, v_before, v_after, Z = (np.asarray(out[0][k]) for k in ("exact", "before", "after", "z"))
    before = np.array([compare(np.asarray(o["before"]), np.asarray(o["exact"])) for o in out])
    after = np.array([compare(np.asarray(o["after"]), np.asarray(o["exact"])) for o in out])
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, v, title in zip(axes, (v_exact, v_before, v_after), (f"GP-Sarsa ({n}x{n} inversion)",
                                                                  "SPGP-Sarsa m=5, before", "SPGP-Sarsa m=5, after"),
                            strict=True):
        im = ax.imshow(v, origin="lower", extent=(-1.2, 0.6, -0.07, 0.07), aspect="auto")
        ax.set_title(title)
        ax.set_xlabel("x")
        fig.colorbar(im, ax=ax)
    axes[0].set_ylabel("x_dot")
    axes[2].plot(Z[:, 0], Z[:, 1], "rx")  # pseudo inputs that moved off the plot stay off it
    axes[2].set_xlim(-1.2, 0.6)
    axes[2].set_ylim(-0.07, 0.07)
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


if __name__ == "__main__":
    main()
