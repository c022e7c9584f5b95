"""The vehicle path: how close murk comes to the simulator's own speed, and what murk's processes cost
per MAVLink message received against pymavlink's bare parse of the same bytes. Prints one JSON line.

- `lockstep_demo_x`: vehicle s per wall s of the whole `murk run demo --lockstep --yes --quiet` (a subprocess:
  start-up, preflight, the flight, the log's close); vehicle s from its log: the last message's log time minus the
  first (log time is vehicle time). The median of LOCKSTEP_RUNS runs.
- `sim_free_x`: the simulator alone, free-running as fast as it can with one TCP ground station reading everything
  (sim_realtime.free_running), in the same run: SIM_SECONDS of wall time in all, a share of it just before each
  lockstep run; the median. The reference: `lockstep_over_sim`, the median over the runs of lockstep_demo_x /
  sim_free_x of the share just before it (goal >= 0.5).
- `receive_us_per_msg`: the demo free-running at FREE_SPEEDUP against a simulator started apart
  (`python -m vehicle_sim --speedup 20 --tcp ...`: the vehicle's default streams; `murk run demo --connect tcp:...`):
  the CPU s of every murk process (the murk process and all it forked and waited for, the keepalive among them:
  os.wait4's resource usage; the simulator is not murk's child) from murk's TCP connection to its exit, per
  MAVLink message its log holds in the "in" direction (the `/mavlink/*` channels of metadata direction=in).
  Start-up (imports, the mission's checks: up to the connection) is `murk_startup_cpu_s`, beside it, not in it.
  `messages_in` counts the log's; `link_received` and `link_unknown` are murk's link's own counts (its
  `finished` event, written just before the end) of the frames it handed on and of the ids outside the dialect
  (logged raw): messages_in >= link_received when every message received was logged. The median of FREE_RUNS
  runs.
- `parse_us_per_msg`: pymavlink's bare parse (`MAVLink(None).parse_buffer`, PARSE_BLOCK_BYTES at a time) of the
  bytes a second, silent TCP client of the same simulator received over the same interval (the vehicle's
  broadcast streams; the answers to murk's requests go to murk alone), CPU us per message, in this process after
  the flight, the median of PARSE_PASSES passes. The reference: `receive_over_parse` = receive_us_per_msg /
  parse_us_per_msg (goal <= 3).
- `executor_cpu_share_20x`: the same runs' murk CPU s from connection to exit per wall s between them (the
  fraction of one core murk's processes use at 20x; the median).
- `cpu`, `cpus`, `load_avg_start`: the machine, and how busy it was when the run began.

    python benchmarks/vehicle_path.py [--smoke]     # about 1.5 minutes; --smoke: seconds

`--smoke` flies reference.SMOKE_MISSION (one goto, then the surface) once each way, and the simulator alone for
SMOKE_SIM_SECONDS. The vehicle benchmarks' other figures: executor_tick.py (tick latency at 20x),
keepalive_load.py (the demo at 20x under a burner).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

import psutil  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from reference import cpu_model, smoke_mission  # noqa: E402
from sim_realtime import free_running, start_simulator, stop_simulator  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MURK = os.path.join(os.path.dirname(sys.executable), "murk")
DEMO = os.path.join(ROOT, "missions", "demo.yaml")

LOCKSTEP_RUNS, FREE_RUNS, SIM_SECONDS = 3, 3, 10.0
SMOKE_SIM_SECONDS = 0.5
FREE_SPEEDUP = 20.0  # vehicle s per wall s of the simulator the free-running runs connect to
RUN_TIMEOUT_S = 300.0  # wall s one `murk run` may take (the demo's max_duration is 900 vehicle s)
POLL_S = 0.05  # wall s between looks at a free-running murk (its connection, its exit)
RECV_BYTES = 65536
CAPTURE_TIMEOUT_S = 0.2  # the capture client's socket timeout: how soon it sees it should stop
PARSE_BLOCK_BYTES = 4096
PARSE_PASSES = 3
NS_PER_S = 1e9
GOAL_LOCKSTEP_OVER_SIM = 0.5
GOAL_RECEIVE_OVER_PARSE = 3.0


@dataclass
class LogFacts:
    vehicle_s: float  # the last message's log time minus the first
    messages_in: int  # messages on the /mavlink/* channels of direction "in"
    link_received: int | None  # the link's own count of the frames it handed on, from the `finished` event
    link_unknown: int | None  # frames of ids outside the dialect: logged raw, not in link_received


def read_log(log_dir: str) -> LogFacts:
    """The facts of the one log a run left in `log_dir` (its summary and its `finished` event)."""
    logs = sorted(glob.glob(os.path.join(log_dir, "*.mcap")))
    if not logs:
        raise SystemExit(f"vehicle_path: no log in {log_dir}")
    with open(logs[-1], "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise SystemExit(f"vehicle_path: {logs[-1]} has no summary (the run did not close its log)")
        stats = summary.statistics
        counts = stats.channel_message_counts
        messages_in = sum(counts.get(cid, 0) for cid, ch in summary.channels.items()
                          if ch.topic.startswith("/mavlink/") and ch.metadata.get("direction") == "in")
        link: dict = {}
        for _, _, message in reader.iter_messages(topics=["/mission/events"]):
            event = json.loads(message.data)
            if event.get("event") == "finished":
                link = event.get("detail", {}).get("link", {})
    return LogFacts((stats.message_end_time - stats.message_start_time) / NS_PER_S, messages_in,
                    link.get("received"), link.get("unknown"))


def lockstep_run(mission: str, tmp: str, k: int) -> tuple[LogFacts, float, int]:
    """(the log's facts, wall s, exit code) of one whole `murk run MISSION --lockstep`."""
    log_dir = os.path.join(tmp, f"lockstep{k}")
    t0 = time.monotonic()
    proc = subprocess.run([MURK, "run", mission, "--lockstep", "--yes", "--quiet", "--log-dir", log_dir],
                          capture_output=True, text=True, timeout=RUN_TIMEOUT_S, stdin=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        print(f"vehicle_path: lockstep run {k} exited {proc.returncode}: {proc.stderr.strip()[-300:]}",
              file=sys.stderr)
    return read_log(log_dir), wall, proc.returncode


class Capture:
    """A second, silent TCP client of the simulator: every chunk it receives, with its monotonic arrival time."""

    def __init__(self, port: int):
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.sock.settimeout(CAPTURE_TIMEOUT_S)
        self.chunks: list[tuple[float, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="capture", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(RECV_BYTES)
            except TimeoutError:
                continue
            if not data:
                return
            self.chunks.append((time.monotonic(), data))

    def close(self) -> list[tuple[float, bytes]]:
        self._stop.set()
        self._thread.join()
        self.sock.close()
        return self.chunks


def tree_cpu_s(proc: psutil.Process) -> float:
    """CPU s so far of a process, the children it has waited for, and its living descendants."""
    t = proc.cpu_times()
    total = t.user + t.system + t.children_user + t.children_system
    for child in proc.children(recursive=True):
        try:
            c = child.cpu_times()
        except psutil.NoSuchProcess:
            continue
        total += c.user + c.system
    return total


def connected_to(proc: psutil.Process, port: int) -> bool:
    """Whether `proc` holds an established TCP connection to `port` (psutil 6 renamed connections to
    net_connections; pyproject allows 5.9)."""
    conns = getattr(proc, "net_connections", None) or proc.connections
    return any(c.raddr and c.raddr.port == port and c.status == psutil.CONN_ESTABLISHED for c in conns(kind="tcp"))


@dataclass
class FreeRun:
    facts: LogFacts
    code: int
    startup_cpu_s: float  # murk's processes from their start to the TCP connection
    cpu_s: float  # from the connection to the exit
    wall_s: float  # the same interval
    parse_us_per_msg: float
    parsed: int  # messages of the capture's interval parsed per pass


def parse_us(chunks: list[tuple[float, bytes]], since: float) -> tuple[float, int]:
    """(CPU us per message, messages) of a bare pymavlink parser on the bytes that arrived from `since` on; the bytes
    before them go through the same parser first, untimed (so that it starts on a frame boundary)."""
    before = b"".join(d for t, d in chunks if t < since)
    after = b"".join(d for t, d in chunks if t >= since)
    runs = []
    n = 0
    for _ in range(PARSE_PASSES):
        parser = mavlink.MAVLink(None)
        parser.parse_buffer(before)
        n = 0
        t0 = time.process_time()
        for i in range(0, len(after), PARSE_BLOCK_BYTES):
            n += len(parser.parse_buffer(after[i:i + PARSE_BLOCK_BYTES]) or ())
        runs.append(time.process_time() - t0)
    if not n:
        raise SystemExit("vehicle_path: the capture client received no message while murk was connected")
    return statistics.median(runs) / n * 1e6, n


def free_run(mission: str, tmp: str, k: int) -> FreeRun:
    """`murk run MISSION --connect` to a simulator free-running at FREE_SPEEDUP, watched from outside."""
    log_dir = os.path.join(tmp, f"free{k}")
    sim, port = start_simulator("--speedup", f"{FREE_SPEEDUP:g}")
    capture = None
    try:
        capture = Capture(port)
        with open(os.path.join(tmp, f"free{k}.out"), "w+") as out:
            proc = subprocess.Popen([MURK, "run", mission, "--connect", f"tcp:127.0.0.1:{port}", "--yes", "--quiet",
                                     "--log-dir", log_dir],
                                    stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            connected_at, startup_cpu, status, usage = watch(proc, port, k)
            ended = time.monotonic()
            proc.returncode = os.waitstatus_to_exitcode(status)
            out.seek(0)
            said = out.read().strip()[-300:]
            if connected_at is None:
                raise SystemExit(f"vehicle_path: murk never connected ({proc.returncode}): {said}")
            if proc.returncode != 0:
                print(f"vehicle_path: free run {k} exited {proc.returncode}: {said}", file=sys.stderr)
    finally:
        chunks = capture.close() if capture is not None else []
        stop_simulator(sim)
    total = usage.ru_utime + usage.ru_stime
    per_msg, parsed = parse_us(chunks, connected_at)
    return FreeRun(read_log(log_dir), proc.returncode, startup_cpu, total - startup_cpu, ended - connected_at,
                   per_msg, parsed)


def watch(proc: subprocess.Popen, port: int, k: int):
    """Waits for `proc` (killed past RUN_TIMEOUT_S, and on any error here) and reaps it with os.wait4: (monotonic
    time of its TCP connection to `port`, its processes' CPU s then, its wait status, its resource usage)."""
    watched = psutil.Process(proc.pid)
    t_start = time.monotonic()
    connected_at, startup_cpu, killed, reaped = None, None, False, False
    try:
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                reaped = True
                return connected_at, startup_cpu, status, usage
            if connected_at is None:
                try:
                    if connected_to(watched, port):
                        connected_at, startup_cpu = time.monotonic(), tree_cpu_s(watched)
                except psutil.NoSuchProcess:  # it exited between wait4 and the look: the next wait4 reaps it
                    pass
            if time.monotonic() - t_start > RUN_TIMEOUT_S and not killed:
                print(f"vehicle_path: free run {k} past {RUN_TIMEOUT_S:g} s: killed", file=sys.stderr)
                os.kill(proc.pid, signal.SIGKILL)
                killed = True
            time.sleep(POLL_S)
    finally:
        if not reaped:  # an error above: nothing of murk's outlives the benchmark
            os.kill(proc.pid, signal.SIGKILL)
            os.waitpid(proc.pid, 0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true", help="the tiny mission once each way, the simulator alone briefly")
    args = ap.parse_args()
    load = os.getloadavg()[0]
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        mission = smoke_mission(tmp) if args.smoke else DEMO
        n_lock, n_free = (1, 1) if args.smoke else (LOCKSTEP_RUNS, FREE_RUNS)
        sim_s = (SMOKE_SIM_SECONDS if args.smoke else SIM_SECONDS) / n_lock
        sims, locks = [], []
        for k in range(n_lock):  # each lockstep run right after its share of the simulator alone: one machine state
            sims.append(free_running(sim_s)[0])
            locks.append(lockstep_run(mission, tmp, k))
        frees = [free_run(mission, tmp, k) for k in range(n_free)]
    lock_x = statistics.median(f.vehicle_s / wall for f, wall, _ in locks)
    sim_x = statistics.median(sims)
    lock_over_sim = statistics.median(f.vehicle_s / wall / x for (f, wall, _), x in zip(locks, sims, strict=True))
    receive = statistics.median(r.cpu_s / r.facts.messages_in * 1e6 for r in frees)
    parse = statistics.median(r.parse_us_per_msg for r in frees)
    print(json.dumps({
        "benchmark": "vehicle_path", "mission": "smoke" if args.smoke else "demo",
        "lockstep_demo_x": round(lock_x, 2), "sim_free_x": round(sim_x, 1),
        "lockstep_over_sim": round(lock_over_sim, 3), "goal_lockstep_over_sim": GOAL_LOCKSTEP_OVER_SIM,
        "lockstep_vehicle_s": round(statistics.median(f.vehicle_s for f, _, _ in locks), 1),
        "lockstep_wall_s": round(statistics.median(w for _, w, _ in locks), 2),
        "receive_us_per_msg": round(receive, 1), "parse_us_per_msg": round(parse, 2),
        "receive_over_parse": round(receive / parse, 2), "goal_receive_over_parse": GOAL_RECEIVE_OVER_PARSE,
        "executor_cpu_share_20x": round(statistics.median(r.cpu_s / r.wall_s for r in frees), 3),
        "free_speedup": FREE_SPEEDUP,
        "messages_in": [r.facts.messages_in for r in frees], "link_received": [r.facts.link_received for r in frees],
        "link_unknown": [r.facts.link_unknown for r in frees],
        "messages_parsed": [r.parsed for r in frees],
        "murk_cpu_s": [round(r.cpu_s, 2) for r in frees],
        "murk_startup_cpu_s": [round(r.startup_cpu_s, 2) for r in frees],
        "free_wall_s": [round(r.wall_s, 2) for r in frees],
        "lockstep_exit_codes": [c for _, _, c in locks], "free_exit_codes": [r.code for r in frees],
        "cpu": cpu_model(), "cpus": os.cpu_count(), "load_avg_start": round(load, 2),
        "wall_s": round(time.monotonic() - t0, 1)}))


if __name__ == "__main__":
    main()
