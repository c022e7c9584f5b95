"""The sweep engine's scaling: trials per second of fig6_3's full-protocol trials (the point robot, N = 5
trajectories, EM capped at 5: about two seconds each) at 1 and 2 workers on the local backend (processes) and on
Ray (`--ray local`: a cluster in this process with 2 CPUs), in one run; and the engine's per-trial overhead on
Ray against a bare function call (a ~15 ms trial, fig5_3's retention on a 2-step chain, called K times directly
and K times through the engine with one trial in flight). No cache: the numbers are the engine and its backend.
Efficiency at 2 workers = rate(2) / (2 x rate(1)) on the same backend (the reference is measured in the same
run). Goal: efficiency >= 0.8 for trials of >= 1 s, overhead <= 50 ms. Prints one JSON line.

    python benchmarks/sweep_scaling.py
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from learning.experiments import fig5_3, fig6_3  # noqa: E402
from learning.experiments.sweep import SweepOptions, Trial, run_trials  # noqa: E402
from learning.experiments.sweep.ray_backend import ray_session  # noqa: E402

WORLD, N, EM_ITER = "point", 5, 5  # one of fig6_3's full-protocol settings
TRIALS = 8  # per configuration: 4 per worker at 2 workers
OVERHEAD_CALLS = 100  # K


def long_trials(offset: int) -> list[Trial]:
    return [Trial((WORLD, N, offset + k, EM_ITER), seed=offset + k) for k in range(TRIALS)]


def short_trials(offset: int, count: int) -> list[Trial]:
    return [Trial(("prior", offset + k, 2), seed=offset + k) for k in range(count)]


def rate(opts: SweepOptions, offset: int) -> float:
    """Trials per second over TRIALS trials (seeds from `offset`, none run before in this benchmark)."""
    t0 = time.perf_counter()
    _, report = run_trials("bench_fig6_3", fig6_3.trial, long_trials(offset), opts)
    wall = time.perf_counter() - t0
    assert report.computed == TRIALS and not report.failures, report.line()
    return TRIALS / wall


def overhead_ms(opts: SweepOptions) -> tuple[float, float]:
    """(engine ms per trial minus bare ms per call, bare ms per call) for the short trial."""
    t0 = time.perf_counter()
    for t in short_trials(0, OVERHEAD_CALLS):
        fig5_3.retention(t.config)
    bare = (time.perf_counter() - t0) / OVERHEAD_CALLS
    t0 = time.perf_counter()
    _, report = run_trials("bench_overhead", fig5_3.retention, short_trials(0, OVERHEAD_CALLS), opts)
    engine = (time.perf_counter() - t0) / OVERHEAD_CALLS
    assert report.computed == OVERHEAD_CALLS and not report.failures, report.line()
    return 1000 * (engine - bare), 1000 * bare


def main() -> None:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    with contextlib.redirect_stdout(io.StringIO()):  # the engine's report lines: this prints one JSON line
        local_1 = rate(SweepOptions(workers=1, quiet=True), 0)
        local_2 = rate(SweepOptions(workers=2, quiet=True), 100)
        local_over, bare_ms = overhead_ms(SweepOptions(workers=1, quiet=True))
        t0 = time.perf_counter()
        with ray_session("local", 2, quiet=True):
            start_s = time.perf_counter() - t0
            warm = SweepOptions(workers=2, ray="local", quiet=True)  # both workers import the two figures once
            run_trials("bench_warmup", fig6_3.trial, [Trial((WORLD, 1, k, 1), seed=k) for k in range(4)], warm)
            run_trials("bench_warmup", fig5_3.retention, short_trials(1000, 4), warm)
            ray_1 = rate(SweepOptions(workers=1, ray="local", quiet=True), 200)
            ray_2 = rate(SweepOptions(workers=2, ray="local", quiet=True), 300)
            ray_over, _ = overhead_ms(SweepOptions(workers=1, ray="local", quiet=True))
    print(json.dumps({
        "benchmark": "sweep_scaling", "figure": "fig6_3", "trial": f"{WORLD}, N={N}, EM cap {EM_ITER}",
        "trials_per_config": TRIALS, "trial_s": round(1 / local_1, 2), "cpus": os.cpu_count(),
        "local_1_trials_per_s": round(local_1, 3), "local_2_trials_per_s": round(local_2, 3),
        "ray_1_trials_per_s": round(ray_1, 3), "ray_2_trials_per_s": round(ray_2, 3),
        "efficiency_local_2": round(local_2 / (2 * local_1), 3), "efficiency_ray_2": round(ray_2 / (2 * ray_1), 3),
        "ray_vs_local_1": round(ray_1 / local_1, 3),
        "ray_overhead_ms": round(ray_over, 2), "local_overhead_ms": round(local_over, 2),
        "bare_call_ms": round(bare_ms, 2), "ray_start_s": round(start_s, 2)}))


if __name__ == "__main__":
    main()
