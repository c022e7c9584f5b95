"""Fig. 3.6: steps, returns and the route taken per episode on the modified CliffWalk, QR and WGF at 16 atoms,
for every behaviour policy (epsilon-greedy, SSD, CVaR_0.05/0.25/0.45; ch3_control.py), mean and t-based 95%
interval over trials. The claim rows test 3.8.3's words about Fig. 3.6 (tests: claim_tests.py):
- "SSD ... takes the top path on average": per trial, the fraction of episodes 51-100 that reach the goal by the
  top path minus the fraction by the bottom path, under SSD, paired t-test per learner (Holm over the two);
- "the epsilon-greedy policy chooses the bottom path": the same difference, the other way, under epsilon-greedy;
- "Both methods induce similar data distributions over the top path at around the 75th episode": under SSD, the
  per-trial fraction of top routes in episodes 66-85, QR vs WGF, Welch test and TOST with margin 0.15;
- "the WGF method learns the quickest": the per-trial mean return over all episodes (the area under the learning
  curve), WGF minus QR, under SSD and under epsilon-greedy (Holm over the two);
- (3.1, the Fig. 3.6 caption) SSD preserves the risk-neutral policy's performance: the last 10 episodes' return,
  SSD vs epsilon-greedy per learner, paired on the seed (both policies' trial k share its starts, exploration draws
  and initial atoms), t-test and TOST with margin 2 (return units; an optimal episode returns -13).
"""

from __future__ import annotations

import numpy as np

from . import ch3_control as C
from . import claim_tests as T
from .common import Claim, finish, write_csv

LATE = (51, 100)  # the episodes read as "on average" once learning's transient is over
AROUND_75 = (66, 85)
SIMILAR_MARGIN = 0.15  # route fractions
RETURN_MARGIN = 2.0  # return units


def _late(episodes: int) -> tuple[int, int]:
    return (episodes // 2 + 1, episodes) if episodes < LATE[1] else LATE


def _around(episodes: int) -> tuple[int, int]:
    return (1, episodes) if episodes < AROUND_75[1] else AROUND_75


def claims_for(res, mode: str, episodes: int) -> list[Claim]:
    late, around = _late(episodes), _around(episodes)
    claims = []

    def gap(policy, lr, a, b):
        rs = C.select(res, lr, policy)
        return ([C.route_fraction(r, a, *late) for r in rs], [C.route_fraction(r, b, *late) for r in rs])

    for policy, a, b, words in (
            ("ssd", "top", "bottom", "3.8.3 (Fig. 3.6): \"the SSD policy induces the least-disperse data distribution, "
                                     "since it takes the top path on average\""),
            ("egreedy", "bottom", "top", "3.8.3 (Fig. 3.6): \"the epsilon-greedy policy chooses the bottom path, which "
                                         "is more likely under the sampling distribution from s_0\"")):
        comps, parts = [], []
        for lr in C.LEARNERS:
            x, y = gap(policy, lr, a, b)
            if len(x) < 2:
                continue
            c = T.difference(x, y, paired=True)
            comps.append(c)
            parts.append(f"{lr.upper()}: {a} {np.mean(x):.2f}, {b} {np.mean(y):.2f} of episodes {late[0]}-{late[1]}, "
                         f"difference {c.text()}")
        verdict = T.greater_verdict(comps) if comps else T.TIE
        claims.append(Claim(words, "; ".join(parts) + " (paired t, Holm)", verdict == T.HOLDS, mode, verdict))

    x = {lr: [C.route_fraction(r, "top", *around) for r in C.select(res, lr, "ssd")] for lr in C.LEARNERS}
    if all(len(v) >= 2 for v in x.values()):
        c = T.difference(x["qr"], x["wgf"])
        verdict = T.no_difference_verdict([c], SIMILAR_MARGIN)
        eg = {lr: np.mean([C.route_fraction(r, "top", *around) for r in C.select(res, lr, "egreedy")] or [np.nan])
              for lr in C.LEARNERS}
        ours = (f"SSD's top-route fraction in episodes {around[0]}-{around[1]}: QR {np.mean(x['qr']):.2f}, WGF "
                f"{np.mean(x['wgf']):.2f}, QR - WGF {c.text()} (Welch; TOST margin {SIMILAR_MARGIN}); epsilon-greedy: "
                f"QR {eg['qr']:.2f}, WGF {eg['wgf']:.2f}")
        claims.append(Claim("3.8.3 (Fig. 3.6): \"Both methods induce similar data distributions over the top path at "
                            "around the 75th episode\"", ours, verdict == T.HOLDS, mode, verdict))

    comps, parts = [], []
    for policy in ("ssd", "egreedy"):
        w = [np.mean(r["returns"]) for r in C.select(res, "wgf", policy)]
        q = [np.mean(r["returns"]) for r in C.select(res, "qr", policy)]
        if len(w) >= 2 and len(q) >= 2:
            c = T.difference(w, q)
            comps.append(c)
            parts.append(f"{policy}: WGF {np.mean(w):.1f}, QR {np.mean(q):.1f}, WGF - QR {c.text()}")
    if comps:
        verdict = T.greater_verdict(comps)
        claims.append(Claim("3.8.3 (Fig. 3.6): \"in this domain, the WGF method learns the quickest\"",
                            f"mean return over all {episodes} episodes (area under the curve): " + "; ".join(parts)
                            + " (Welch, Holm)", verdict == T.HOLDS, mode, verdict))

    comps, parts = [], []
    for lr in C.LEARNERS:  # paired on the seed: a trial's seed fixes its starts, exploration draws and atoms
        last = {b: {r["seed"]: np.mean(r["returns"][-10:]) for r in C.select(res, lr, b)} for b in ("ssd", "egreedy")}
        seeds = sorted(set(last["ssd"]) & set(last["egreedy"]))
        if len(seeds) >= 2:
            s, e = [last["ssd"][k] for k in seeds], [last["egreedy"][k] for k in seeds]
            c = T.difference(s, e, paired=True)
            comps.append(c)
            same = sum(a == b for a, b in zip(s, e, strict=True))
            parts.append(f"{lr.upper()}: SSD {np.mean(s):.1f}, epsilon-greedy {np.mean(e):.1f}, SSD - eps {c.text()}, "
                         f"identical in {same} of {len(seeds)} trials")
    if comps:
        verdict = T.no_difference_verdict(comps, RETURN_MARGIN)
        claims.append(Claim("3.1 / Fig. 3.6 caption: SSD preserves the expected performance of the risk-neutral "
                            "policy (\"realize the same final solution\")", "return over the last 10 episodes: "
                            + "; ".join(parts) + f" (paired t on the shared seeds, Holm; TOST margin {RETURN_MARGIN})",
                            verdict == T.HOLDS, mode, verdict))
    return claims


def main(argv: list[str] | None = None) -> list[Claim]:
    args, trials, wgf_trials = C.parse_control("fig3_6", argv, __doc__)
    res, grid_rows, chosen, mode, reports = C.run(args, args.quick, args.full, trials, wgf_trials)
    episodes = len(res[0]["steps"]) if res else 0
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(C.LEARNERS), 3, figsize=(14, 7), squeeze=False)
    rows = []
    for i, lr in enumerate(C.LEARNERS):
        for b in C.BEHAVIOURS:
            rs = C.select(res, lr, b)
            if not rs:
                continue
            series = {"steps": [r["steps"] for r in rs], "returns": [r["returns"] for r in rs],
                      "top_route": [np.asarray(r["route"]) == 0 for r in rs],
                      "bottom_route": [np.asarray(r["route"]) == 2 for r in rs]}
            for k, key in enumerate(("steps", "returns", "top_route")):
                m, h = C.ci95(series[key])
                axes[i, k].plot(np.arange(1, len(m) + 1), m, label=b)
                axes[i, k].fill_between(np.arange(1, len(m) + 1), m - h, m + h, alpha=0.15)
            for key, x in series.items():
                m, h = C.ci95(x)
                rows += [[lr, b, key, e + 1, mv, hv] for e, (mv, hv) in enumerate(zip(m, h, strict=True))]
        for k, label in enumerate(("steps per episode", "return per episode", "fraction of trials on the top path")):
            axes[i, k].set_title(f"{lr.upper()} (step {chosen[lr][0]:g})", fontsize=9)
            axes[i, k].set_xlabel("episode")
            axes[i, k].set_ylabel(label)
        axes[i, 0].set_yscale("log")
        axes[i, 0].legend(fontsize=7)
    claims = claims_for(res, mode, episodes)
    print("step-size grid (tuning sweep, epsilon-greedy):")
    print(C.grid_table(grid_rows, chosen))
    import os

    os.makedirs(args.out, exist_ok=True)
    write_csv(os.path.join(args.out, "fig3_6_grid.csv"), ["learner", "step", "resolved", "trials", "value_error",
                                                          "std_up", "std_right", "chosen"],
              [[g.learner, g.step, g.resolved, g.trials, g.value_error, g.std_up, g.std_right,
                int(chosen[g.learner][0] == g.step)] for g in grid_rows])
    return finish("fig3_6", args.out, fig, ["learner", "policy", "quantity", "episode", "mean", "ci95"], rows, claims,
                  reports)


if __name__ == "__main__":
    main()
