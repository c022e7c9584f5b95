"""The keepalive under load: `murk run missions/demo.yaml --speedup 20` N times while a bounded burner
keeps every core busy. Prints one JSON line: runs completed, the largest gap between our pilot inputs as the vehicle
received them while armed (vehicle s; ArduSub's pilot-input failsafe trips at FS_PILOT_TIMEOUT, 3 s), the same
from murk's side, and the wall time. Goal: every run completes, every gap under FS_PILOT_TIMEOUT / 2. Beside
them: whether the keepalive ran under real-time scheduling, and the most telemetry murk had left unread at a tick
(Link.unread_bytes: how far its receive thread fell behind the vehicle's streams).

The same-run reference for the vehicle's gap is murk's own: `vehicle_over_murk_gap` = max_vehicle_gap_s /
max_murk_gap_s, what the wire and the simulator's receipt add to the gaps murk sent (1 when they add nothing);
`gap_over_limit` = max_vehicle_gap_s / gap_limit_s (goal < 1). `cpu` names the machine's CPU.

    python benchmarks/keepalive_load.py [--runs 20] [--speedup 20] [--cores 2] [--smoke]

`--smoke`: one run of reference.SMOKE_MISSION (one goto, then the surface) beside a one-core burner that spins
for its first second.

On a machine shared with others, run it under `nice -n 19` as a whole: murk, its simulator and the burner then
compete with each other as on a loaded machine of their own, and leave the others' work first.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests"))

import loadrun  # noqa: E402
from loadrun import cpu_burner, fly_demo  # noqa: E402
from reference import cpu_model, smoke_mission  # noqa: E402

FS_PILOT_TIMEOUT_S = 3.0
SMOKE_RUNS, SMOKE_CORES, SMOKE_TIMEOUT_S = 1, 1, 120.0
SMOKE_BURN_S = 1.0  # wall s the smoke's burner spins (a full run's burns for the whole of each run)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--speedup", type=float, default=20.0)
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 2, help="burner processes")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall s per run")
    ap.add_argument("--smoke", action="store_true", help="one run of the tiny mission beside one burner")
    args = ap.parse_args()
    if args.smoke:
        args.runs, args.cores, args.timeout = SMOKE_RUNS, SMOKE_CORES, SMOKE_TIMEOUT_S
    runs = []
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        if args.smoke:  # fly_demo flies loadrun.DEMO: the tiny mission in its place, read the same way
            loadrun.DEMO = smoke_mission(tmp)
        for i in range(args.runs):
            with cpu_burner(args.cores, SMOKE_BURN_S if args.smoke else args.timeout):
                run = fly_demo(os.path.join(tmp, str(i)), speedup=args.speedup, seed=i, timeout=args.timeout)
            runs.append(run)
            print(f"run {i}: {run.outcome}; vehicle gap {run.vehicle_gap_s} s, murk gap {run.logged_gap_s} s, "
                  f"unread at most {run.unread_bytes_max} bytes, {run.wall_s:.0f} s wall", file=sys.stderr, flush=True)
    gaps = [r.vehicle_gap_s for r in runs if r.vehicle_gap_s is not None]
    ours = [r.logged_gap_s for r in runs if r.logged_gap_s is not None]
    gap, murk_gap, limit = max(gaps, default=None), max(ours, default=None), FS_PILOT_TIMEOUT_S / 2
    print(json.dumps({
        "benchmark": "keepalive_load", "runs": len(runs), "speedup": args.speedup, "burner_cores": args.cores,
        "completed": sum(r.code == 0 for r in runs),
        "aborted": [r.outcome for r in runs if r.code != 0],
        "max_vehicle_gap_s": gap, "max_murk_gap_s": None if murk_gap is None else round(murk_gap, 3),
        "gap_limit_s": limit, "runs_over_limit": sum(g >= limit for g in gaps),
        "gap_over_limit": None if gap is None else round(gap / limit, 3),
        "vehicle_over_murk_gap": round(gap / murk_gap, 3) if gap is not None and murk_gap else None,
        "keepalive_realtime": all(r.keepalive_realtime for r in runs),
        "max_unread_bytes": max((r.unread_bytes_max for r in runs if r.unread_bytes_max is not None), default=None),
        "wall_s": round(time.monotonic() - t0), "cpu": cpu_model(),
    }))


if __name__ == "__main__":
    main()
