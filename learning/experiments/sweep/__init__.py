"""The sweep engine behind `murk reproduce`: trials on this machine or on Ray, cached as they finish so that a
stopped sweep resumes, with progress and failures reported. See docs/sweeps.md.

    results, report = run_trials("fig5_2", trial, [Trial(config, seed) ...], args.sweep)
"""

from .engine import SweepOptions, SweepReport, Trial, TrialFailure, default_cache, run_trials
from .errors import SweepError, TrialsFailed

__all__ = ["SweepError", "SweepOptions", "SweepReport", "Trial", "TrialFailure", "TrialsFailed", "default_cache",
           "run_trials"]
