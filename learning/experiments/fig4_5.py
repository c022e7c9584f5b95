"""Fig. 4.5: greedy vs SSD target policies (and murk's tolerance-SSD, margin ch4_trials.MARGIN, the seed's future
work 7.2.2) for linear QTD on the lidar (Algorithm 4 as `murk drive` runs it: behaviour Pr[a1] = 0.7, 32 atoms,
the step size fig4_4 picked, halving every 10k steps, target returns ending at a goal): the counterfactual
evaluation ten times per run from the start (the seed's 123) against the optimum from value iteration; the
evaluation's steps; and which branch each target policy takes at the split (the seed's 117): the forward path
(deterministic) or the left path (the crosswalk). Branch rows count only trials whose split atoms converged
(ch4_drive.py); the tabular SSD learner's branch choice (fig4_7's trials, 4 atoms) is shown beside them."""

from __future__ import annotations

import numpy as np

from .ch4_drive import (
    MIN_STEPS,
    add_learners,
    chosen,
    converged_only,
    convergence_summary,
    equal_verdict,
    final_eval,
    learners_for,
    mode_line,
    run_configs,
    seeds_for,
    share_verdict,
    steps_for,
)
from .common import Claim, finish, parse

POLICIES = ("greedy", "ssd", "tolerance")
ATOMS = 32


def forward_share(rs: list[dict]) -> tuple[int, int]:
    """Evaluations of the second half of every trial (steps past half the run: 60k-100k, five of the ten) that took
    the forward path at the split, and those that got there."""
    branches = [e[4] for r in rs for e in r["evals"] if e[4] >= 0 and e[0] > r["cfg"]["steps"] // 2]
    return sum(b == 1 for b in branches), len(branches)


def curve(rs: list[dict]) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The evaluation return over the run: its steps, the mean over trials and the standard error."""
    ts = [e[0] for e in rs[0]["evals"]]
    ev = np.array([[e[1] for e in r["evals"]] for r in rs])
    se = ev.std(0, ddof=1) / np.sqrt(len(rs)) if len(rs) > 1 else np.zeros(len(ts))
    return ts, ev.mean(0), se


def draw(by: dict[str, list[dict]], opt: float, learner: str, atoms: int):
    """Each target policy's mean evaluation return (+- one standard error) over the run, beside the optimum."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4))
    ts = []
    for p, style in (("greedy", "o-"), ("ssd", "s--"), ("tolerance", "^:")):
        n = len(by.get(p, ()))
        if n:
            ts, mean, se = curve(by[p])
            ax.errorbar(ts, mean, yerr=se, fmt=style, capsize=2, label=f"{p} ({n} trial{'s' * (n != 1)})")
    if len(ts):  # the optimum across the evaluations' steps, in data coordinates
        ax.plot([ts[0], ts[-1]], [opt, opt], color="k", lw=0.8, label="optimal (value iteration)")
    ax.set_title(f"Fig. 4.5: greedy vs SSD target policies, {learner} QTD, {atoms} atoms", fontsize=10)
    ax.set_xlabel("step")
    ax.set_ylabel("evaluation return (discounted, to a goal)")
    ax.legend(fontsize=8)
    return fig


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig4_5", argv, __doc__, full="fifty seeds per policy as printed (the default: 3)",
                 extra=add_learners)
    seeds, steps, learners = seeds_for(args), steps_for(args), learners_for(args)
    # the seed's Fig. 4.5 is the linear learner; without it (--learners tabular, --quick) the three policies run on
    # the tabular learner (4 atoms), and the rows say so
    lr_p, atoms_p = ("linear", ATOMS) if "linear" in learners else ("tabular", 4)
    configs = [chosen(lr_p, p, atoms_p, args.seed + s, steps=steps) for p in POLICIES for s in range(seeds)]
    if "tabular" in learners and lr_p == "linear":
        configs += [chosen("tabular", "ssd", 4, args.seed + s, steps=steps) for s in range(seeds)]
    res, report = run_configs("fig4_5", configs, args.sweep)
    from ..worlds.road_network import RoadNetwork

    net = RoadNetwork(0, observing=False)
    opt = float(net.value_iteration()[net.start].max())
    by = {p: [r for r in res if r["cfg"]["learner"] == lr_p and r["cfg"]["policy"] == p] for p in POLICIES}
    fig = draw(by, opt, lr_p, atoms_p)
    rows = [[p, t, float(m), float(s)] for p in POLICIES if by[p] for t, m, s in zip(*curve(by[p]), strict=True)]
    by["tabular"] = [r for r in res if r["cfg"]["learner"] == "tabular" and r["cfg"]["policy"] == "ssd"]
    mode = mode_line(args, seeds, "" if lr_p == "linear" else "; the policies on the tabular learner, 4 atoms")
    claims = []
    final = {p: [final_eval(r)[0] for r in by[p]] for p in POLICIES}
    if final["ssd"] and final["greedy"]:
        v, t = equal_verdict(final["ssd"], final["greedy"])
        claims.append(Claim("4.3.2: 'As expected, the SSD policy and the greedy policy realize the same average "
                            "performance'", f"final evaluation return SSD {np.mean(final['ssd']):.2f}, greedy "
                                            f"{np.mean(final['greedy']):.2f}, optimal {opt:.2f}",
                            v == "holds", mode, test=t, verdict=v))
    steps_ok = {p: [final_eval(r)[1] == MIN_STEPS and final_eval(r)[2] for r in by[p]] for p in ("greedy", "ssd")}
    ok = all(all(v) and v for v in steps_ok.values())
    claims.append(Claim("4.3.2: 'Both policies are able to reach the goal in the minimum number of steps'",
                        "final evaluation at a goal in 8 steps: " + ", ".join(
                            f"{p} {sum(v)}/{len(v)}" for p, v in steps_ok.items()), ok, mode,
                        test="every final evaluation reaches a goal in the minimum 8 steps",
                        verdict="holds" if ok else "does not hold"))
    said = ("4.3.2: 'Despite the increased uncertainty along the path, the deterministic path is infrequently "
            "chosen by the SSD policy'")
    conv_ssd, enough = converged_only(by["ssd"])
    k, n = forward_share(conv_ssd)
    if enough:
        v, t = share_verdict(k, n, below=True)
        claims.append(Claim(said, f"{lr_p} SSD took the forward path in {k}/{n} evaluations", v == "holds", mode,
                            test=t, verdict=v))
    else:
        k_all, n_all = forward_share(by["ssd"])
        claims.append(Claim(said, f"not counted ({lr_p} SSD took the forward path in {k_all}/{n_all} evaluations): "
                            + convergence_summary(by["ssd"])[2] if by["ssd"] else "no trials", False, mode,
                            test="the convergence test (ch4_drive)", verdict="not converged"))
    conv_tab, enough_tab = converged_only(by["tabular"])
    k, n = forward_share(conv_tab)
    if lr_p == "tabular":
        pass  # the row above is the tabular learner's
    elif enough_tab:
        v, t = share_verdict(k, n, below=True)
        claims.append(Claim(said + " (murk: the tabular SSD learner, 4 atoms, converged)",
                            f"tabular SSD took the forward path in {k}/{n} evaluations (the means tie: (3.5) at "
                            f"j = n decides by the sign of a tiny mean difference, ERRATA 3.2 / ch. 4)",
                            v == "holds", mode, test=t, verdict=v))
    else:
        claims.append(Claim(said + " (murk: the tabular SSD learner, 4 atoms)",
                            "not counted: " + convergence_summary(by["tabular"])[2] if by["tabular"] else "no trials",
                            False, mode, test="the convergence test (ch4_drive)", verdict="not converged"))
    conv_tol, enough_tol = converged_only(by["tolerance"])
    said_tol = "(murk's) tolerance-SSD takes the deterministic forward path more often than SSD"
    if enough and enough_tol:
        from .ch4_drive import less_verdict

        v, t = less_verdict([r["forward"] for r in conv_ssd], [r["forward"] for r in conv_tol])
        claims.append(Claim(said_tol, f"forward share at the split after learning: tolerance "
                                      f"{np.mean([r['forward'] for r in conv_tol]):.2f}, SSD "
                                      f"{np.mean([r['forward'] for r in conv_ssd]):.2f}", v == "holds", mode,
                            test=t, verdict=v))
    else:
        claims.append(Claim(said_tol, "not counted: " + (convergence_summary(by["tolerance"])[2]
                                                         if by["tolerance"] else "no trials"), False, mode,
                            test="the convergence test (ch4_drive)", verdict="not converged"))
    return finish("fig4_5", args.out, fig, ["policy", "step", "mean_evaluation_return", "standard_error"], rows,
                  claims, [report])


if __name__ == "__main__":
    main()
