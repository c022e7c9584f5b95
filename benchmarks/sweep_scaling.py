"""The sweep engine's scaling: trials per second of fig6_3's full-protocol trials (the point robot, N = 10
trajectories, the EM rule "fast" of ch6_setups.EM_RULES, capped at 5 iterations: about a second each) at 1 and 2
workers on the local backend (processes) and on Ray (`--ray local`: a cluster in this process with 2 CPUs), in one
run; and the engine's per-trial overhead on Ray against a bare function call (a ~10 ms trial, fig5_3's retention
on a 2-step chain, called K times directly and K times through the engine with one trial in flight). No cache: the
numbers are the engine and its backend. Efficiency at 2 workers = rate(2) / (2 x rate(1)) on the same backend (the
reference is measured in the same run). Goal: efficiency >= 0.8 for trials of >= 1 s, overhead <= 50 ms. Prints
one JSON line.

    python benchmarks/sweep_scaling.py [--smoke] [--no-ray]

`--smoke`: 2 trials per configuration of the cheapest setting (N = 1, EM rule "quick": one iteration), 4 short
trials for the overheads, no warm-up of the Ray workers (their start is in the Ray figures). `--no-ray`: the local
backend only (the Ray figures are null), for a machine without Ray (pip install 'murk[ray]'). `cpu` names the
machine's CPU.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import time
from dataclasses import dataclass

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from reference import cpu_model  # noqa: E402

from learning.experiments import ch6_fits, fig5_3  # noqa: E402  (ch6_fits: fig6_3's trial)
from learning.experiments.ch6_setups import EM_RULES  # noqa: E402
from learning.experiments.sweep import SweepOptions, Trial, run_trials  # noqa: E402
from learning.experiments.sweep.ray_backend import ray_session  # noqa: E402


@dataclass(frozen=True)
class Size:
    world: str
    n: int  # trajectories per fit
    em: str  # the EM rule, by name (ch6_setups.EM_RULES)
    trials: int  # per configuration
    overhead_calls: int  # K


# one of fig6_3's full-protocol settings (N = 5 took ~0.3 s once the fits got faster: the goal is for >= 1 s);
# 4 trials per worker at 2 workers
FULL = Size("point", 10, "fast", 8, 100)
SMOKE = Size("point", 1, "quick", 2, 4)
WARMUP = Size("point", 1, "quick", 4, 4)  # what each Ray worker runs once, so that both have imported the figures


def long_trials(size: Size, offset: int) -> list[Trial]:
    return [Trial((size.world, size.n, offset + k, size.em), seed=offset + k) for k in range(size.trials)]


def short_trials(offset: int, count: int) -> list[Trial]:
    return [Trial(("prior", offset + k, 2), seed=offset + k) for k in range(count)]


def rate(size: Size, opts: SweepOptions, offset: int) -> float:
    """Trials per second over size.trials trials (seeds from `offset`, none run before in this benchmark)."""
    t0 = time.perf_counter()
    _, report = run_trials("bench_fig6_3", ch6_fits.trial, long_trials(size, offset), opts)
    wall = time.perf_counter() - t0
    if report.computed != size.trials or report.failures:
        raise SystemExit(f"sweep_scaling: {report.line()}")
    return size.trials / wall


def overhead_ms(calls: int, opts: SweepOptions) -> tuple[float, float]:
    """(engine ms per trial minus bare ms per call, bare ms per call) for the short trial."""
    t0 = time.perf_counter()
    for t in short_trials(0, calls):
        fig5_3.retention(t.config)
    bare = (time.perf_counter() - t0) / calls
    t0 = time.perf_counter()
    _, report = run_trials("bench_overhead", fig5_3.retention, short_trials(0, calls), opts)
    engine = (time.perf_counter() - t0) / calls
    if report.computed != calls or report.failures:
        raise SystemExit(f"sweep_scaling: {report.line()}")
    return 1000 * (engine - bare), 1000 * bare


def _ratio(a: float | None, b: float | None, digits: int = 3) -> float | None:
    return None if a is None or b is None else round(a / b, digits)


def _round(x: float | None, digits: int) -> float | None:
    return None if x is None else round(x, digits)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true", help="the cheapest trials, two per configuration")
    ap.add_argument("--no-ray", action="store_true", help="the local backend only (the Ray figures null)")
    args = ap.parse_args()
    size = SMOKE if args.smoke else FULL
    if size.em not in EM_RULES:
        raise SystemExit(f"sweep_scaling: no EM rule {size.em!r} (ch6_setups.EM_RULES: {', '.join(EM_RULES)})")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray_1 = ray_2 = ray_over = start_s = None
    with contextlib.redirect_stdout(io.StringIO()):  # the engine's report lines: this prints one JSON line
        local_1 = rate(size, SweepOptions(workers=1, quiet=True), 0)
        local_2 = rate(size, SweepOptions(workers=2, quiet=True), 100)
        local_over, bare_ms = overhead_ms(size.overhead_calls, SweepOptions(workers=1, quiet=True))
        if not args.no_ray:
            t0 = time.perf_counter()
            with ray_session("local", 2, quiet=True):
                start_s = time.perf_counter() - t0
                if not args.smoke:  # both workers import the two figures once, before the clocks start
                    warm = SweepOptions(workers=2, ray="local", quiet=True)
                    run_trials("bench_warmup", ch6_fits.trial, long_trials(WARMUP, 10_000), warm)
                    run_trials("bench_warmup", fig5_3.retention, short_trials(1000, WARMUP.overhead_calls), warm)
                ray_1 = rate(size, SweepOptions(workers=1, ray="local", quiet=True), 200)
                ray_2 = rate(size, SweepOptions(workers=2, ray="local", quiet=True), 300)
                ray_over, _ = overhead_ms(size.overhead_calls, SweepOptions(workers=1, ray="local", quiet=True))
    print(json.dumps({
        "benchmark": "sweep_scaling", "figure": "fig6_3", "trial": f"{size.world}, N={size.n}, EM {size.em}",
        "trials_per_config": size.trials, "trial_s": round(1 / local_1, 2), "cpus": os.cpu_count(),
        "local_1_trials_per_s": round(local_1, 3), "local_2_trials_per_s": round(local_2, 3),
        "ray_1_trials_per_s": _round(ray_1, 3), "ray_2_trials_per_s": _round(ray_2, 3),
        "efficiency_local_2": round(local_2 / (2 * local_1), 3),
        "efficiency_ray_2": _ratio(ray_2, None if ray_1 is None else 2 * ray_1),
        "ray_vs_local_1": _ratio(ray_1, local_1),
        "ray_overhead_ms": _round(ray_over, 2), "local_overhead_ms": round(local_over, 2),
        "bare_call_ms": round(bare_ms, 2), "ray_start_s": _round(start_s, 2), "cpu": cpu_model()}))


if __name__ == "__main__":
    main()
