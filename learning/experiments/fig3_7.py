"""Fig. 3.7: cumulative cliff falls per episode on the modified CliffWalk, QR and WGF at 16 atoms, for every
behaviour policy (ch3_control.py; the same trials as Fig. 3.6). The claim rows test 3.8.3: "Using the SSD policy
results in a significantly lower number of these experiences [cliff falls]" than the CVaR policies, and "The CVaR
agent takes more exploratory steps": per trial, total falls (and total steps) over all episodes, CVaR_alpha minus
SSD for alpha in 0.05, 0.25, 0.45, Welch tests with Holm's adjustment over the three, one row per learner."""

from __future__ import annotations

import numpy as np

from . import ch3_control as C
from . import claim_tests as T
from .common import Claim, finish

CVARS = tuple(b for b in C.BEHAVIOURS if b.startswith("cvar"))


def claims_for(res, mode: str) -> list[Claim]:
    claims = []
    for lr in C.LEARNERS:
        ssd = C.select(res, lr, "ssd")
        if len(ssd) < 2:
            continue
        for key, words in (("falls", "3.8.3 (Fig. 3.7): \"Using the SSD policy results in a significantly lower number "
                                     "of these experiences [cliff falls]\" than CVaR"),
                           ("steps", "3.8.3 (Fig. 3.7): \"The CVaR agent takes more exploratory steps\" than SSD")):
            s = [sum(r[key]) for r in ssd]
            comps, parts = [], []
            for b in CVARS:
                x = [sum(r[key]) for r in C.select(res, lr, b)]
                if len(x) >= 2:
                    c = T.difference(x, s)
                    comps.append(c)
                    parts.append(f"{b} {np.mean(x):.1f} (- SSD: {c.text()})")
            if not comps:
                continue
            verdict = T.greater_verdict(comps)
            eg = np.mean([sum(r[key]) for r in C.select(res, lr, "egreedy")] or [np.nan])
            claims.append(Claim(f"{lr.upper()}: {words}", f"total {key} per trial: SSD {np.mean(s):.1f}, "
                                + ", ".join(parts) + f"; epsilon-greedy {eg:.1f} (Welch, Holm)",
                                verdict == T.HOLDS, mode, verdict))
    return claims


def main(argv: list[str] | None = None) -> list[Claim]:
    args, trials, wgf_trials = C.parse_control("fig3_7", argv, __doc__)
    res, _, chosen, mode, reports = C.run(args, args.quick, args.full, trials, wgf_trials)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(C.LEARNERS), figsize=(11, 3.8), squeeze=False)
    rows = []
    for ax, lr in zip(axes[0], C.LEARNERS, strict=True):
        for b in C.BEHAVIOURS:
            rs = C.select(res, lr, b)
            if not rs:
                continue
            m, h = C.ci95([np.cumsum(r["falls"]) for r in rs])
            ax.plot(np.arange(1, len(m) + 1), m, label=b)
            ax.fill_between(np.arange(1, len(m) + 1), m - h, m + h, alpha=0.2)
            rows += [[lr, b, e + 1, mv, hv] for e, (mv, hv) in enumerate(zip(m, h, strict=True))]
        ax.set_title(f"{lr.upper()} (step {chosen[lr][0]:g})", fontsize=9)
        ax.set_xlabel("episode")
        ax.set_ylabel("cumulative cliff falls")
        ax.legend(fontsize=7)
    return finish("fig3_7", args.out, fig, ["learner", "policy", "episode", "cumulative_falls", "ci95"], rows,
                  claims_for(res, mode), reports)


if __name__ == "__main__":
    main()
