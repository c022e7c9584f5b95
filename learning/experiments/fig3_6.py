"""Fig. 3.6: steps and returns per episode on the modified CliffWalk for epsilon-greedy, SSD and CVaR behaviour
policies (ch3_control.py), mean and 95% interval over trials."""

from __future__ import annotations

import numpy as np

from .ch3_control import BEHAVIOURS, ci95, run
from .common import Claim, finish, parse


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig3_6", argv, __doc__)
    res, mode, report = run(args, args.quick)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    rows, tail = [], {}
    for b in BEHAVIOURS:
        for k, key in enumerate(("steps", "returns")):
            m, h = ci95([r[key] for r in res if r["policy"] == b])
            axes[k].plot(m, label=b)
            axes[k].fill_between(range(len(m)), m - h, m + h, alpha=0.2)
            rows += [[b, key, e, mv, hv] for e, (mv, hv) in enumerate(zip(m, h, strict=True))]
        last = np.array([np.mean(r["returns"][-10:]) for r in res if r["policy"] == b])
        tail[b] = (last.mean(), 1.96 * last.std(ddof=1) / np.sqrt(len(last)) if len(last) > 1 else 0.0)
    axes[0].set_ylabel("steps per episode")
    axes[1].set_ylabel("return per episode")
    for ax in axes:
        ax.set_xlabel("episode")
        ax.legend(fontsize=7)
    s, e = tail["ssd"], tail["egreedy"]
    claims = [Claim("SSD preserves the expected performance of the risk-neutral (epsilon-greedy) policy",
                    f"return over the last 10 episodes: SSD {s[0]:.1f} +- {s[1]:.1f}, epsilon-greedy {e[0]:.1f} "
                    f"+- {e[1]:.1f}", abs(s[0] - e[0]) <= s[1] + e[1], mode)]
    return finish("fig3_6", args.out, fig, ["policy", "quantity", "episode", "mean", "ci95"], rows, claims, [report])


if __name__ == "__main__":
    main()
