"""The statistical tests behind the claim rows of chapters 3 and 8, and the verdict words they give.

- `difference(a, b)`: Welch's two-sided t-test on two independent samples (scipy), or the paired t-test when
  `paired`; the mean difference a - b with its 95% interval.
- `equivalence(a, b, margin)`: two one-sided t-tests (TOST) at 5%: equivalent when the 90% interval of the mean
  difference lies inside (-margin, margin).
- `holm(pvalues)`: Holm's step-down adjustment for a family of tests (each row that tests several atom counts
  or several policies adjusts across them).
Verdict words (the team's rule): holds / does not hold / not separated (a tie: neither a difference nor an
equivalence shown) / not converged.

Rank tests (chapter 6), because learning curves diverge in some trials (one far-off return would dominate a
t-test's mean and variance); each returns (verdict, the line stating the test, its statistic and the counts):
- `greater_independent`: Mann-Whitney U between independent trials (two models, two batch sizes);
- `greater_paired`: Wilcoxon signed-rank on per-trial pairs (the same trial's first and last update).
A claim "A is larger than B" holds when the two-sided test rejects equality at ALPHA and A's median is the larger;
does not hold when it rejects and B's is larger; otherwise the data do not separate them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HOLDS, FAILS, TIE, NOT_CONVERGED = "holds", "does not hold", "not separated", "not converged"
ALPHA = 0.05


@dataclass(frozen=True)
class Comparison:
    diff: float  # mean of a - b
    lo95: float
    hi95: float
    lo90: float
    hi90: float
    p: float  # two-sided p of "no difference"
    n: int

    def equivalent(self, margin: float) -> bool:
        """TOST at 5%: the 90% interval inside (-margin, margin)."""
        return -margin < self.lo90 and self.hi90 < margin

    def text(self, unit: str = "") -> str:
        return f"{self.diff:+.3g}{unit} [95%: {self.lo95:+.3g}, {self.hi95:+.3g}], p = {self.p:.2g}"


def difference(a, b, paired: bool = False) -> Comparison:
    """Mean difference a - b with its intervals and the two-sided p (Welch, or paired)."""
    from scipy import stats

    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        raise ValueError("each sample needs at least 2 values")
    if paired:
        if a.shape != b.shape:
            raise ValueError("paired samples must have the same length")
        d = a - b
        se, dof = d.std(ddof=1) / np.sqrt(len(d)), len(d) - 1
        diff = float(d.mean())
    else:
        va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
        se = np.sqrt(va + vb)
        dof = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1)) if se > 0 else 1.0
        diff = float(a.mean() - b.mean())
    if se == 0:  # identical samples (or constant ones): no spread to test against
        p = 1.0 if diff == 0 else 0.0
        return Comparison(diff, diff, diff, diff, diff, p, len(a))
    t95, t90 = stats.t.ppf(0.975, dof), stats.t.ppf(0.95, dof)
    p = float(2 * stats.t.sf(abs(diff) / se, dof))
    return Comparison(diff, diff - t95 * se, diff + t95 * se, diff - t90 * se, diff + t90 * se, p, len(a))


def holm(pvalues) -> list[float]:
    """Holm-adjusted p-values, in the input order."""
    p = np.asarray(pvalues, float)
    order = np.argsort(p)
    adj = np.empty_like(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, (len(p) - rank) * p[i])
        adj[i] = min(1.0, running)
    return adj.tolist()


def no_difference_verdict(comparisons: list[Comparison], margin: float) -> str:
    """A claim of "no statistical difference" over a family: does not hold if any difference is significant after
    Holm's adjustment; holds if every comparison is equivalent within `margin` (TOST); otherwise not separated."""
    adj = holm([c.p for c in comparisons])
    if any(p < ALPHA for p in adj):
        return FAILS
    return HOLDS if all(c.equivalent(margin) for c in comparisons) else TIE


def greater_verdict(comparisons: list[Comparison]) -> str:
    """A claim that a exceeds b in every comparison of a family (Holm-adjusted, one-sided from the two-sided p):
    holds if every difference is positive and significant; does not hold if any is significantly negative;
    otherwise not separated."""
    adj = holm([c.p for c in comparisons])
    if all(c.diff > 0 and p < ALPHA for c, p in zip(comparisons, adj, strict=True)):
        return HOLDS
    if any(c.diff < 0 and p < ALPHA for c, p in zip(comparisons, adj, strict=True)):
        return FAILS
    return TIE


MIN_TRIALS = 4  # Mann-Whitney's smallest two-sided p is 2 / C(2n, n): 0.1 at 3 vs 3, 0.029 at 4 vs 4
MIN_PAIRS = 6  # Wilcoxon's smallest two-sided p with n pairs is 2 / 2^n: 0.0625 at 5 pairs, 0.031 at 6


def _verdict(p: float, a_larger: bool) -> str:
    if not np.isfinite(p) or p >= ALPHA:
        return TIE
    return HOLDS if a_larger else FAILS


def greater_independent(a, b, what: str = "") -> tuple[str, str]:
    """Is a (independent trials) larger than b? -> (verdict, test line)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if min(len(a), len(b)) < MIN_TRIALS:
        return TIE, f"too few trials ({len(a)} vs {len(b)}) for Mann-Whitney U"
    from scipy import stats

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
        return TIE, f"too few paired trials ({len(a)}) for Wilcoxon signed-rank"
    d = a - b
    if np.all(d == 0):
        return TIE, f"Wilcoxon signed-rank {what}: all {len(a)} differences are zero"
    from scipy import stats

    res = stats.wilcoxon(a, b, alternative="two-sided")
    larger = bool(np.median(d) > 0)
    return _verdict(res.pvalue, larger), (f"Wilcoxon signed-rank {what}, two-sided, p = {res.pvalue:.2g} "
                                          f"(n = {len(a)} pairs; median difference {np.median(d):.4g})"
                                          ).replace("  ", " ")
