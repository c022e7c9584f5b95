"""What fig6_4, fig6_5 and fig6_6 share: their protocol options, their sweep (`SWEEP`: fig6_4 and fig6_5 draw the
same Algorithm 9 trials, so the second computes nothing new) and the claim rows' statistical tests.

Options (in any mode): --trials K, --em seed|fast (EM_RULES: "seed", 1e-4 Euclidean or 1,000 iterations, is the
default; "fast" is shown beside it), --variants printed,fixes (VARIANTS), --ns 5,10,20 (fig6_4), --episodes E
(the episode budget: updates = E / N), --worlds point,ship (fig6_3: point,ship,auv).
"""

from __future__ import annotations

import argparse

import numpy as np

from .ch6_setups import EM_RULES, VARIANTS
from .claim_tests import greater_independent, greater_paired
from .common import Claim

SWEEP = "ch6_pg"
DEFAULT_TRIALS = 10  # the seed's "averaged over 10 independent trials" (Fig. 6.4, 6.6)
OPTIONS_DOC = ("\nAlso (any mode): --trials K, --em seed|fast (EM stopping rule; default seed: 1e-4 Euclidean or "
               "1000 iterations), --variants printed,fixes, --ns 5,10,20, --episodes E, --worlds W1,W2.")


def pre_parse(argv: list[str] | None) -> tuple[argparse.Namespace, list[str]]:
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--trials", type=int, default=None)
    pre.add_argument("--em", choices=sorted(EM_RULES), default="seed")
    pre.add_argument("--variants", default=None)
    pre.add_argument("--ns", default=None)
    pre.add_argument("--episodes", type=int, default=None)
    pre.add_argument("--worlds", default=None)
    extra, rest = pre.parse_known_args(argv)
    extra.worlds = None if extra.worlds is None else extra.worlds.split(",")
    extra.variants_given = extra.variants is not None
    extra.variants = (extra.variants or ",".join(VARIANTS)).split(",")
    bad = [v for v in extra.variants if v not in VARIANTS]
    if bad:
        raise SystemExit(f"unknown variant {bad[0]!r} (available: {', '.join(VARIANTS)})")
    extra.ns = None if extra.ns is None else [int(v) for v in extra.ns.split(",")]
    if extra.trials is not None and extra.trials < 1:
        raise SystemExit("--trials must be at least 1")
    return extra, rest


def model_name(het: bool) -> str:
    return "hetero" if het else "homo"


def select(res: list[dict], **match) -> list[dict]:
    return [r for r in res if all(r[k] == v for k, v in match.items())]


def em_note(rows: list[dict]) -> str:
    """How EM stopped in these trials' fits (heteroscedastic fits only)."""
    its = [i for r in rows if r["het"] for i in r["em_iterations"]]
    conv = [c for r in rows if r["het"] for c in r["em_converged"]]
    if not its:
        return "no EM"
    return f"EM {np.median(its):.0f} it. median, max {max(its)}, {np.mean(conv):.0%} converged"


def better_model(res: list[dict], mode: str, claim: str, **match) -> Claim:
    """Hetero's final true return vs homo's, independent trials."""
    h = [r["returns"][-1] for r in select(res, het=True, **match)]
    b = [r["returns"][-1] for r in select(res, het=False, **match)]
    verdict, test = greater_independent(h, b, "of the final true return, hetero vs homo")
    ours = (f"final return median {np.median(h):.4g} vs {np.median(b):.4g}" if h and b else "no trials")
    return Claim(claim, ours, verdict == "holds", mode, test=test, verdict=verdict)


def improves(res: list[dict], mode: str, claim: str, **match) -> Claim:
    """Each trial's final true return vs its initial one, paired."""
    rows = select(res, **match)
    first, last = [r["returns"][0] for r in rows], [r["returns"][-1] for r in rows]
    verdict, test = greater_paired(last, first, "final vs initial true return")
    ours = (f"median {np.median(first):.4g} -> {np.median(last):.4g}; {em_note(rows)}" if rows else "no trials")
    return Claim(claim, ours, verdict == "holds", mode, test=test, verdict=verdict)


def faster_with_n(res: list[dict], mode: str, claim: str, n_small: int, n_large: int, at: int, **match) -> Claim:
    """The true return after `at` updates with N = n_large vs n_small (per update: the rate of convergence)."""
    big = [r["returns"][at] for r in select(res, N=n_large, **match) if len(r["returns"]) > at]
    small = [r["returns"][at] for r in select(res, N=n_small, **match) if len(r["returns"]) > at]
    verdict, test = greater_independent(big, small, f"of the true return after {at} updates, N={n_large} vs "
                                                    f"N={n_small}")
    ours = (f"after {at} updates: median {np.median(big):.4g} (N={n_large}) vs {np.median(small):.4g} "
            f"(N={n_small})" if big and small else "no trials")
    return Claim(claim, ours, verdict == "holds", mode, test=test, verdict=verdict)
