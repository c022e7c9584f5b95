"""Fig. 3.7: cliff falls per episode on the modified CliffWalk for epsilon-greedy, SSD and CVaR behaviour
policies (ch3_control.py): does reading many risk levels (SSD) explore into the cliff less than one (CVaR)?"""

from __future__ import annotations

import numpy as np

from .ch3_control import BEHAVIOURS, ci95, run
from .common import Claim, finish, parse


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig3_7", argv, __doc__)
    res, mode, report = run(args, args.quick)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.8))
    rows, totals = [], {}
    for b in BEHAVIOURS:
        m, h = ci95([np.cumsum(r["falls"]) for r in res if r["policy"] == b])
        ax.plot(m, label=b)
        ax.fill_between(range(len(m)), m - h, m + h, alpha=0.2)
        rows += [[b, e, mv, hv] for e, (mv, hv) in enumerate(zip(m, h, strict=True))]
        totals[b] = (m[-1], h[-1])
    ax.set_xlabel("episode")
    ax.set_ylabel("cumulative cliff falls")
    ax.legend(fontsize=7)
    s = totals["ssd"]
    claims = [Claim(f"SSD falls off the cliff less than CVaR_{b[4:]}",
                    f"total falls SSD {s[0]:.1f} +- {s[1]:.1f} vs {totals[b][0]:.1f} +- {totals[b][1]:.1f}",
                    s[0] + s[1] < totals[b][0] - totals[b][1], mode) for b in BEHAVIOURS if b.startswith("cvar")]
    return finish("fig3_7", args.out, fig, ["policy", "episode", "cumulative_falls", "ci95"], rows, claims, [report])


if __name__ == "__main__":
    main()
