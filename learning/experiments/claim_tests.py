"""The statistical tests behind the claim rows of chapters 3 and 8, and the verdict words they give.

- `difference(a, b)`: Welch's two-sided t-test on two independent samples (scipy), or the paired t-test when
  `paired`; the mean difference a - b with its 95% interval.
- `equivalence(a, b, margin)`: two one-sided t-tests (TOST) at 5%: equivalent when the 90% interval of the mean
  difference lies inside (-margin, margin).
- `holm(pvalues)`: Holm's step-down adjustment for a family of tests (each row that tests several atom counts
  or several policies adjusts across them).
Verdict words (the team's rule): holds / does not hold / not separated (a tie: neither a difference nor an
equivalence shown) / not converged.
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
