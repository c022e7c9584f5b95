"""The statistical tests behind claim rows: each gives a verdict (holds / does not hold / not separated) and the
line that states the test, its statistic and the trial counts.

A claim "A is larger than B" holds when a two-sided test rejects equality at ALPHA and A's median is the larger;
does not hold when the test rejects and B's is larger; otherwise the data do not separate them (a tie is never
"holds" or "does not hold"). Rank tests, because learning curves diverge in some trials (one far-off return
would dominate a t-test's mean and variance):
- `greater_independent`: Mann-Whitney U between independent trials (two models, two batch sizes);
- `greater_paired`: Wilcoxon signed-rank on per-trial pairs (the same trial's first and last update).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

ALPHA = 0.05
MIN_TRIALS = 4  # Mann-Whitney's smallest two-sided p is 2 / C(2n, n): 0.1 at 3 vs 3, 0.029 at 4 vs 4
MIN_PAIRS = 6  # Wilcoxon's smallest two-sided p with n pairs is 2 / 2^n: 0.0625 at 5 pairs, 0.031 at 6


def _verdict(p: float, a_larger: bool) -> str:
    if not np.isfinite(p) or p >= ALPHA:
        return "not separated"
    return "holds" if a_larger else "does not hold"


def greater_independent(a, b, what: str = "") -> tuple[str, str]:
    """Is a (independent trials) larger than b? -> (verdict, test line)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if min(len(a), len(b)) < MIN_TRIALS:
        return "not separated", f"too few trials ({len(a)} vs {len(b)}) for Mann-Whitney U"
    res = stats.mannwhitneyu(a, b, alternative="two-sided")
    larger = bool(np.median(a) > np.median(b))
    return _verdict(res.pvalue, larger), (f"Mann-Whitney U {what}, two-sided, p = {res.pvalue:.2g} "
                                          f"(n = {len(a)} vs {len(b)}; medians {np.median(a):.4g} vs "
                                          f"{np.median(b):.4g})").replace("  ", " ")


def greater_paired(a, b, what: str = "") -> tuple[str, str]:
    """Is a larger than b, pair by pair (a[k], b[k] from one trial)? -> (verdict, test line)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if len(a) < MIN_PAIRS:
        return "not separated", f"too few paired trials ({len(a)}) for Wilcoxon signed-rank"
    d = a - b
    if np.all(d == 0):
        return "not separated", f"Wilcoxon signed-rank {what}: all {len(a)} differences are zero"
    res = stats.wilcoxon(a, b, alternative="two-sided")
    larger = bool(np.median(d) > 0)
    return _verdict(res.pvalue, larger), (f"Wilcoxon signed-rank {what}, two-sided, p = {res.pvalue:.2g} "
                                          f"(n = {len(a)} pairs; median difference {np.median(d):.4g})"
                                          ).replace("  ", " ")
