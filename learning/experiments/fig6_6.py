"""Fig. 6.6: the 6-DOF AUV (worlds/auv6.py) learning to navigate, heteroscedastic vs homoscedastic model,
return on a log scale, in two variants (ch6_setups.VARIANTS: as printed, and with murk's vehicle fixes).

N = 10 trajectories of T = 180 one-second steps per update (ERRATA: the printed T = 100 x 0.2 s cannot reach the
goal), each model trained on 300 of the 1,800 transitions (a random subset: the GP's cubic cost), the EM rule of
--em, UPDATES policy updates (the seed gives no count for this figure). The seed reports good early returns that
degrade as model bias grows, for both models. Claim rows (Wilcoxon signed-rank within trials): the return after
EARLY updates above the initial one ("initially ... good performance"), the final below that early return
("eventually degrades"), and for each model the final at or below the initial ("poor asymptotic performance").
"""

from __future__ import annotations

import numpy as np

from .ch6_pg import DEFAULT_TRIALS, OPTIONS_DOC, em_note, model_name, pre_parse, select
from .ch6_setups import pg_trial
from .claim_tests import greater_paired
from .common import Claim, finish, mode_name, parse
from .sweep import Trial, run_trials

N, UPDATES, EARLY, SAMPLES, MAX_FIT = 10, 8, 2, 5, 300


def main(argv: list[str] | None = None) -> list[Claim]:
    extra, rest = pre_parse(argv)
    args = parse("fig6_6", rest, __doc__ + OPTIONS_DOC)
    if args.quick:
        n, trials, updates, samples, max_fit, early = 2, extra.trials or 1, 1, 1, 40, 1
        em = "quick" if extra.em == "seed" else extra.em
        if not extra.variants_given:  # the AUV's 180-step rollouts: one variant keeps the smoke test under 10 s
            extra.variants = ["printed"]
    else:
        n, trials, updates, samples, max_fit = N, extra.trials or DEFAULT_TRIALS, UPDATES, SAMPLES, MAX_FIT
        early = EARLY
        em = extra.em
    mode = f"{mode_name(args)}, {trials} trials, {updates} updates, N={n}, {max_fit} fit points, EM {em}"
    jobs = [("auv", het, n, updates, args.seed + k, em, samples, max_fit, v) for v in extra.variants
            for het in (True, False) for k in range(trials)]
    res, report = run_trials("fig6_6", pg_trial, [Trial(j, seed=j[4]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    rows, claims = [], []
    for v in extra.variants:
        vm = f"{mode}, variant {v}"
        for het in (True, False):
            runs = select(res, het=het, variant=v)
            if not runs:  # every trial of this model failed (reported above)
                continue
            c = np.array([r["returns"] for r in runs]).mean(0)
            ax.semilogy(range(len(c)), -c, ("-o" if het else "--s") if v == "printed" else ("-^" if het else ":v"),
                        label=f"{model_name(het)} ({v})")
            rows += [[v, model_name(het), u, m] for u, m in enumerate(c)]
        runs = select(res, het=True, variant=v)
        first = [r["returns"][0] for r in runs]
        at = [r["returns"][min(early, len(r["returns"]) - 1)] for r in runs]
        last = [r["returns"][-1] for r in runs]
        verdict, test = greater_paired(at, first, f"true return after {early} updates vs initial")
        claims.append(Claim("Fig. 6.6 AUV: \"Initially, our algorithm achieves good performance\" (hetero return "
                            f"after {early} updates > initial)", f"median {np.median(first):.4g} -> "
                            f"{np.median(at):.4g}; {em_note(runs)}" if runs else "no trials",
                            verdict == "holds", vm, test=test, verdict=verdict))
        verdict, test = greater_paired(at, last, f"true return after {early} updates vs final")
        claims.append(Claim("Fig. 6.6 AUV: \"this eventually degrades as more bias enters\" (hetero final < "
                            f"return after {early} updates)", f"median {np.median(at):.4g} -> {np.median(last):.4g}"
                            if runs else "no trials", verdict == "holds", vm, test=test, verdict=verdict))
        for het in (True, False):
            rs = select(res, het=het, variant=v)
            f0, f1 = [r["returns"][0] for r in rs], [r["returns"][-1] for r in rs]
            verdict, test = greater_paired(f0, f1, "initial vs final true return")
            claims.append(Claim(f"Fig. 6.6 AUV: \"both ... experience poor asymptotic performance\" "
                                f"({model_name(het)} final < initial)", f"median {np.median(f0):.4g} -> "
                                f"{np.median(f1):.4g}" if rs else "no trials", verdict == "holds", vm, test=test,
                                verdict=verdict))
    ax.set_xlabel("policy update")
    ax.set_ylabel("-(mean true return)  (log)")
    ax.set_title("6-DOF AUV")
    ax.legend(fontsize=7)
    return finish("fig6_6", args.out, fig, ["variant", "model", "update", "mean_true_return"], rows, claims,
                  [report])


if __name__ == "__main__":
    main()
