"""How fast the simulator runs: free-running at the highest speed-up the machine sustains, all default streams on,
one ground station connected over TCP reading everything. Prints one JSON line.

The same-run reference is the simulator's own physics: `physics_step_us`, one 50 Hz physics + sensors + autopilot
step in process, bounds the real-time factor at `physics_bound_x` = 1 / (50 Hz x the step); `over_physics_bound`
= realtime_factor / physics_bound_x is the share of the simulator's time its physics gets (the rest: telemetry
and the socket). `cpu` names the machine's CPU.

    python benchmarks/sim_realtime.py [--seconds 10] [--smoke]

`--smoke`: 1 wall s free-running and 1,000 physics steps.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from reference import cpu_model  # noqa: E402

PHYSICS_HZ = 50.0
UNBOUNDED_SPEEDUP = 100000  # asked of the simulator: it runs as fast as it can
RECV_BYTES = 65536
SOCKET_TIMEOUT_S = 1.0
SIM_STOP_S = 10.0
STEPS, SMOKE_STEPS = 20000, 1000
SECONDS, SMOKE_SECONDS = 10.0, 1.0


def physics_step_us(steps: int = STEPS) -> float:
    """In-process cost of one 50 Hz physics + sensors + autopilot step, armed in ALT_HOLD."""
    from vehicle_sim.params import Params
    from vehicle_sim.vehicle import Vehicle

    v = Vehicle(Params(), seed=0)
    for _ in range(200):
        v.step()
    v.autopilot.arm(True, True)
    v.autopilot.set_mode(2)
    v.autopilot.manual_control(v.time, 300, 0, 500, 100)
    t0 = time.perf_counter()
    for _ in range(steps):
        v.step()
    return (time.perf_counter() - t0) / steps * 1e6


def start_simulator(*args: str) -> tuple[subprocess.Popen, int]:
    """`python -m vehicle_sim --tcp 127.0.0.1:0 --out none ARGS` and the TCP port it listens on; what it prints after
    that is read and dropped (a thread), so that it never blocks on a full pipe."""
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim", "--tcp", "127.0.0.1:0", "--out", "none", *args],
                           stdout=subprocess.PIPE, text=True)
    port = None
    while port is None:
        line = sim.stdout.readline()
        if not line and sim.poll() is not None:
            raise RuntimeError(f"the simulator exited ({sim.returncode}) before it listened")
        m = re.search(r"tcp: [\d.]+:(\d+)", line)
        port = int(m.group(1)) if m else None
    threading.Thread(target=lambda: sim.stdout.read(), name="sim-stdout", daemon=True).start()
    return sim, port


def stop_simulator(sim: subprocess.Popen) -> None:
    sim.terminate()
    try:
        sim.wait(SIM_STOP_S)
    except subprocess.TimeoutExpired:
        sim.kill()
        sim.wait()


def free_running(seconds: float) -> tuple[float, float]:
    """(real-time factor, messages per wall s) of `python -m vehicle_sim` free-running as fast as it can for
    `seconds` of wall time, one TCP ground station reading everything (heartbeat and neutral sticks at 1 Hz of
    vehicle time, as a GCS should). The factor is vehicle s per wall s between the first and last SYSTEM_TIME."""
    sim, port = start_simulator("--speedup", str(UNBOUNDED_SPEEDUP))
    try:
        with socket.create_connection(("127.0.0.1", port)) as sock:
            sock.settimeout(SOCKET_TIMEOUT_S)
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
            n_msgs, first, last, hb_due = 0, None, None, 0.0
            w0 = time.monotonic()
            while time.monotonic() - w0 < seconds:
                for msg in parser.parse_buffer(sock.recv(RECV_BYTES)) or []:
                    n_msgs += 1
                    if msg.get_type() == "SYSTEM_TIME":
                        last = (time.monotonic(), msg.time_boot_ms / 1000.0)
                        first = first or last
                        if last[1] >= hb_due:
                            hb_due = last[1] + 1.0
                            sock.sendall(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(enc))
                            sock.sendall(mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0).pack(enc))
            rate = n_msgs / (time.monotonic() - w0)
        if first is None or last[0] <= first[0]:
            raise RuntimeError(f"fewer than two SYSTEM_TIME messages in {seconds:g} wall s")
        return (last[1] - first[1]) / (last[0] - first[0]), rate
    finally:
        stop_simulator(sim)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=None, help=f"wall seconds to measure (default {SECONDS:g})")
    ap.add_argument("--smoke", action="store_true", help=f"{SMOKE_SECONDS:g} s and {SMOKE_STEPS} physics steps")
    args = ap.parse_args()
    seconds = args.seconds or (SMOKE_SECONDS if args.smoke else SECONDS)
    factor, rate = free_running(seconds)
    step = physics_step_us(SMOKE_STEPS if args.smoke else STEPS)
    bound = 1e6 / (PHYSICS_HZ * step)
    print(json.dumps({"benchmark": "sim_realtime", "realtime_factor": round(factor, 1),
                      "physics_step_us": round(step, 1), "messages_per_s": round(rate),
                      "physics_bound_x": round(bound, 1), "over_physics_bound": round(factor / bound, 3),
                      "cpu": cpu_model()}))


if __name__ == "__main__":
    main()
