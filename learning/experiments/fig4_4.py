"""Fig. 4.4: the step-size x atom-count ablation (4.3.1: "A different step size is used for each algorithm and
policy. The step size is reduced by half every 10000 steps. Ablations of this along with the number of atoms ...
are shown in Figure 4.4"), whose result picks the step sizes fig4_5, fig4_7 and fig4_8 use (ch4_drive.SETTINGS).

Each cell: continual QTD with the SSD target (the policy of 4.3.3), 100,000 steps, the step size halving every
10,000, every atom starting at 0 (the upper bound of the goal-terminated returns: every reward is <= 0), scored at
the split against the goal-terminated return distribution (ch4_drive: both branches' means within 5%, the
crosswalk branch's atom std within 25% of the truth's, the forward branch's below a tenth of it) and by the final
evaluation (steps from the start to a goal, minimum 8). The printed start of murk before issue 18, every atom at
-1/(1 - gamma) = -100 with step 0.5, is run beside it: halving caps how far an atom can travel (a quantile step
moves atom i by at most alpha max(tau_i, 1 - tau_i), and only ~750 of the 100,000 steps visit the split), so
it cannot get there.
"""

from __future__ import annotations

import numpy as np

from .ch4_drive import SETTINGS, final_eval, mode_line, run_configs, split_reading, steps_for
from .ch4_trials import config
from .common import Claim, finish, parse

ALPHAS = {"tabular": (0.25, 0.5, 1.0, 2.0, 4.0), "linear": (0.25, 1.0, 4.0)}
ATOMS = (4, 32)
PRINTED_START = (0.5, -100.0)  # murk's start before issue 18: step 0.5, every atom at -1/(1 - gamma)
FULL = "fifty seeds per cell, as printed (the default: 3 tabular, 1 linear)"


def seeds(args, learner: str) -> int:
    from .common import mode_name

    return {"quick": 1, "default": 3 if learner == "tabular" else 1, "full": 50}[mode_name(args)]


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig4_4", argv, __doc__, full=FULL)
    steps = steps_for(args)
    learners = ("tabular",) if args.quick else ("tabular", "linear")
    cells = [(lr, n, a, 0.0) for lr in learners for n in ATOMS for a in ALPHAS[lr]]
    cells += [("tabular", n, *PRINTED_START) for n in ATOMS]
    configs = [config(lr, "ssd", n, a, init, 10_000, args.seed + s, steps=steps)
               for lr, n, a, init in cells for s in range(seeds(args, lr))]
    res, report = run_configs("fig4_4", configs, args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    rows, best, claims = [], {}, []
    for lr, n, a, init in cells:
        rs = [r for r in res if (r["cfg"]["learner"], r["cfg"]["atoms"], r["cfg"]["alpha"], r["cfg"]["init"])
              == (lr, n, a, init)]
        if not rs:
            continue
        rd = [split_reading(r) for r in rs]
        conv = float(np.mean([x["converged"] for x in rd]))
        err = float(np.mean([np.abs(x["mean"] + 2.9701).max() for x in rd]))
        steps_to_goal = float(np.mean([final_eval(r)[1] for r in rs]))
        rows.append([lr, n, a, init, len(rs), conv, err, float(np.mean([x["std"][0] for x in rd])),
                     float(np.mean([x["std"][1] for x in rd])), rd[0]["ref"], steps_to_goal])
        if init == 0.0:
            score = (conv, -err)
            if (lr, n) not in best or score > best[(lr, n)][0]:
                best[(lr, n)] = (score, a)
    for ax, lr in zip(axes, ("tabular", "linear"), strict=True):
        for n, style in ((4, "o-"), (32, "s--")):
            pts = [(row[2], row[6]) for row in rows if row[0] == lr and row[1] == n and row[3] == 0.0]
            if pts:
                ax.plot(*zip(*pts, strict=True), style, label=f"{n} atoms")
        ax.set_xscale("log")
        ax.set_xlabel("initial step size (halving every 10k)")
        ax.set_ylabel("max |mean - truth| of the split's atoms")
        ax.set_title(lr)
        ax.legend()
    mode = mode_line(args, seeds(args, "tabular"), f" (linear {seeds(args, 'linear')})")
    for (lr, n), (score, a) in sorted(best.items()):
        used = SETTINGS[(lr, n)][0]
        claims.append(Claim(f"4.3.1: a step size per algorithm, from the ablation ({lr}, {n} atoms)",
                            f"best initial step {a} (converged share {score[0]:.2f}, max mean error "
                            f"{-score[1]:.3f}); the figures use {used}", a == used, mode,
                            test="the cell with the most trials converged at the split, then the smallest error",
                            verdict="holds" if a == used else "does not hold"))
    printed = [row for row in rows if row[3] == PRINTED_START[1]]
    if printed:
        claims.append(Claim("(murk before issue 18) atoms from -1/(1 - gamma), step 0.5, halving every 10k, "
                            "reach the split's return in 100k steps",
                            "; ".join(f"{row[1]} atoms: max mean error {row[6]:.1f}, converged {row[5]:.2f}"
                                      for row in printed),
                            all(row[5] > 0.5 for row in printed), mode, test="the convergence test (ch4_drive)",
                            verdict="holds" if all(row[5] > 0.5 for row in printed) else "not converged"))
    return finish("fig4_4", args.out, fig, ["learner", "atoms", "alpha", "init", "trials", "converged_share",
                                            "max_mean_error", "std_left", "std_forward", "std_truth_left",
                                            "final_eval_steps"], rows, claims, [report])


if __name__ == "__main__":
    main()
