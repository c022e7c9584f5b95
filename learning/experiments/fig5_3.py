"""Fig. 5.3: how much experience low-rank GP-Sarsa retains as a function of its ALD threshold nu.

Trajectories from Mountain Car under a random policy (features x, x_dot and the one-hot action) and from a 1-D
random walk whose rewards are prior draws; for each nu on a log grid, the percentage of tested inputs that joined
the dictionary. The seed claims the adjustable range is limited to extreme retention or rejection. Test: at each
nu of the grid (1e-6 to 1, signal variance 1), the 95% t interval of the mean retention over the trajectories;
a grid point is intermediate if its interval lies within (10%, 90%), extreme if outside [10%, 90%], else open.
The claim holds if fewer than a third of the grid points could be intermediate (intermediate + open < 1/3), does
not hold if a third or more are intermediate, else not separated.
"""

from __future__ import annotations

import numpy as np

from ..kernels import Featurizer, SEKernel
from ..lowrank_gp_sarsa import LowRankGPSarsa
from ..transition import Transition
from ..worlds.mountain_car import MountainCar
from .common import Claim, finish, parse
from .sweep import Trial, run_trials

NUS = np.logspace(-6, 0, 13)
LOW, HIGH = 10.0, 90.0  # percent retained: between them, retention is adjustable


def mc_trajectory(seed: int, steps: int) -> list[Transition]:
    env, rng = MountainCar(max_steps=steps), np.random.default_rng(seed)
    feat = Featurizer(2, n_actions=3)
    s, _ = env.reset(seed=seed)
    a = int(rng.integers(3))
    out = []
    for _ in range(steps):
        s2, r, done, trunc, _ = env.step(a)
        a2 = int(rng.integers(3))
        out.append(Transition(feat(s, a), r, feat(s2, a2), terminal=done))
        if done or trunc:
            break
        s, a = s2, a2
    return out


def prior_trajectory(seed: int, steps: int) -> list[Transition]:
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(0.0, 0.3, steps + 1))[:, None]
    k = SEKernel([0], np.array([0.0, 0.0]))
    q = np.linalg.cholesky(k(x, x) + 1e-8 * np.eye(len(x))) @ rng.normal(size=len(x))
    return [Transition(x[i], float(q[i] - 0.9 * q[i + 1] + 0.1 * rng.normal()), x[i + 1]) for i in range(steps)]


def retention(job) -> dict:
    kind, seed, steps = job
    if kind == "mountain_car":
        trs, kern = mc_trajectory(seed, steps), SEKernel([0, 1, 2, 2, 2], np.log([0.2, 0.015, 1.0, 1.0]))
        dim = 5
    else:
        trs, kern, dim = prior_trajectory(seed, steps), SEKernel([0], np.array([0.0, 0.0])), 1
    out = []
    for nu in NUS:
        low = LowRankGPSarsa(kern, dim, nu=float(nu), gamma=0.9, noise_std=0.1)
        for tr in trs:
            low.update(tr)
        out.append(100.0 * low.retention)
    return {"kind": kind, "seed": seed, "retained": out}


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig5_3", argv, __doc__)
    n, steps = (8, 60) if args.quick else (100, 200)
    mode = f"{'quick' if args.quick else 'full'}, {n} trajectories of {steps} steps"
    jobs = [(kind, args.seed + i, steps) for kind in ("mountain_car", "prior") for i in range(n)]
    res, report = run_trials("fig5_3", retention, [Trial(j, seed=j[1]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    from scipy import stats

    rows, claims = [], []
    for ax, name, kind in zip(axes, ("Mountain Car", "prior"), ("mountain_car", "prior"), strict=True):
        data = np.array([r["retained"] for r in res if r["kind"] == kind]).reshape(-1, len(NUS))
        ax.boxplot(data, positions=np.log10(NUS), widths=0.3)
        ax.set_title(f"{name}: retained experience vs nu")
        ax.set_ylabel("% retained")
        med = np.median(data, axis=0)
        mean, sem = data.mean(0), stats.sem(data, axis=0)
        half = np.where(sem > 0, stats.t.ppf(0.975, len(data) - 1) * sem, 0.0)
        lo, hi = mean - half, mean + half
        middle = int(((lo > LOW) & (hi < HIGH)).sum())
        extreme = int(((hi < LOW) | (lo > HIGH)).sum())
        open_ = len(NUS) - middle - extreme
        verdict = ("holds" if middle + open_ < len(NUS) / 3 else "does not hold" if middle >= len(NUS) / 3
                   else "not separated")
        claims.append(Claim(f"{name}: \"the adjustable range can be limited to only extreme amounts of data "
                            f"retention or rejection\" (5.5.2, Fig. 5.3)",
                            f"of {len(NUS)} nu (1e-6..1): {middle} intermediate (95% interval of the mean retention "
                            f"within {LOW:.0f}-{HIGH:.0f}%), {extreme} extreme, {open_} open; median retention "
                            f"{med[0]:.0f}% at nu=1e-6 -> {med[-1]:.0f}% at nu=1", verdict == "holds", mode, verdict))
        rows += [[name, float(nu), float(m), float(np.percentile(data[:, j], 25)), float(np.percentile(data[:, j], 75))]
                 for j, (nu, m) in enumerate(zip(NUS, med, strict=True))]
    axes[-1].set_xlabel("log10 nu")
    return finish("fig5_3", args.out, fig, ["data", "nu", "median_retained_pct", "p25", "p75"], rows, claims, [report])


if __name__ == "__main__":
    main()
