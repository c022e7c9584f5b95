"""Executor tick latency: a free-running demo mission at speed-up 20 with the recorder on. Prints one JSON line.

Beside the absolute figures, the p50 and p99 as multiples of a bare Python loop of 1e6 iterations timed in the same
run (`reference_ms`, the best of 5: benchmarks/reference.py): machines of one kind differ 3-4x in speed. `cpu` names
the machine's CPU.

    python benchmarks/executor_tick.py [--smoke]

`--smoke` flies reference.SMOKE_MISSION (one goto, then the surface: a few seconds) instead of the demo.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from reference import bare_loop_ms, cpu_model, smoke_mission  # noqa: E402

from autonomy.run import RunOptions, run_mission  # noqa: E402

SPEEDUP = 20.0
DEMO = os.path.join(ROOT, "missions", "demo.yaml")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true", help="the tiny mission instead of the demo")
    args = ap.parse_args()
    ref = bare_loop_ms()
    with tempfile.TemporaryDirectory() as tmp:
        mission = smoke_mission(tmp) if args.smoke else DEMO
        result = run_mission(RunOptions(mission=mission, speedup=SPEEDUP, log_dir=tmp, quiet=True),
                             out=lambda s: None, err=lambda s: print(s, file=sys.stderr))
    st = result.stats
    p50, p99 = st.percentile(50), st.percentile(99)
    print(json.dumps({"benchmark": "executor_tick", "tick_p50_ms": round(p50, 2), "tick_p99_ms": round(p99, 2),
                      "reference_ms": round(ref, 2), "p50_over_reference": round(p50 / ref, 2),
                      "p99_over_reference": round(p99 / ref, 2), "deadline_misses": st.deadline_misses,
                      "speedup": SPEEDUP, "ticks": st.ticks, "exit_code": result.code, "cpu": cpu_model()}))


if __name__ == "__main__":
    main()
