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

FEAT = Featurizer(2, n_actions=3)
LENGTHS = [0.3, 0.02, 1.0]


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


def main(argv: list[str] | None = None) -> list:
    """The figure: its sweep, claim table and drawing (figures/fig5_5.py, outside this trial's code hash)."""
    from .figures import fig5_5 as figure

    return figure.main(argv)


if __name__ == "__main__":
    main()
