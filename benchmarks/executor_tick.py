"""Executor tick latency: a free-running demo mission at speed-up 20 with the recorder on. Prints one JSON line.

Beside the absolute figures, the p50 and p99 as multiples of a bare Python loop of 1e6 iterations timed in the same
run (`reference_ms`, the best of 5): machines of one kind differ 3-4x in speed.

    python benchmarks/executor_tick.py
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from autonomy.run import RunOptions, run_mission  # noqa: E402

REFERENCE_LOOPS = 1_000_000


def bare_loop_ms() -> float:
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(REFERENCE_LOOPS):
            pass
        best = min(best, time.perf_counter() - t0)
    return best * 1000.0


def main() -> None:
    ref = bare_loop_ms()
    with tempfile.TemporaryDirectory() as tmp:
        result = run_mission(RunOptions(mission=os.path.join(ROOT, "missions", "demo.yaml"), speedup=20.0, log_dir=tmp,
                                      quiet=True), out=lambda s: None, err=lambda s: print(s, file=sys.stderr))
    st = result.stats
    p50, p99 = st.percentile(50), st.percentile(99)
    print(json.dumps({"benchmark": "executor_tick", "tick_p50_ms": round(p50, 2), "tick_p99_ms": round(p99, 2),
                      "reference_ms": round(ref, 2), "p50_over_reference": round(p50 / ref, 2),
                      "p99_over_reference": round(p99 / ref, 2), "deadline_misses": st.deadline_misses,
                      "speedup": 20, "ticks": st.ticks, "exit_code": result.code}))


if __name__ == "__main__":
    main()
