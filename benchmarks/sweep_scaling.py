"""The sweep engine's scaling: trials per second of fig3_4's full-protocol trials (20 atoms, 40 rounds, about a
second each) at 1 and 2 workers on the local backend (processes) and on Ray (`--ray local`: a cluster in this
process with 2 CPUs), in one run; and the engine's per-trial overhead on Ray against a bare function call (the
same trial function and config called directly, K times, the engine with one trial in flight). No cache: the
numbers are the engine and its backend. Efficiency at 2 workers = rate(2) / (2 x rate(1)) on the same backend.
Goal: efficiency >= 0.8 for trials of >= 1 s, overhead <= 50 ms. Prints one JSON line.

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

from learning.experiments import fig3_4  # noqa: E402
from learning.experiments.sweep import SweepOptions, Trial, run_trials  # noqa: E402
from learning.experiments.sweep.ray_backend import ray_session  # noqa: E402

ATOMS, ROUNDS, MAX_STEPS = 20, 40, 30  # fig3_4's full protocol at one atom count
TRIALS = 8  # per configuration: 4 per worker at 2 workers
OVERHEAD_CALLS = 100  # K: engine calls of a short trial, against K bare calls of it
SHORT = (5, 1, 0, 1)  # fig3_4 trial config of a few milliseconds: 5 atoms, 1 round, 1 gradient step


def trials(offset: int) -> list[Trial]:
    return [Trial((ATOMS, ROUNDS, offset + k, MAX_STEPS), seed=offset + k) for k in range(TRIALS)]


def rate(opts: SweepOptions, offset: int) -> float:
    """Trials per second over TRIALS trials not run before in this benchmark."""
    t0 = time.perf_counter()
    _, report = run_trials("bench_fig3_4", fig3_4.trial, trials(offset), opts)
    wall = time.perf_counter() - t0
    assert report.computed == TRIALS and not report.failures, report.line()
    return TRIALS / wall


def overhead_ms(opts: SweepOptions) -> tuple[float, float]:
    """(engine ms per trial minus bare ms per call, bare ms per call) for the short trial."""
    t0 = time.perf_counter()
    for k in range(OVERHEAD_CALLS):
        fig3_4.trial((*SHORT[:2], k, SHORT[3]))
    bare = (time.perf_counter() - t0) / OVERHEAD_CALLS
    short = [Trial((*SHORT[:2], k, SHORT[3]), seed=k) for k in range(OVERHEAD_CALLS)]
    t0 = time.perf_counter()
    _, report = run_trials("bench_overhead", fig3_4.trial, short, opts)
    engine = (time.perf_counter() - t0) / OVERHEAD_CALLS
    assert report.computed == OVERHEAD_CALLS, report.line()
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
            ray1 = SweepOptions(workers=1, ray="local", quiet=True)
            run_trials("bench_warmup", fig3_4.trial, [Trial((*SHORT[:2], k, SHORT[3]), seed=k) for k in range(4)],
                       SweepOptions(workers=2, ray="local", quiet=True))  # both workers import the figure once
            ray_1 = rate(ray1, 200)
            ray_2 = rate(SweepOptions(workers=2, ray="local", quiet=True), 300)
            ray_over, _ = overhead_ms(ray1)
    print(json.dumps({
        "benchmark": "sweep_scaling", "figure": "fig3_4", "trial": f"{ATOMS} atoms, {ROUNDS} rounds",
        "trials_per_config": TRIALS, "trial_s": round(1 / local_1, 2), "cpus": os.cpu_count(),
        "local_1_trials_per_s": round(local_1, 3), "local_2_trials_per_s": round(local_2, 3),
        "ray_1_trials_per_s": round(ray_1, 3), "ray_2_trials_per_s": round(ray_2, 3),
        "efficiency_local_2": round(local_2 / (2 * local_1), 3), "efficiency_ray_2": round(ray_2 / (2 * ray_1), 3),
        "ray_vs_local_1": round(ray_1 / local_1, 3),
        "ray_overhead_ms": round(ray_over, 2), "local_overhead_ms": round(local_over, 2),
        "bare_call_ms": round(bare_ms, 2), "ray_start_s": round(start_s, 2)}))


if __name__ == "__main__":
    main()
