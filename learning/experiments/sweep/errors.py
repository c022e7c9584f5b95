"""The sweep's two loud failures: bad input or an unusable backend (one line for the person), and a sweep that
finished with failed trials (the figure is drawn from the rest; the exit status says it is incomplete)."""

from __future__ import annotations


class SweepError(RuntimeError):
    """A sweep that cannot start: bad options, no Ray, no cluster at the address. The message is one line."""


class TrialsFailed(RuntimeError):
    """Some trials failed (each was reported with its seed and traceback); the message says how many."""
