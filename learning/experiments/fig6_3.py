"""Fig. 6.3: the heteroscedastic model's accuracy as the batch size N grows (T = 20), point robot and ship.

For each N, N trajectories of T steps from starts drawn uniformly around the start (+-20 m, headings +-0.5 rad)
under a fixed initial policy, observed through eq. 6.11 noise; the model (Algorithm 8) is fitted on (o, a) -> o'.
Accuracy: the mean-squared error of its one-step mean predictions of the next position along a fixed noise-free
reference trajectory from the true dynamics (horizontal x, vertical y). The 6-DOF AUV (worlds/auv6.py, one-second
steps) under its initial clipped policy (ch6_setups) is the third world. EM stops by --em (default the seed's rule,
6.4: 1e-4 Euclidean or 1,000 iterations: "The model is updated with Algorithm 8 until the convergence criteria
are met"). Each trial records the EM trace and the condition number of every output's K_f + K_g.

The seed varies N = 1..20 over 10 trials; the default here is N in NS = {1, 5, 10, 20} (the ends and the claimed
settling point: the fits cost ~N^3, docs/results/chapter6.md) and 10 trials; --ns 1,2,...,20 runs the rest. Claim
rows: Mann-Whitney U across trials (claim_tests), and a count of the fits whose EM reached its tolerance.
"""

from __future__ import annotations

import numpy as np

from ..hetero_gp import SEED_EM_MAX_ITER
from .ch6_fits import WORLDS, trial
from .ch6_pg import DEFAULT_TRIALS, OPTIONS_DOC, pre_parse
from .ch6_setups import EM_RULES
from .claim_tests import greater_independent
from .common import Claim, finish, mode_name, parse
from .sweep import Trial, run_trials

NS = [1, 5, 10, 20]  # of the seed's 1..20: the ends and the claimed settling point (compute: docs/results/chapter6.md)


def _mse(res, w, n):
    return [(r["mse_x"] + r["mse_y"]) / 2 for r in res if r["world"] == w and r["N"] == n]


def main(argv: list[str] | None = None) -> list[Claim]:
    extra, rest = pre_parse(argv)
    args = parse("fig6_3", rest, __doc__ + OPTIONS_DOC)
    if args.quick:
        ns, trials = extra.ns or [1, 2], extra.trials or 1
        em = "quick" if extra.em == "seed" else extra.em
    else:
        ns, trials, em = extra.ns or NS, extra.trials or DEFAULT_TRIALS, extra.em
    mode = f"{mode_name(args)}, {trials} trials per N, EM {em}"
    worlds = list(extra.worlds or WORLDS)
    jobs = [(w, n, args.seed + 100 * k + n, em) for w in worlds for n in ns for k in range(trials)]
    res, report = run_trials("fig6_3", trial, [Trial(j, seed=j[2]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(worlds), figsize=(4.7 * len(worlds), 3.6), squeeze=False)
    claims, rows = [], []
    for ax, w in zip(axes[0], worlds, strict=True):
        mx = [np.mean([r["mse_x"] for r in res if r["world"] == w and r["N"] == n] or [np.nan]) for n in ns]
        my = [np.mean([r["mse_y"] for r in res if r["world"] == w and r["N"] == n] or [np.nan]) for n in ns]
        ax.semilogy(ns, mx, "r-o", label="x (horizontal)")
        ax.semilogy(ns, my, "b-o", label="y (vertical)")
        ax.set_title(w)
        ax.set_xlabel("batch size N (trajectories of T = 20)")
        ax.set_ylabel("one-step MSE on the reference [m^2]")
        ax.legend(fontsize=8)
        for n, a, b in zip(ns, mx, my, strict=True):
            rs = [r for r in res if r["world"] == w and r["N"] == n]
            rows.append([w, n, a, b, np.median(_mse(res, w, n)) if rs else np.nan,
                         np.median([r["em_iterations"] for r in rs]) if rs else np.nan,
                         np.mean([r["em_converged"] for r in rs]) if rs else np.nan,
                         max((max(r["condition"]) for r in rs), default=np.nan), len(rs)])
        lo, hi = min(ns), max(ns)
        if lo == hi:  # one N: no claim about more data
            continue
        verdict, test = greater_independent(_mse(res, w, lo), _mse(res, w, hi), f"of the position MSE, N={lo} vs "
                                                                              f"N={hi}")
        claims.append(Claim(f"Fig. 6.3 {w}: \"more training data produces more accurate predictions\"",
                            f"median position MSE {np.median(_mse(res, w, lo) or [np.nan]):.3g} m^2 at N={lo} -> "
                            f"{np.median(_mse(res, w, hi) or [np.nan]):.3g} at N={hi}", verdict == "holds", mode,
                            test=test, verdict=verdict))
        if 10 in ns and hi > 10:
            verdict, test = greater_independent(_mse(res, w, 10), _mse(res, w, hi), f"of the position MSE, N=10 vs "
                                                                                   f"N={hi}")
            settled = "does not hold" if verdict != "not separated" else verdict  # any separation: not settled
            m10, mhi = np.median(_mse(res, w, 10) or [np.nan]), np.median(_mse(res, w, hi) or [np.nan])
            claims.append(Claim(f"Fig. 6.3 {w}: \"reasonable convergence after about ten trajectories\" (no "
                                f"gain from N=10 to N={hi})", f"median MSE {m10:.3g} (N=10) vs {mhi:.3g} (N={hi})",
                                False, mode, test=test, verdict=settled))
        if 10 in ns:
            big = [r for r in res if r["world"] == w and r["N"] >= 10]
            ok = sum(r["em_converged"] for r in big)
            rule = EM_RULES[em]
            capped = rule.norm != "euclid" or rule.tol > 1e-4 or rule.max_iter < SEED_EM_MAX_ITER
            verdict = "not converged" if capped and ok < len(big) else "holds" if big and ok == len(big) else \
                "does not hold"
            claims.append(Claim(f"6.4.1 {w}: \"the target tolerance of 10^-4 was reached within about 10 "
                                f"trajectories\"", f"EM reached its tolerance in {ok} of {len(big)} fits with N >= 10 "
                                f"(median {np.median([r['em_iterations'] for r in big] or [np.nan]):.0f}, max "
                                f"{max((r['em_iterations'] for r in big), default=0)} iterations)",
                                verdict == "holds", mode, test=f"count of fits (EM rule {em})", verdict=verdict))
    return finish("fig6_3", args.out, fig, ["world", "N", "mse_x", "mse_y", "median_position_mse", "em_iterations",
                                            "em_converged_fraction", "max_condition", "trials"], rows, claims,
                  [report])


if __name__ == "__main__":
    main()
