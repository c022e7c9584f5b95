"""The tests behind chapter 5's learning-curve claim rows (fig5_6, fig5_6_optimism): Welch's t on per-trial means
of a window of episodes, at 95%, and the verdict words of the team's claim tables.

- a difference claim ("A is below B", "A learns faster than B"): holds if Welch's two-sided test separates them
  (p < 0.05) in the claimed direction, does not hold if it separates them the other way, else not separated;
- an equality claim ("A performs as well as B"): holds if A is separated above B, or if the two one-sided tests
  (TOST, 5% each: the 90% interval of the difference) put |mean A - mean B| below the margin; does not hold if A
  is separated below B; else not separated. The margin is EQUIVALENCE_FRACTION of the span of the mean curves in
  the world's panel (what the figure would show as the same height);
- not converged: a learner whose last window is still separated above the window before it has not reached the
  asymptote an equality claim compares.

This module is not imported by the trials (ch5_control.py), so an edit here does not invalidate cached trials.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

ALPHA = 0.05
EQUIVALENCE_FRACTION = 0.1
HOLDS, DOES_NOT_HOLD, NOT_SEPARATED, NOT_CONVERGED = "holds", "does not hold", "not separated", "not converged"


@dataclass(frozen=True)
class Welch:
    diff: float  # mean(a) - mean(b)
    lo: float  # its 95% interval
    hi: float
    lo90: float  # its 90% interval (TOST at 5% each side)
    hi90: float
    p: float  # two-sided; nan with fewer than two trials on a side
    n_a: int
    n_b: int

    @property
    def separated(self) -> bool:
        return bool(self.p < ALPHA)

    def text(self) -> str:
        p = "n/a" if math.isnan(self.p) else f"{self.p:.2g}"
        return f"diff {self.diff:+.1f} [95% {self.lo:+.1f}, {self.hi:+.1f}], Welch p={p}, n={self.n_a}/{self.n_b}"


def welch(a, b) -> Welch:
    """Welch's t-test of mean(a) - mean(b) (per-trial values)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    diff = float(a.mean() - b.mean()) if len(a) and len(b) else math.nan
    if len(a) < 2 or len(b) < 2 or (a.std() == 0 and b.std() == 0):
        return Welch(diff, math.nan, math.nan, math.nan, math.nan, math.nan, len(a), len(b))
    res = stats.ttest_ind(a, b, equal_var=False)
    ci, ci90 = res.confidence_interval(0.95), res.confidence_interval(0.90)
    return Welch(diff, float(ci.low), float(ci.high), float(ci90.low), float(ci90.high), float(res.pvalue), len(a),
                 len(b))


def higher(w: Welch) -> str:
    """The verdict on "a is above b"."""
    if not w.separated:
        return NOT_SEPARATED
    return HOLDS if w.diff > 0 else DOES_NOT_HOLD


def as_well_as(w: Welch, margin: float) -> str:
    """The verdict on "a performs as well as b" (margin: the equivalence margin, in return units)."""
    if w.separated:
        return HOLDS if w.diff > 0 else DOES_NOT_HOLD
    if not math.isnan(w.lo90) and -margin < w.lo90 and w.hi90 < margin:
        return HOLDS
    return NOT_SEPARATED


def window_means(returns: np.ndarray, first: int, last: int) -> np.ndarray:
    """Per-trial mean return over episodes first..last-1 (returns: trials x episodes)."""
    return np.asarray(returns, float)[:, first:last].mean(1)


def still_improving(returns: np.ndarray, width: int) -> Welch:
    """The last `width` episodes against the `width` before them."""
    E = np.asarray(returns).shape[1]
    return welch(window_means(returns, E - width, E), window_means(returns, E - 2 * width, E - width))
