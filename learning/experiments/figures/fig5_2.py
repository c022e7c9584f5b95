"""Fig. 5.2's sweep, claim table and drawing; its protocol and trial: learning/experiments/fig5_2.py."""

from __future__ import annotations

import numpy as np

from .. import fig5_2 as protocol
from ..common import Claim, finish, parse
from ..sweep import Trial, run_trials


def draw(ms: list[int], before: list[list[float]], after: list[list[float]], subsets: int):
    """Box plots of L_sparse / L_exact per m, before and after optimising Z, beside the exact ratio 1."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    pos = np.arange(len(ms))
    for values, shift, colour, label in ((before, -0.15, "tab:orange", "before optimising Z"),
                                         (after, 0.15, "tab:blue", "after optimising Z")):
        drawn = ax.boxplot(values, positions=pos + shift, widths=0.25, patch_artist=True)
        for box in drawn["boxes"]:
            box.set(facecolor=colour, alpha=0.5)
        drawn["boxes"][0].set_label(label)
    ax.set_xticks(pos, [str(m) for m in ms])
    ax.axhline(1.0, color="k", lw=0.8, label="exact GP-Sarsa (ratio 1)")
    ax.legend(fontsize=8)
    ax.set_xlabel("pseudo inputs m")
    ax.set_ylabel("L_sparse / L_exact")
    ax.set_title(f"Fig. 5.2: SPGP-Sarsa's log likelihood relative to the exact\nGP-Sarsa's ({subsets} random subsets "
                 "of the inputs per m)", fontsize=10)
    return fig


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig5_2", argv, protocol.__doc__)
    ms, subsets = ([2, 8], 3) if args.quick else ([2, 5, 10, 20, 40], 100)
    mode = f"{'quick' if args.quick else 'full'}, {subsets} subsets per m"
    jobs = [(args.seed, m, 1000 * m + s) for m in ms for s in range(subsets)]
    res, report = run_trials("fig5_2", protocol.trial, [Trial(j, seed=j[2]) for j in jobs], args.sweep)
    before = [[b for m_, b, _ in res if m_ == m] for m in ms]
    after = [[a for m_, _, a in res if m_ == m] for m in ms]
    fig = draw(ms, before, after, subsets)
    from scipy import stats

    med_a = [float(np.median(v)) for v in after]
    dist_a = np.concatenate([np.abs(np.asarray(v) - 1) for v in after])
    m_of = np.concatenate([[m] * len(v) for m, v in zip(ms, after, strict=True)])
    rho = stats.spearmanr(m_of, dist_a)
    p_more = float(rho.pvalue / 2) if rho.statistic < 0 else 1.0 - float(rho.pvalue / 2)
    more = "holds" if p_more < 0.05 else "does not hold" if rho.statistic > 0 and rho.pvalue < 0.05 else \
        "not separated"
    per_m = []
    for m, b_, a_ in zip(ms, before, after, strict=True):
        d = np.abs(np.asarray(b_) - 1) - np.abs(np.asarray(a_) - 1)  # > 0: optimising brought it closer
        p = float(stats.wilcoxon(d).pvalue) if np.any(d != 0) and len(d) > 1 else float("nan")
        direction = np.median(d) if np.median(d) != 0 else d.mean()
        word = "not separated" if not p < 0.05 else "holds" if direction > 0 else "does not hold"
        per_m.append((m, float(np.median(np.abs(np.asarray(b_) - 1))), float(np.median(np.abs(np.asarray(a_) - 1))),
                      p, word))
    words = [w for *_, w in per_m]
    helps = "holds" if all(w == "holds" for w in words) else "does not hold" if "does not hold" in words else \
        "not separated"
    claims = [
        Claim("\"Although more pseudo inputs improve the approximation and eventually match the exact predictive "
              "posterior\" (5.5.1, Fig. 5.2)",
              f"median ratio after optimisation {med_a[0]:.3f} at m={ms[0]} -> {med_a[-1]:.3f} at m={ms[-1]}; "
              f"Spearman rho(m, |ratio - 1|) {rho.statistic:+.2f}, one-sided p={p_more:.2g}, {len(dist_a)} subsets",
              more == "holds", mode, more),
        Claim("\"how optimizing their locations is additionally beneficial\" (Fig. 5.4 caption on Fig. 5.2)",
              "median |ratio - 1| before -> after, Wilcoxon p: " + ", ".join(
                  f"m={m}: {b_:.3f} -> {a_:.3f} (p={p:.2g}, {w})" for m, b_, a_, p, w in per_m)
              + "; above 1 the sparse likelihood exceeds the exact one (both positive on this chain)",
              helps == "holds", mode, helps)]
    rows = [[m, b, a] for m, b, a in res]
    return finish("fig5_2", args.out, fig, ["m", "ratio_before", "ratio_after"], rows, claims, [report])
