"""Fig. 8.3 (appendix 8.1.9): how often multiple-solution events occur during the control experiment of Figs. 3.6
and 3.7 (ch3_control.py, the same trials). At every behaviour decision, on the learned atoms of the state:
- a tie: two or more actions share the highest mean exactly. Only then can SSD choose other than greedy (with the
  greedy fallback, condition (3.5) at j = N is the mean: ERRATA 3.2);
- an SSD break: a tie that dominance (3.5) resolves to a strict subset of the tied actions (SSD acts on it);
- a near tie: the two highest means closer than the bottom path's dispersion from the split (3.2e-3), what a
  tolerance-SSD (7.2.2) with that margin would see.
The claim row tests 8.1.9's "multiple solutions will occur often enough in the considered domain to justify SSD
action selection": SSD breaks as a fraction of SSD's decisions, per trial; it holds if the 95% interval of the mean
lies above FREQUENT (1% of decisions), does not hold if it lies below, and is not separated otherwise."""

from __future__ import annotations

import numpy as np

from . import ch3_control as C
from . import claim_tests as T
from .common import Claim, finish

FREQUENT = 0.01  # "often enough": SSD acts on a tie at 1 in 100 decisions
EVENTS = ("ties", "ssd_breaks", "near_ties")
TITLES = {"ties": "exact ties (actions sharing the highest mean)",
          "ssd_breaks": "SSD breaks (dominance resolves a tie)",
          "near_ties": f"near ties (top two means within {C.NEAR_TIE:.1e})"}


def claims_for(res, mode: str) -> list[Claim]:
    claims = []
    for lr in C.LEARNERS:
        rs = C.select(res, lr, "ssd")
        if len(rs) < 2:
            continue
        frac = {k: np.array([sum(r[k]) / sum(r["steps"]) for r in rs]) for k in EVENTS}
        m, h = C.ci95(frac["ssd_breaks"][:, None])
        lo, hi = m[0] - h[0], m[0] + h[0]
        verdict = T.HOLDS if lo > FREQUENT else T.FAILS if hi < FREQUENT else T.TIE
        per_ep = {k: np.mean([np.mean(r[k]) for r in rs]) for k in EVENTS}
        claims.append(Claim(f"{lr.upper()}: 8.1.9 (Fig. 8.3): \"multiple solutions will occur often enough in the "
                            "considered domain to justify SSD action selection\"",
                            f"under SSD, per decision: exact ties {frac['ties'].mean():.2%}, SSD breaks "
                            f"{m[0]:.2%} [95%: {lo:.2%}, {hi:.2%}], near ties (< {C.NEAR_TIE:.1e}) "
                            f"{frac['near_ties'].mean():.2%}; per episode {per_ep['ties']:.2f} / "
                            f"{per_ep['ssd_breaks']:.2f} / {per_ep['near_ties']:.2f}; threshold {FREQUENT:.0%}",
                            verdict == T.HOLDS, mode, verdict))
    return claims


def draw(res: list[dict]):
    """Each event's mean count per episode over the trials, one panel per event, every learner and behaviour."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(EVENTS), figsize=(14, 4), squeeze=False)
    fig.suptitle("Fig. 8.3: multiple-solution events in the control experiment of Figs. 3.6 and 3.7 (mean over "
                 "trials)", fontsize=10)
    for ax, key in zip(axes[0], EVENTS, strict=True):
        for lr, style in zip(C.LEARNERS, ("-", "--"), strict=True):
            for b in C.BEHAVIOURS:
                rs = C.select(res, lr, b)
                if rs:
                    m, _ = C.ci95([r[key] for r in rs])
                    ax.plot(np.arange(1, len(m) + 1), m, style, label=f"{lr.upper()} {b}")
        ax.set_title(TITLES[key], fontsize=9)
        ax.set_xlabel("episode")
        ax.set_ylabel(f"{key.replace('_', ' ')} per episode")
        ax.set_yscale("symlog", linthresh=1.0)
    axes[0, 0].legend(fontsize=6, ncol=2)
    return fig


def main(argv: list[str] | None = None) -> list[Claim]:
    args, trials, wgf_trials = C.parse_control("fig8_3", argv, __doc__)
    res, _, chosen, mode, reports = C.run(args, args.quick, args.full, trials, wgf_trials)
    fig = draw(res)
    rows = []
    for key in EVENTS:
        for lr in C.LEARNERS:
            for b in C.BEHAVIOURS:
                rs = C.select(res, lr, b)
                if rs:
                    m, h = C.ci95([r[key] for r in rs])
                    rows += [[lr, b, key, e + 1, mv, hv] for e, (mv, hv) in enumerate(zip(m, h, strict=True))]
    return finish("fig8_3", args.out, fig, ["learner", "policy", "event", "episode", "mean", "ci95"], rows,
                  claims_for(res, mode), reports)


if __name__ == "__main__":
    main()
