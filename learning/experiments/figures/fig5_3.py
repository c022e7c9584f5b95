"""Fig. 5.3's sweep, claim table and drawing; its protocol and trial: learning/experiments/fig5_3.py."""

from __future__ import annotations

import numpy as np

from .. import fig5_3 as protocol
from ..common import Claim, finish, parse
from ..sweep import Trial, run_trials

LOW, HIGH = 10.0, 90.0  # percent retained: between them, retention is adjustable
DATA = (("Mountain Car", "mountain_car"), ("prior", "prior"))  # (the figure's name, the trial's kind)


def draw(retained: dict[str, np.ndarray], trajectories: int, steps: int):
    """Box plots of the percentage retained at each nu (one panel per data set: name -> trajectories x nu), the
    band where retention counts as intermediate shaded."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(6, 6.4), sharex=True)
    fig.suptitle(f"Fig. 5.3: experience low-rank GP-Sarsa retains vs its ALD threshold nu\n({trajectories} "
                 f"trajectories of {steps} steps per data set)", fontsize=10)
    x = np.log10(protocol.NUS)
    for ax, (name, data) in zip(axes, retained.items(), strict=True):
        ax.axhspan(LOW, HIGH, color="0.9", zorder=0, label=f"intermediate ({LOW:.0f}-{HIGH:.0f}% retained)")
        if len(data):
            ax.boxplot(data, positions=x, widths=0.3, manage_ticks=False)
        ax.set_xlim(x[0] - 0.5, x[-1] + 0.5)
        ax.set_ylim(-3, 103)
        ax.set_xticks(x[::2], [f"{v:g}" for v in x[::2]])
        ax.set_title(f"{name}: retained experience vs nu", fontsize=9)
        ax.set_xlabel("log10 nu")
        ax.set_ylabel("% of inputs retained")
        ax.legend(fontsize=7, loc="upper right")
    axes[0].xaxis.set_tick_params(labelbottom=True)
    return fig


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig5_3", argv, protocol.__doc__)
    n, steps = (8, 60) if args.quick else (100, 200)
    mode = f"{'quick' if args.quick else 'full'}, {n} trajectories of {steps} steps"
    jobs = [(kind, args.seed + i, steps) for _, kind in DATA for i in range(n)]
    res, report = run_trials("fig5_3", protocol.retention, [Trial(j, seed=j[1]) for j in jobs], args.sweep)
    from scipy import stats

    nus = protocol.NUS
    retained = {name: np.array([r["retained"] for r in res if r["kind"] == kind]).reshape(-1, len(nus))
                for name, kind in DATA}
    fig = draw(retained, n, steps)
    rows, claims = [], []
    for name, data in retained.items():
        med = np.median(data, axis=0)
        mean, sem = data.mean(0), stats.sem(data, axis=0)
        half = np.where(sem > 0, stats.t.ppf(0.975, len(data) - 1) * sem, 0.0)
        lo, hi = mean - half, mean + half
        middle = int(((lo > LOW) & (hi < HIGH)).sum())
        extreme = int(((hi < LOW) | (lo > HIGH)).sum())
        open_ = len(nus) - middle - extreme
        verdict = ("holds" if middle + open_ < len(nus) / 3 else "does not hold" if middle >= len(nus) / 3
                   else "not separated")
        claims.append(Claim(f"{name}: \"the adjustable range can be limited to only extreme amounts of data "
                            f"retention or rejection\" (5.5.2, Fig. 5.3)",
                            f"of {len(nus)} nu (1e-6..1): {middle} intermediate (95% interval of the mean retention "
                            f"within {LOW:.0f}-{HIGH:.0f}%), {extreme} extreme, {open_} open; median retention "
                            f"{med[0]:.0f}% at nu=1e-6 -> {med[-1]:.0f}% at nu=1", verdict == "holds", mode, verdict))
        rows += [[name, float(nu), float(m), float(np.percentile(data[:, j], 25)), float(np.percentile(data[:, j], 75))]
                 for j, (nu, m) in enumerate(zip(nus, med, strict=True))]
    return finish("fig5_3", args.out, fig, ["data", "nu", "median_retained_pct", "p25", "p75"], rows, claims, [report])
