"""Reliability: hostile frames into both sides of the wire, missions flown through them, and a long soak on a bad
link. Prints one JSON line. Goal: 0 crashes, 0 dead threads, 0 tracebacks, 0 vehicles left armed, nothing
missing from any log, RSS growth of the soak under 10%.

    python benchmarks/reliability.py --quick     # ~2 minutes: 2x10^4 frames each side, a 10-minute soak, 10^4 files
    python benchmarks/reliability.py             # 10^6 frames into each side, a 2-hour (vehicle time) soak, 10^5 files
    python benchmarks/reliability.py --missions-only [--quick]   # just the hostile mission files

- Into the simulator: CRC-valid mutated frames (tests/fuzzframes.py) from the GCS, QGroundControl, a stranger and
  the vehicle's own ids, over TCP, the simulator stepped (lockstep) between bursts; a crash is the process gone, a
  traceback is Python's "Traceback (most recent call last)" on its stderr (its one-line refusals are not).
- Into the executor: the same frames, in the vehicle's name, into the executor's own link, filter and recorder in
  this process (a handler error its link caught is a murk bug and counts as a traceback; a link thread dead at the
  end counts). Then missions: `murk run` of a short mission against a lockstep simulator through a proxy that
  follows 5% of the vehicle's frames with a hostile one (tests/wireproxy.py). Per mission: a traceback on murk's
  stderr, a handler error, a dead link thread (the watchdog's abort), the vehicle armed afterwards (asked of the
  simulator), a log without its summary or its `finished` event.
- Soak: a non-learning survey of 2 h vehicle time (lockstep) at 20% loss both ways and 500 ms latency; RSS of
  `murk run` from the end of the first tenth to the end (growth means a leak).
- `missions_tried`: hostile mission files and QGroundControl plans loaded in process (tests/fuzzmissions.py: each a
  valid file with one field mutated, or the file as a whole cut, not UTF-8, too large, not a regular file): how
  many each validator refused (`missions_refused_at`), how many reached each (`missions_reached`), how many were
  accepted, and the tracebacks (any exception but the one-line MissionError; counted in `tracebacks` too) and the
  refusals that were not one line; `missions_load_ms`: wall ms per mutant written, loaded and removed.
  `--missions-only` runs just this part.
Beside the counts: frames/s into each side, and the same frames through a bare pymavlink parser in this process
(`parse_frames_per_s`, the reference), as a ratio.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import random
import subprocess
import sys
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tests"))
os.environ.setdefault("MAVLINK20", "1")

import psutil  # noqa: E402
from fuzzframes import Mutator  # noqa: E402
from fuzzmissions import try_mutants  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from simclient import Client, SimProcess  # noqa: E402
from wireproxy import WireProxy  # noqa: E402

MURK = os.path.join(os.path.dirname(sys.executable), "murk")
TRACEBACK = "Traceback (most recent call last)"
SOURCES = ((255, 191), (255, 190), (42, 1), (1, 1))
FUZZ_MISSION = """
name: reliability
safety: {geofence: {radius: 80}, max_depth: 10, max_duration: 600, link_loss: {action: abort, timeout: 20}}
tasks:
  - {kind: goto, n: 6, e: 0, depth: 2, tolerance: 1.5, timeout: 150}
  - {kind: survey, waypoints: [[6, 6], [0, 6], [0, 0]], depth: 2, tolerance: 1.5}
  - {kind: surface}
"""


def soak_mission(hours: float) -> str:
    loops = max(1, int(hours * 3600 / 130))  # one 20 m square at 0.5 m/s takes about 130 s
    square = [[20, 0], [20, 20], [0, 20], [0, 0]]
    return (f"name: soak\nsafety: {{geofence: {{radius: 100}}, max_depth: 20, max_duration: {hours * 3600 + 600:g}, "
            "link_loss: {action: continue, timeout: 60}}\n"
            f"tasks:\n  - kind: survey\n    waypoints: {json.dumps(square * loops)}\n    depth: 3\n"
            f"    tolerance: 1.5\n    timeout: {hours * 3600 + 300:g}\n  - {{kind: surface}}\n")


def armed(port: int) -> bool:
    c = Client(port)
    try:
        hbs = [m for m in c.step(1100) if m.get_type() == "HEARTBEAT"]
        return not hbs or bool(hbs[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    finally:
        c.close()


def log_whole(log: str | None) -> bool:
    if log is None:
        return False
    with open(log, "rb") as fh:
        reader = make_reader(fh)
        if reader.get_summary() is None:
            return False
        return any(b'"event":"finished"' in m.data for _, ch, m in reader.iter_messages(topics=["/mission/events"]))


def into_sim(n_frames: int, seed: int) -> dict:
    """Hostile frames into a lockstep simulator over TCP; alive and answering between bursts."""
    out = {"frames": 0, "crashes": 0, "tracebacks": 0, "seconds": 0.0}
    mut = Mutator(seed)
    with SimProcess(seed=seed) as sim:
        c = Client(sim.port)
        c.run(1.0)
        import socket

        raw = socket.create_connection(("127.0.0.1", sim.port))
        t0 = time.perf_counter()
        burst = 500
        while out["frames"] < n_frames:
            for sysid, compid in SOURCES:
                raw.sendall(b"".join(mut.frames(burst // len(SOURCES), sysid, compid)))
                out["frames"] += burst // len(SOURCES)
            if sim.proc.poll() is not None:
                out["crashes"] += 1
                break
            c.drain(quiet=0.0005)
            c.step(100)
        out["seconds"] = time.perf_counter() - t0
        raw.close()
        if sim.proc.poll() is None:
            c.set_param("SIM_BUOYANCY", 1.5)
            if c.get_param("SIM_BUOYANCY") != 1.5:
                out["crashes"] += 1  # alive but deaf counts as a crash
        c.close()
        sim.proc.terminate()
        _, err = sim.proc.communicate(timeout=10)
        out["tracebacks"] += err.count(TRACEBACK)
    return out


def fly_one(tmp: str, k: int, mission_text: str, rewrite=None, sim_params=None, sample_rss=None) -> dict:
    m = os.path.join(tmp, f"m{k}.yaml")
    with open(m, "w") as fh:
        fh.write(mission_text)
    d = os.path.join(tmp, f"logs{k}")
    res = {"tracebacks": 0, "dead_threads": 0, "left_armed": 0, "log_missing": 0, "handler_errors": 0}
    with SimProcess(seed=100 + k, params=sim_params) as sim:
        proxy = WireProxy(sim.port, to_murk=rewrite) if rewrite else None
        port = proxy.port if proxy else sim.port
        proc = subprocess.Popen([MURK, "run", m, "--connect", f"tcp:127.0.0.1:{port}", "--lockstep", "--log-dir", d,
                                 "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if sample_rss is not None:
            threading.Thread(target=sample_rss, args=(proc.pid,), daemon=True).start()
        stdout, stderr = proc.communicate(timeout=7200 * 2)
        if proxy:
            proxy.close()
        res["left_armed"] = int(armed(sim.port))
    logs = glob.glob(os.path.join(d, "*.mcap"))
    log = logs[0] if logs else None
    res["tracebacks"] = stderr.count(TRACEBACK)
    res["log_missing"] = int(not log_whole(log))
    res["dead_threads"] = int("link thread" in stdout + stderr and "died" in stdout + stderr)
    if log and not res["log_missing"]:
        with open(log, "rb") as fh:
            for _, _, msg in make_reader(fh).iter_messages(topics=["/mission/events"]):
                ev = json.loads(msg.data)
                if ev["event"] == "finished":
                    res["handler_errors"] = ev["detail"]["link"]["handler_errors"]
                    res["outcome"] = ev["detail"]["outcome"]
    return res


class FloodingVehicle:
    """A TCP 'vehicle': heartbeats like ArduSub, then whatever the flood sends."""

    def __init__(self):
        import socket

        self.ls = socket.socket()
        self.ls.bind(("127.0.0.1", 0))
        self.ls.listen(1)
        self.port = self.ls.getsockname()[1]
        self.conn = None
        self.ready = threading.Event()
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        self.conn, _ = self.ls.accept()
        self.ready.set()
        while True:
            try:
                if not self.conn.recv(65536):
                    return
            except OSError:
                return

    def send(self, data: bytes) -> None:
        self.ready.wait(10)
        self.conn.sendall(data)


def into_link(n_frames: int, seed: int, tmp: str) -> dict:
    """Hostile frames in the vehicle's name into the executor's own link, filter and recorder, in this process."""
    from autonomy.executor import Executor
    from autonomy.link import Link
    from autonomy.logs.write import Recorder
    from autonomy.mission import load_mission

    v = FloodingVehicle()
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(mavlink.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3).pack(mav))
    link = Link(f"tcp:127.0.0.1:{v.port}")
    m = os.path.join(tmp, "flood.yaml")
    with open(m, "w") as fh:
        fh.write("name: flood\ntasks:\n  - {kind: hold, duration: 1}\n")
    rec = Recorder(os.path.join(tmp, "flood.mcap"))
    ex = Executor(load_mission(m), link, rec)
    threading.Thread(target=lambda: [v.send(hb) or time.sleep(0.1) for _ in range(50)], daemon=True).start()
    link.start(heartbeat_timeout=10)
    mut = Mutator(seed)
    sent, t0 = 0, time.perf_counter()
    while sent < n_frames:
        v.send(b"".join(mut.frames(500, 1, (1, 197, 220)[sent // 500 % 3])))
        sent += 500
        ex.drain()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and link.conn.mav.buf_len() > 0:
        time.sleep(0.1)
    ex.drain()
    seconds = time.perf_counter() - t0
    out = {"frames": sent, "seconds": seconds, "dead_threads": len(link.dead_threads()),
           "handler_errors": link.stats.handler_errors}
    link.close()
    rec.close()
    return out


def missions_through_noise(n_missions: int, seed: int, tmp: str) -> dict:
    """Missions flown through a proxy that follows 5% of the vehicle's frames with a hostile one in its name."""
    totals = {"frames": 0, "missions": 0, "completed": 0, "tracebacks": 0, "dead_threads": 0, "left_armed": 0,
              "log_missing": 0, "handler_errors": 0}
    rng = random.Random(seed)
    mut = Mutator(seed)
    for k in range(n_missions):
        counter = [0]

        def rewrite(frame, msg, counter=counter):
            if rng.random() >= 0.05:
                return [frame]
            counter[0] += 1
            return [frame, mut.one(1, rng.choice((1, 197, 220)), [msg])]

        r = fly_one(tmp, k, FUZZ_MISSION, rewrite)
        totals["frames"] += counter[0]
        totals["missions"] += 1
        totals["completed"] += int(r.get("outcome") == "completed")
        for key in ("tracebacks", "dead_threads", "left_armed", "log_missing", "handler_errors"):
            totals[key] += r[key]
    return totals


def soak(hours: float, tmp: str) -> dict:
    samples: list[tuple[float, int]] = []

    def sample(pid: int) -> None:
        p = psutil.Process(pid)
        while True:
            try:
                samples.append((time.monotonic(), p.memory_info().rss))
            except psutil.Error:
                return
            time.sleep(1.0)

    params = {"SIM_LOSS_UP": 20, "SIM_LOSS_DN": 20, "SIM_LATENCY_MS": 500, "SIM_CURR_VAR": 0.02}
    t0 = time.perf_counter()
    r = fly_one(tmp, 999, soak_mission(hours), sim_params=params, sample_rss=sample)
    wall = time.perf_counter() - t0
    growth = 0.0
    if len(samples) >= 10:
        warm = samples[len(samples) // 10][1]
        growth = 100.0 * (samples[-1][1] - warm) / warm
    return {**r, "hours": hours, "wall_s": wall, "rss_growth_pct": growth,
            "rss_end_mb": samples[-1][1] / 2 ** 20 if samples else None}


def hostile_missions(n: int, seed: int, tmp: str) -> dict:
    """n hostile missions and plans loaded in this process (tests/fuzzmissions.py)."""
    folder = os.path.join(tmp, "missions")
    r = try_mutants(n, seed, folder)
    for what, text in r["examples"]:
        print(f"reliability: hostile mission ({what}): {text}", file=sys.stderr)
    return {"missions_tried": r["tried"], "missions_accepted": r["accepted"], "missions_tracebacks": r["tracebacks"],
            "missions_not_one_line": r["not_one_line"], "missions_refused_at": r["refused_at"],
            "missions_reached": r["reached"], "missions_load_ms": round(1000 * r["seconds"] / max(1, r["tried"]), 2)}


def parse_reference(n: int, seed: int) -> float:
    """Frames/s of a bare pymavlink parser on the same kind of frames, in this process (the same-run reference)."""
    data = b"".join(Mutator(seed).frames(n, 1, 1))
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    t0 = time.perf_counter()
    for i in range(0, len(data), 4096):
        parser.parse_buffer(data[i:i + 4096])
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="at most 2 minutes")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--missions-only", action="store_true", help="only the hostile mission files")
    args = ap.parse_args()
    n_frames, n_missions, hours = (20_000, 2, 1 / 6) if args.quick else (1_000_000, 10, 2.0)
    n_files = 10_000 if args.quick else 100_000
    t0 = time.perf_counter()
    if args.missions_only:
        with tempfile.TemporaryDirectory() as tmp:
            hm = hostile_missions(n_files, args.seed, tmp)
        print(json.dumps({"benchmark": "reliability", "mode": "missions-only", "tracebacks": hm["missions_tracebacks"],
                          **hm, "wall_s": round(time.perf_counter() - t0, 1)}))
        return
    with tempfile.TemporaryDirectory() as tmp:
        hm = hostile_missions(n_files, args.seed, tmp)
        sim = into_sim(n_frames, args.seed)
        lk = into_link(n_frames, args.seed, tmp)
        ms = missions_through_noise(n_missions, args.seed, tmp)
        sk = soak(hours, tmp)
    ref = parse_reference(20_000, args.seed)
    sim_rate = sim["frames"] / sim["seconds"] if sim["seconds"] else 0.0
    link_rate = lk["frames"] / lk["seconds"] if lk["seconds"] else 0.0
    print(json.dumps({
        "benchmark": "reliability", "mode": "quick" if args.quick else "long",
        "frames_tried": sim["frames"] + lk["frames"] + ms["frames"], "frames_sim": sim["frames"],
        "frames_executor": lk["frames"] + ms["frames"], "crashes": sim["crashes"],
        "dead_threads": lk["dead_threads"] + ms["dead_threads"] + sk["dead_threads"],
        "tracebacks": sim["tracebacks"] + lk["handler_errors"] + ms["tracebacks"] + ms["handler_errors"]
        + sk["tracebacks"] + sk["handler_errors"] + hm["missions_tracebacks"],
        "left_armed": ms["left_armed"] + sk["left_armed"], "rss_growth_pct": round(sk["rss_growth_pct"], 2),
        "log_missing": ms["log_missing"] + sk["log_missing"], **hm,
        "missions_flown": ms["missions"] + 1, "missions_completed": ms["completed"] + int(
            sk.get("outcome") == "completed"),
        "soak_hours": round(hours, 3), "soak_outcome": sk.get("outcome"), "soak_wall_s": round(sk["wall_s"], 1),
        "soak_rss_end_mb": round(sk["rss_end_mb"] or 0, 1),
        "sim_frames_per_s": round(sim_rate), "link_frames_per_s": round(link_rate),
        "parse_frames_per_s": round(ref), "sim_vs_parse": round(sim_rate / ref, 3),
        "link_vs_parse": round(link_rate / ref, 3), "wall_s": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()
