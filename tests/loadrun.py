"""The demo at a speed-up while a bounded CPU burner loads every core: the keepalive-under-load scenario, shared by
tests/test_keepalive_load.py and benchmarks/keepalive_load.py.

The burner is `cores` spinning processes that stop by themselves after `seconds` (and are killed on exit). The
gap that matters is the one the vehicle sees: the embedded simulator reports, when it stops, the largest gap in
vehicle time between the pilot inputs it received while armed, and `murk run` writes that line into the log
("sim" source). murk's side is read too: the largest gap in vehicle time (the keepalive's own clock, as it logged
them) between the MANUAL_CONTROL frames murk sent between arming and disarming.
"""

from __future__ import annotations

import contextlib
import glob
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass

from logread import read_all

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MURK = os.path.join(os.path.dirname(sys.executable), "murk")
DEMO = os.path.join(ROOT, "missions", "demo.yaml")
BURN = "import sys, time\nend = time.monotonic() + float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n"
SIM_LINE = re.compile(r"largest gap while armed ([0-9.]+) s")


@contextlib.contextmanager
def cpu_burner(cores: int, seconds: float):
    """`cores` busy processes, each ending by itself after `seconds` of wall time."""
    procs = [subprocess.Popen([sys.executable, "-c", BURN, str(seconds)]) for _ in range(cores)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()


@dataclass
class DemoRun:
    code: int
    outcome: str
    vehicle_gap_s: float | None  # largest gap between pilot inputs at the vehicle while armed (vehicle s)
    logged_gap_s: float | None  # largest gap between the MANUAL_CONTROL frames murk sent while armed (vehicle s)
    wall_s: float
    log: str | None
    keepalive_realtime: bool | None = None  # whether murk's keepalive process ran under real-time scheduling
    unread_bytes_max: int | None = None  # the most telemetry murk had not yet read at a tick (Link.unread_bytes)


def fly_demo(log_dir: str, speedup: float = 20.0, seed: int = 0, timeout: float = 500.0) -> DemoRun:
    t0 = time.monotonic()
    proc = subprocess.run([MURK, "run", DEMO, "--speedup", str(speedup), "--seed", str(seed), "--log-dir", log_dir,
                           "--quiet"], capture_output=True, text=True, timeout=timeout)
    wall = time.monotonic() - t0
    logs = sorted(glob.glob(os.path.join(log_dir, "*.mcap")))
    if not logs:
        return DemoRun(proc.returncode, proc.stderr.strip(), None, None, wall, None)
    topics = read_all(logs[-1])
    finished = [d["detail"] for _, d in topics.get("/mission/events", []) if d["event"] == "finished"]
    outcome = finished[0]["outcome"] if finished else "no finished event"
    connected = [d["detail"] for _, d in topics.get("/mission/events", []) if d["event"] == "connected"]
    realtime = connected[0].get("keepalive_realtime") if connected else None
    vehicle_gap = None
    for _, d in topics.get("/log", []):
        m = SIM_LINE.search(d.get("message", ""))
        if m:
            vehicle_gap = float(m.group(1))
    evs = topics.get("/mission/events", [])
    t0 = evs[0][0] - evs[0][1]["t"] if evs else 0.0  # log time of vehicle time 0
    armed = [d["t"] for _, d in evs if d["event"] == "armed"]
    disarmed = [d["t"] for _, d in evs if d["event"] in ("disarmed", "finished")]
    sent = [t - t0 for t, _ in topics.get("/mavlink/255/191/MANUAL_CONTROL", [])]
    if armed and disarmed:
        sent = [t for t in sent if armed[0] <= t <= disarmed[0]]
    logged_gap = max((b - a for a, b in zip(sent, sent[1:], strict=False)), default=None)
    return DemoRun(proc.returncode, outcome, vehicle_gap, logged_gap, wall, logs[-1], realtime,
                   finished[0].get("unread_bytes_max") if finished else None)
