"""Fig. 4.4: the step-size x atom-count ablation (4.3.1: "A different step size is used for each algorithm and
policy. The step size is reduced by half every 10000 steps. Ablations of this along with the number of atoms ...
are shown in Figure 4.4"), whose result picks the step sizes fig4_5, fig4_7 and fig4_8 use (ch4_drive.SETTINGS).

Each cell: continual QTD with the SSD target (the policy of 4.3.3), 100,000 steps, the step size halving every
10,000 (and, for 32 atoms, every 20,000 or 40,000: halving-interval cells), every atom starting at 0 (the upper
bound of the goal-terminated returns: every reward is <= 0), scored at the split against the goal-terminated return
distribution (ch4_drive: both branches' means within 5%, the crosswalk branch's atom std within 25% of the truth's,
the forward branch's below a tenth of it) and by the final evaluation (steps from the start to a goal, minimum 8).
The pick: most trials converged, then most final evaluations in the minimum steps, then the nearest to passing
(ch4_drive.split_reading's distance: the largest check error over its tolerance).
Why the step size matters twice: a quantile step moves atom i by at most alpha max(tau_i, 1 - tau_i), and only
~750 of the 100,000 steps visit the split (~220 take the forward path), so halving caps how far an atom travels;
and the atoms of the vertices the behaviour policy rarely visits stay near their optimistic start unless alpha is
large, which sends the evaluation from the start the wrong way (a loop that never reaches a goal). The printed
start of murk before issue 18, every atom at -1/(1 - gamma) = -100 with step 0.5, is run beside it.
"""

from __future__ import annotations

import numpy as np

from .ch4_drive import (
    MIN_STEPS,
    SETTINGS,
    add_learners,
    final_eval,
    learners_for,
    mode_line,
    run_configs,
    split_reading,
    steps_for,
    truth_mean,
)
from .ch4_trials import config
from .common import Claim, finish, parse

ALPHAS = {"tabular": (0.5, 1.0, 2.0, 4.0), "linear": (0.25, 1.0, 4.0, 8.0, 16.0, 32.0)}
HALVE = 10_000  # 4.3.1: "The step size is reduced by half every 10000 steps"
# longer halving intervals, for 32 atoms (the extreme atoms' steps alpha tau_i are small: 1/64 of alpha):
# (atoms, alpha, halving interval)
SLOW_HALVING = {"tabular": ((32, 1.0, 2 * HALVE), (32, 2.0, 2 * HALVE), (32, 4.0, 2 * HALVE), (32, 8.0, 2 * HALVE),
                            (32, 2.0, 4 * HALVE), (32, 4.0, 4 * HALVE))}
QUICK_CELLS = [("tabular", 4, 1.0, 0.0, HALVE), ("tabular", 4, 4.0, 0.0, HALVE)]
ATOMS = (4, 32)
PRINTED_START = (0.5, -100.0)  # murk's start before issue 18: step 0.5, every atom at -1/(1 - gamma)
FULL = "fifty seeds per cell, as printed (the default: 1 per cell)"


def seeds(args, learner: str) -> int:
    from .common import mode_name

    return {"quick": 1, "default": 1, "full": 50}[mode_name(args)]


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig4_4", argv, __doc__, full=FULL, extra=add_learners)
    steps, learners = steps_for(args), learners_for(args)
    cells = [(lr, n, a, 0.0, HALVE) for lr in learners for n in ATOMS for a in ALPHAS[lr]]
    if "tabular" in learners:
        cells += [("tabular", 32, 8.0, 0.0, HALVE)]
        cells += [("tabular", n, a, 0.0, h) for n, a, h in SLOW_HALVING["tabular"]]
        cells += [("tabular", n, *PRINTED_START, HALVE) for n in ATOMS]
    if args.quick:
        cells = QUICK_CELLS
    configs = [config(lr, "ssd", n, a, init, halve, args.seed + s, steps=steps)
               for lr, n, a, init, halve in cells for s in range(seeds(args, lr))]
    res, report = run_configs("fig4_4", configs, args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    rows, best, claims = [], {}, []
    for lr, n, a, init, halve in cells:
        rs = [r for r in res if (r["cfg"]["learner"], r["cfg"]["atoms"], r["cfg"]["alpha"], r["cfg"]["init"],
                                 r["cfg"]["halve"]) == (lr, n, a, init, halve)]
        if not rs:
            continue
        rd = [split_reading(r) for r in rs]
        conv = float(np.mean([x["converged"] for x in rd]))
        err = float(np.mean([np.abs(x["mean"] - truth_mean()).max() for x in rd]))
        steps_to_goal = float(np.mean([final_eval(r)[1] for r in rs]))
        shortest = float(np.mean([final_eval(r)[1] == MIN_STEPS and final_eval(r)[2] for r in rs]))
        distance = float(np.mean([x["distance"] for x in rd]))
        rows.append([lr, n, a, init, halve, len(rs), conv, err, float(np.mean([x["std"][0] for x in rd])),
                     float(np.mean([x["std"][1] for x in rd])), rd[0]["ref"], steps_to_goal, shortest,
                     distance])
        if init == 0.0:
            score = (conv, shortest, -distance)
            if (lr, n) not in best or score > best[(lr, n)][0]:
                best[(lr, n)] = (score, (a, halve))
    for ax, lr in zip(axes, ("tabular", "linear"), strict=True):
        for n, style in ((4, "o-"), (32, "s--")):
            pts = [(row[2], row[7]) for row in rows if row[0] == lr and row[1] == n and row[3] == 0.0
                   and row[4] == HALVE]
            if pts:
                ax.plot(*zip(*pts, strict=True), style, label=f"{n} atoms")
        ax.set_xscale("log")
        ax.set_xlabel("initial step size (halving every 10k)")
        ax.set_ylabel("max |mean - truth| of the split's atoms")
        ax.set_title(lr)
        if ax.lines:
            ax.legend()
    mode = mode_line(args, seeds(args, "tabular"), " per cell" + ("" if "linear" in learners else
                                                                   "; tabular cells only (--learners tabular)"))
    for (lr, n), (score, pick) in sorted(best.items()):
        alpha, _, halve = SETTINGS[(lr, n)]
        a = pick == (alpha, halve)
        claims.append(Claim(f"4.3.1: 'A different step size is used for each algorithm and policy', from the "
                            f"ablation ({lr}, {n} atoms)",
                            f"best cell: initial step {pick[0]}, halving every {pick[1]:,} (converged share "
                            f"{score[0]:.2f}, final evaluation in the minimum 8 steps {score[1]:.2f}, distance from "
                            f"passing {-score[2]:.2f}); the figures use step {alpha}, halving every {halve:,}", a, mode,
                            test="the cell with the most trials converged at the split, then the most final "
                                 "evaluations in the minimum steps, then the nearest to passing (the largest "
                                 "check error over its tolerance)",
                            verdict="holds" if a else "does not hold"))
    printed = [row for row in rows if row[3] == PRINTED_START[1]]
    if printed:
        claims.append(Claim("(murk before issue 18) atoms from -1/(1 - gamma), step 0.5, halving every 10k, "
                            "reach the split's return in 100k steps",
                            "; ".join(f"{row[1]} atoms: max mean error {row[7]:.1f}, converged {row[6]:.2f}"
                                      for row in printed),
                            all(row[6] > 0.5 for row in printed), mode, test="the convergence test (ch4_drive)",
                            verdict="holds" if all(row[6] > 0.5 for row in printed) else "not converged"))
    return finish("fig4_4", args.out, fig, ["learner", "atoms", "alpha", "init", "halve", "trials", "converged_share",
                                            "max_mean_error", "std_left", "std_forward", "std_truth_left",
                                            "final_eval_steps", "final_eval_minimum_share",
                                            "distance_from_passing"], rows, claims,
                  [report])


if __name__ == "__main__":
    main()
