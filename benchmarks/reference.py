"""The machine a benchmark ran on and the same-run references the benchmarks share: the CPU model (/proc/cpuinfo,
else `lscpu`), a bare Python loop's time (the reference of the benchmarks whose work is the interpreter's) and the
tiny mission the vehicle benchmarks fly in their `--smoke` mode. Run alone, it prints one JSON line: the machine
(`cpu`, `cpus`, the 1-minute load average) and the bare loop (`bare_loop_ms`: 1e6 iterations, the best of 5).

    python benchmarks/reference.py [--smoke]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time

BARE_LOOP_ITERATIONS = 1_000_000
BARE_LOOP_REPEATS = 5  # the best of these: the loop's cost with the least interference from the rest of the machine
LSCPU_TIMEOUT_S = 10.0

# The smallest flight that still takes every step of a real one (connect, preflight, arm, a goto, the finish's
# surface, the log closed): about 8 vehicle s on vehicle_sim. The vehicle benchmarks fly it with --smoke.
SMOKE_MISSION = """\
name: smoke
safety:
  geofence: {radius: 50}
  max_depth: 10
  max_duration: 120
  link_loss: {action: continue, timeout: 30}
finish: surface
tasks:
  - {kind: goto, n: 0, e: 0, depth: 1, tolerance: 1.0, timeout: 60}
"""


def cpu_model() -> str:
    """The CPU's model name: /proc/cpuinfo's `model name`, else lscpu's `Model name`, else "unknown"."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=LSCPU_TIMEOUT_S).stdout
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    for line in out.splitlines():
        if line.startswith("Model name:"):
            return line.split(":", 1)[1].strip()
    return "unknown"


def bare_loop_ms(iterations: int = BARE_LOOP_ITERATIONS, repeats: int = BARE_LOOP_REPEATS) -> float:
    """Wall ms of `for _ in range(iterations): pass`, the best of `repeats`."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(iterations):
            pass
        best = min(best, time.perf_counter() - t0)
    return best * 1000.0


def smoke_mission(folder: str) -> str:
    """SMOKE_MISSION written into `folder`; its path."""
    path = os.path.join(folder, "smoke.yaml")
    with open(path, "w") as fh:
        fh.write(SMOKE_MISSION)
    return path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true", help="the same (it takes well under a second)")
    ap.parse_args()
    print(json.dumps({"benchmark": "reference", "cpu": cpu_model(), "cpus": os.cpu_count(),
                      "load_avg_1m": round(os.getloadavg()[0], 2), "bare_loop_ms": round(bare_loop_ms(), 2),
                      "bare_loop_iterations": BARE_LOOP_ITERATIONS}))


if __name__ == "__main__":
    main()
