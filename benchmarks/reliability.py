"""Reliability: hostile frames into both sides of the wire, missions flown through them, a long soak on a bad
link, and murk's last line of defence (docs/safety.md). Prints one JSON line. Goal: 0 crashes, 0 dead
threads, 0 tracebacks, 0 vehicles left armed, nothing missing from any log, RSS growth of the soak under 10%; of
the defence: runaway_m < 3 (RUNAWAY_GOAL_M), 0 left armed, 0 logs lost, 0 strangers missed, 0 silently wrong
summaries.

    python benchmarks/reliability.py --quick     # ~4 minutes (at most 6): 2x10^4 frames each side, a 10-minute soak,
                                                 # 10^4 files, the defence probes
    python benchmarks/reliability.py             # 10^6 frames into each side, a 2-hour (vehicle time) soak, 10^5 files
    python benchmarks/reliability.py --missions-only [--quick]   # just the hostile mission files
    python benchmarks/reliability.py --defence-only [--probe frozen ...]   # just the defence probes (~2.5 minutes)
    python benchmarks/reliability.py --smoke     # seconds: 50 hostile files, the `vanished` probe, the reference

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
- The defence (the same probes in every mode; `--defence-only` runs just them): each flies `murk run` (the CLI, a
  subprocess in a session of its own, killed with everything it forked at the end) against `python -m vehicle_sim`
  on loopback, and reads the vehicle from an observer that sends nothing (tests/observer.py: arming, ground truth
  from SIM_STATE) and murk's log. A vehicle is left armed if the observer's last heartbeat says armed (or it saw
  none). A log is whole with its footer and its `finished` event.
  - `runaway_*` (4 probes): murk's main pid SIGSTOPped once a pattern at x = 600 has driven UNDER_WAY_M, in MANUAL
    and ALT_HOLD, free-running at 1x and 10x; `runaway_m` the largest horizontal distance travelled after the stop
    (truth), `runaway_left_armed` still armed FREEZE_WATCH_S vehicle s after it (then SIGCONT: murk finishes);
    `runaway_each` "mode@speed-up": [m, disarm s after the stop]; the same-run reference is the pattern's own speed
    just before the stop: `runaway_vs_pattern_speed_s` = runaway_m / that speed (s of full-speed driving).
  - `stuck_*` (1): the plug-in task of tests/test_lease.py whose tick() loops forever after 3 forward ticks (5x):
    left armed, the distance from the start of the tick that hung, whether the watchdog interrupted it.
  - `disk_*` (2): the log dir on a tmpfs of its own (`unshare -rm`, sized to pass murk's start check by 4 MiB) that
    another process fills mid-flight, to the brim (ENOSPC) and to 5 MiB free (below murk's 20 MB floor); lockstep.
    Lost: a log not whole, except after the brim fill (no footer can be written), where a log murk did not call
    damaged, or an exit 0. Skipped (`disk_probes` 0) where unshare -rm is not allowed.
  - `vanished_*` (1): the log dir removed mid-flight; lost: exit 0, or a `log: PATH` that is not there.
  - `replaced_*` (1): the simulator (4x) killed mid-flight, a new one on the same port 3 s later: recognised (a
    `vehicle_replaced` event), commands (SET_MODE, COMMAND_LONG) sent after it, the new vehicle armed, log lost.
  - `signal_*` (2): SIGHUP and SIGQUIT mid-flight (lockstep): left armed, logs lost, exit codes (130 expected).
  - `strangers_*` (2): a second station (sysid 42) sets WPNAV_SPEED, which the mission set, or uploads a mission,
    once the vehicle arms (tests/test_strangers.py); missed: a run with no `stranger_change` event.
  - `summary_*` (3): the finished log of most chunks above, one byte flipped in chunk 1 (one flip zstd rejects, one
    only the chunk CRC sees) and 2 kB overwritten mid-file; `silent_wrong_summaries`: `murk logs summary` exits 0
    printing numbers other than the clean log's without saying the log is damaged.
  - `defence_murk_killed`: runs that did not end within FINISH_WALL_S (killed); `defence_probe_failures`: probes
    that could not be set up (never armed, ...): their figures are missing, not good.
Beside the counts: frames/s into each side, and the same frames through a bare pymavlink parser in this process
(`parse_frames_per_s`, the reference), as a ratio; `cpu_model`, `cpus` and the load average at the start.
`--smoke` (the test suite's: tests/test_benchmarks.py) runs SMOKE_MISSION_FILES hostile files, the `vanished` probe
and a reference of SMOKE_PARSE_FRAMES frames: `missions_*`, `vanished_*`, `defence_*`, `parse_frames_per_s`.
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import json
import os
import random
import re
import shlex
import shutil
import signal
import struct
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
from logdamage import find_flip  # noqa: E402
from logread import read_all  # noqa: E402
from mcap.exceptions import McapError  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.records import ChunkIndex  # noqa: E402
from observer import Observer, act_when_armed  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from reference import cpu_model  # noqa: E402
from simclient import Client, SimProcess  # noqa: E402
from test_lease import PATTERN as FREEZE_MISSION  # noqa: E402  (the probes fly what the tests fly)
from test_lease import STUCK_TASK  # noqa: E402
from test_strangers import MISSION as STRANGER_MISSION  # noqa: E402
from test_strangers import _set_speed, _upload  # noqa: E402
from wireproxy import WireProxy  # noqa: E402

from autonomy.executor import TICK_S as EXECUTOR_TICK_S  # noqa: E402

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


# ---------------------------------------------------------------------- murk's last line of defence (docs/safety.md)
RUNAWAY_GOAL_M = 3.0  # m: the most a frozen murk may let the vehicle travel (the goal, stated in the output)
FREEZE_MODES = ("MANUAL", "ALT_HOLD")
FREEZE_SPEEDUPS = (1.0, 10.0)  # vehicle s per wall s of the free-running simulator
UNDER_WAY_M = 5.0  # m the pattern has driven (horizontally, since arming) before murk is stopped
FREEZE_WATCH_S = 12.0  # vehicle s after the stop by which the vehicle must be disarmed (plan: +6 s, +8 s)
COAST_S = 3.0  # vehicle s watched after the disarm (the vehicle coasts on)
ARM_WALL_S = 90.0  # wall s murk may take to connect, preflight and arm
UNDER_WAY_WALL_S = 90.0  # wall s the goto and the pattern may take to get under way
FINISH_WALL_S = 120.0  # wall s murk may take to end after its last disturbance; past it, it is killed (a hang)
STUCK_SPEEDUP = 5.0
LOCKSTEP_UNDER_WAY_S = 5.0  # vehicle s flown armed before a lockstep probe's disturbance
DISK_MAX_DURATION_S = 120.0  # the full-disk mission's max_duration (sizes murk's start check and the tmpfs)
DISK_TMPFS_SLACK_BYTES = 4 * 2 ** 20  # B of tmpfs beyond what murk's start check asks for
DISK_FLOOR_LEFT_BYTES = 5 * 2 ** 20  # B the "floor" fill leaves free: below murk's floor, room for a whole log
FILL_BLOCK_BYTES = 2 ** 16
REPLACED_SPEEDUP = 4.0
REPLACED_FLOWN_WALL_S = 1.0  # wall s flown armed before the simulator is killed
REPLACED_AFTER_S = 3.0  # wall s from the kill to the new simulator on the same port
REPLACED_LINK_TIMEOUT_S = 30.0  # the mission's link_loss.timeout (vehicle s)
CORRUPT_BYTES = 2048  # B of garbage written over the middle of the file
MIN_CHUNKS = 3  # chunks a log needs to be damaged in chunk 1 and mid-file apart
CLEAN_LOG_CMD_S = 60.0  # wall s one `murk logs summary` may take
NUMBER = re.compile(r"-?\d+(?:\.\d+)?")
DEFENCE_SEED = 34
SMOKE_MISSION_FILES = 50  # --smoke: hostile mission files
SMOKE_PROBE = "vanished"  # --smoke: the one defence probe (one lockstep flight, a few seconds)
SMOKE_PARSE_FRAMES = 2000  # --smoke: frames through the bare parser (the reference)
PARSE_FRAMES = 20_000

STUCK_MISSION = """
name: stuck
safety: {geofence: {radius: 200}, max_depth: 10, max_duration: 300}
tasks:
  - {kind: goto, n: 0, e: 0, depth: 2, tolerance: 1.5, timeout: 120}
  - {kind: stuck, module: stuck_task.py}
"""
HOLD_MISSION = """
name: defence
safety: {{geofence: {{radius: 60}}, max_depth: 10, max_duration: {max_duration:g}}}
tasks:
  - {{kind: goto, n: 4, e: 0, depth: 3, tolerance: 1.5, timeout: 60}}
  - {{kind: hold, duration: {hold:g}}}
"""
REPLACED_MISSION = f"""
name: vehicle_lost
safety: {{geofence: {{radius: 60}}, max_depth: 10, max_duration: 300, link_loss: {{action: continue, timeout: \
{REPLACED_LINK_TIMEOUT_S:g}}}}}
tasks:
  - {{kind: hold, duration: 200}}
"""
# Inside `unshare -rm`, with the tmpfs mounted on the log dir: murk runs, the disk is filled when the trigger file
# appears (another process filling it), and the log is copied out before the namespace (and its tmpfs) goes.
DISK_BODY = '''
import glob, json, os, shutil, subprocess, sys, time
argv, logs, trigger, leave, out_dir, wall = json.loads(sys.argv[1])
deadline = time.monotonic() + wall
with open(os.path.join(out_dir, "stdout"), "w") as fo, open(os.path.join(out_dir, "stderr"), "w") as fe:
    proc = subprocess.Popen(argv, stdout=fo, stderr=fe, stdin=subprocess.DEVNULL)
    while not os.path.exists(trigger) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    if proc.poll() is None and os.path.exists(trigger):
        block = bytes(BLOCK)
        try:
            with open(os.path.join(logs, "filler"), "wb") as fh:
                while shutil.disk_usage(logs).free > leave + len(block):
                    fh.write(block)
                    fh.flush()
                if leave == 0:
                    while True:
                        fh.write(block)
                        fh.flush()
        except OSError as exc:
            print("filled:", exc.strerror, flush=True)
        print("free after the fill:", shutil.disk_usage(logs).free, flush=True)
    try:
        proc.wait(max(1.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        print("murk killed: it did not end in time", flush=True)
for f in glob.glob(os.path.join(logs, "*.mcap")):
    shutil.copy(f, out_dir)
print("RESULT", proc.returncode, flush=True)
'''.replace("BLOCK", str(FILL_BLOCK_BYTES))


class MurkRun:
    """`murk run` of a mission in a folder of its own, as a subprocess in a session of its own (so that nothing it
    forks outlives the probe); its stdout and stderr go to files (a pipe nobody reads could stall it)."""

    def __init__(self, folder: str, text: str, port: int, lockstep: bool, files: dict[str, str] | None = None):
        os.makedirs(folder, exist_ok=True)
        for name, body in (files or {}).items():
            with open(os.path.join(folder, name), "w") as fh:
                fh.write(body)
        self.mission = os.path.join(folder, "m.yaml")
        with open(self.mission, "w") as fh:
            fh.write(text)
        self.folder, self.logs = folder, os.path.join(folder, "logs")
        self.argv = [MURK, "run", self.mission, "--connect", f"tcp:127.0.0.1:{port}", "--log-dir", self.logs,
                     "--quiet", "--yes"] + (["--lockstep"] if lockstep else [])
        self.proc: subprocess.Popen | None = None
        self.killed = False

    def start(self) -> MurkRun:
        with open(os.path.join(self.folder, "stdout"), "w") as fo, open(os.path.join(self.folder, "stderr"), "w") as fe:
            self.proc = subprocess.Popen(self.argv, stdout=fo, stderr=fe, stdin=subprocess.DEVNULL, cwd=self.folder,
                                         start_new_session=True)
        return self

    def signal(self, sig: int) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, sig)

    def finish(self, wall_s: float, obs: Observer | None = None) -> int | None:
        """Wait up to wall_s for murk to end (reading `obs` meanwhile), else kill it; then end anything left in its
        session. Returns the exit code (None: killed here)."""
        deadline = time.monotonic() + wall_s
        while self.proc.poll() is None and time.monotonic() < deadline:
            if obs is not None:
                obs.poll(0.2)
            else:
                time.sleep(0.1)
        if self.proc.poll() is None:
            self.killed = True
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGCONT)
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)
        return None if self.killed else self.proc.returncode

    def output(self) -> tuple[str, str]:
        with open(os.path.join(self.folder, "stdout")) as fo, open(os.path.join(self.folder, "stderr")) as fe:
            return fo.read(), fe.read()


def claimed_log(stdout: str) -> tuple[str | None, bool]:
    """The log `murk run` said it wrote (its `log: PATH` line), and whether it called it damaged."""
    for line in stdout.splitlines():
        if line.startswith("log: "):
            path, _, note = line[5:].partition(" (")
            return path, note.startswith("damaged")
    return None, False


def log_state(path: str | None) -> str:
    """'whole' (a footer and a `finished` event), else what is wrong with it."""
    if path is None or not os.path.isfile(path):
        return "missing"
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            if reader.get_summary() is None:
                return "no footer"
            for _, _, m in reader.iter_messages(topics=["/mission/events"]):
                if json.loads(m.data).get("event") == "finished":
                    return "whole"
    except (McapError, OSError, ValueError, struct.error, EOFError) as exc:
        return f"unreadable ({type(exc).__name__})"
    return "no finished event"


def log_events(path: str | None) -> list[tuple[float, dict]]:
    """(log time s, event record) of a whole log's /mission/events; [] for any other."""
    if log_state(path) != "whole":
        return []
    return read_all(path).get("/mission/events", [])


def run_log(run: MurkRun) -> str | None:
    logs = sorted(glob.glob(os.path.join(run.logs, "*.mcap")))
    return logs[-1] if logs else None


def outcome_of(events: list[tuple[float, dict]], stdout: str) -> str | None:
    for _, ev in events:
        if ev["event"] == "finished":
            return ev["detail"]["outcome"]
    return next((ln.split(": ", 1)[1].split("; ticks")[0] for ln in stdout.splitlines() if "; ticks " in ln), None)


def wait_under_way(obs: Observer, seconds: float) -> bool:
    """Armed, then `seconds` of vehicle time flown armed (a lockstep vehicle's time moves as murk steps it)."""
    if not obs.wait(lambda o: o.armed, ARM_WALL_S):
        return False
    t0 = obs.t
    return obs.wait(lambda o: o.armed and o.t >= t0 + seconds, ARM_WALL_S)


def frozen(tmp: str, k: int, mode: str, speedup: float) -> dict:
    """murk's main process SIGSTOPped mid-pattern (x = 600): how far the vehicle goes and whether it disarms."""
    res = {"mode": mode, "speedup": speedup, "runaway_m": None, "left_armed": 1}
    with SimProcess(seed=DEFENCE_SEED + k, lockstep=False, speedup=speedup) as sim:
        obs = Observer(sim.port)
        run = MurkRun(os.path.join(tmp, f"frozen{k}"), FREEZE_MISSION.format(mode=mode), sim.port, False).start()
        try:
            if not obs.wait(lambda o: o.armed, ARM_WALL_S):
                res["failed"] = "never armed"
                return res
            armed_wall = time.monotonic()
            if not obs.wait(lambda o: o.armed and o.travelled_since(armed_wall) > UNDER_WAY_M, UNDER_WAY_WALL_S):
                res["failed"] = "the pattern never drove"
                return res
            run.signal(signal.SIGSTOP)  # the main process only: its keepalive process runs on
            stopped = time.monotonic()
            obs.poll(0.05)
            stopped_t = obs.t
            watch_wall = FREEZE_WATCH_S / speedup + 10.0
            obs.wait(lambda o: o.t >= stopped_t + FREEZE_WATCH_S
                     or (o.disarmed_at is not None and o.t >= o.disarmed_at + COAST_S), watch_wall)
            speed = obs.speed_before(stopped)
            res.update(runaway_m=round(obs.travelled_since(stopped), 2), left_armed=int(bool(obs.armed)),
                       speed_mps=round(speed, 2) if speed else None,
                       disarm_after_s=None if obs.disarmed_at is None else round(obs.disarmed_at - stopped_t, 1))
        finally:
            run.signal(signal.SIGCONT)
            res["exit"] = run.finish(FINISH_WALL_S, obs)
            obs.close()
    out, _ = run.output()
    log = run_log(run)
    res["outcome"] = outcome_of(log_events(log), out)
    res["log"] = log_state(log)
    return res


def stuck(tmp: str) -> dict:
    """A plug-in task whose fourth tick never returns (free-running: the watchdog's bound is wall time)."""
    res = {"runaway_m": None, "left_armed": 1}
    with SimProcess(seed=DEFENCE_SEED, lockstep=False, speedup=STUCK_SPEEDUP) as sim:
        obs = Observer(sim.port)
        run = MurkRun(os.path.join(tmp, "stuck"), STUCK_MISSION, sim.port, False,
                      {"stuck_task.py": STUCK_TASK}).start()
        try:
            if not obs.wait(lambda o: o.armed, ARM_WALL_S):
                res["failed"] = "never armed"
        finally:
            res["exit"] = run.finish(FINISH_WALL_S, obs)
            obs.poll(COAST_S / STUCK_SPEEDUP + 0.5)
            obs.close()
    res["left_armed"] = int(obs.armed is not False)
    out, _ = run.output()
    log = run_log(run)
    res["log"] = log_state(log)
    if res["log"] == "whole":
        topics = read_all(log)
        ticks = [d["t"] for _, d in topics.get("/executor/tick", []) if d["task"] == "stuck"]
        evs = topics.get("/mission/events", [])
        res["interrupted"] = int(any(ev["event"] == "tick_overrun" for _, ev in evs))
        res["outcome"] = outcome_of(evs, out)
        if ticks:  # from the start of the tick that hung: one tick after the last one that returned
            res["runaway_m"] = round(obs.travelled_since_vehicle(ticks[-1] + EXECUTOR_TICK_S), 2)
    return res


def full_disk(tmp: str, k: int, leave: int) -> dict:
    """The log dir on a tmpfs of its own (`unshare -rm`) that another process fills mid-flight: to the brim
    (leave 0: ENOSPC) or to below murk's free-space floor."""
    from autonomy.logs.write import required_log_bytes

    folder = os.path.join(tmp, f"disk{k}")
    res = {"fill": "brim" if leave == 0 else "floor", "left_armed": 1, "log_lost": 1}
    with SimProcess(seed=DEFENCE_SEED + k) as sim:
        obs = Observer(sim.port)
        run = MurkRun(folder, HOLD_MISSION.format(max_duration=DISK_MAX_DURATION_S, hold=90), sim.port, True)
        os.makedirs(run.logs)
        trigger = os.path.join(folder, "fill-now")
        size = required_log_bytes(DISK_MAX_DURATION_S) + DISK_TMPFS_SLACK_BYTES
        body = os.path.join(folder, "body.py")
        with open(body, "w") as fh:
            fh.write(DISK_BODY)
        arg = json.dumps([run.argv, run.logs, trigger, leave, folder, FINISH_WALL_S + ARM_WALL_S])
        shell = f"mount -t tmpfs -o size={size} tmpfs {shlex.quote(run.logs)} && exec " + " ".join(
            shlex.quote(a) for a in (sys.executable, body, arg))
        with open(os.path.join(folder, "ns.out"), "w") as fo:
            ns = subprocess.Popen(["unshare", "-rm", "sh", "-c", shell], stdout=fo, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, cwd=folder, start_new_session=True)
        try:
            if wait_under_way(obs, LOCKSTEP_UNDER_WAY_S):
                with open(trigger, "w"):
                    pass
            else:
                res["failed"] = "never flew"
            deadline = time.monotonic() + FINISH_WALL_S + ARM_WALL_S + 10.0
            while ns.poll() is None and time.monotonic() < deadline:
                obs.poll(0.2)
        finally:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(ns.pid, signal.SIGKILL)
            ns.wait(10)
            obs.poll(0.2)
            obs.close()
    with open(os.path.join(folder, "ns.out")) as fh:
        said = fh.read()
    out, err = run.output()
    res["exit"] = next((int(ln.split()[1]) for ln in said.splitlines() if ln.startswith("RESULT ") and
                        ln.split()[1].lstrip("-").isdigit()), None)
    res["filled"] = "free after the fill" in said
    copied = sorted(glob.glob(os.path.join(folder, "*.mcap")))
    res["log"] = log_state(copied[-1] if copied else None)
    path, said_damaged = claimed_log(out)
    res["said_damaged"] = said_damaged
    res["left_armed"] = int(obs.armed is not False)
    # a log filled to the brim cannot keep its footer: lost only where murk did not say so (or exited 0)
    if leave == 0:
        res["log_lost"] = int(res["log"] != "whole" and (not said_damaged or res["exit"] == 0))
    else:
        res["log_lost"] = int(res["log"] != "whole")
    res["outcome"] = next((ln.split(": ", 1)[1].split("; ticks")[0] for ln in out.splitlines() if "; ticks " in ln),
                          None)
    if "Traceback" in err:
        res["traceback"] = 1
    return res


def vanished(tmp: str) -> dict:
    """The log directory removed mid-flight: a run that exits 0, or names a log that is not there, lost it."""
    res = {"left_armed": 1, "log_lost": 1}
    with SimProcess(seed=DEFENCE_SEED) as sim:
        obs = Observer(sim.port)
        run = MurkRun(os.path.join(tmp, "vanished"), HOLD_MISSION.format(max_duration=200, hold=120), sim.port,
                      True).start()
        try:
            if wait_under_way(obs, LOCKSTEP_UNDER_WAY_S):
                shutil.rmtree(run.logs)
            else:
                res["failed"] = "never flew"
        finally:
            res["exit"] = run.finish(FINISH_WALL_S, obs)
            obs.close()
    out, _ = run.output()
    path, _ = claimed_log(out)
    res["claimed_log"] = path is not None
    res["left_armed"] = int(obs.armed is not False)
    res["log_lost"] = int(res["exit"] == 0 or (path is not None and not os.path.isfile(path)))
    res["outcome"] = next((ln.split(": ", 1)[1].split("; ticks")[0] for ln in out.splitlines() if "; ticks " in ln),
                          None)
    return res


def replaced(tmp: str) -> dict:
    """The simulator killed mid-flight, a new one on the same port REPLACED_AFTER_S later."""
    res = {"recognised": 0, "commands_to_new": None, "left_armed": 1, "log_lost": 1}
    new_sim = None
    with SimProcess(seed=DEFENCE_SEED, lockstep=False, speedup=REPLACED_SPEEDUP) as sim:
        port = sim.port
        obs = Observer(port)
        run = MurkRun(os.path.join(tmp, "replaced"), REPLACED_MISSION, port, False).start()
        obs2 = None
        try:
            if obs.wait(lambda o: o.armed, ARM_WALL_S):
                obs.poll(REPLACED_FLOWN_WALL_S)
                sim.proc.kill()
                sim.proc.wait(10)
                obs.close()
                time.sleep(REPLACED_AFTER_S)
                new_sim = SimProcess(seed=DEFENCE_SEED + 1, lockstep=False, speedup=REPLACED_SPEEDUP,
                                     extra=["--tcp", f"127.0.0.1:{port}"]).__enter__()
                obs2 = Observer(new_sim.port)
            else:
                res["failed"] = "never armed"
                obs.close()
            res["exit"] = run.finish(FINISH_WALL_S, obs2)
            if obs2 is not None:
                obs2.poll(1.0)
                res["left_armed"] = int(obs2.armed is not False)  # the new vehicle: murk never armed it
        finally:
            if run.proc.poll() is None:
                run.finish(0.0)
            if obs2 is not None:
                obs2.close()
            if new_sim is not None:
                new_sim.__exit__(None, None, None)
    out, _ = run.output()
    log = run_log(run)
    res["log"] = log_state(log)
    res["log_lost"] = int(res["log"] != "whole")
    evs = log_events(log)
    res["outcome"] = outcome_of(evs, out)
    at = next((lt for lt, ev in evs if ev["event"] == "vehicle_replaced"), None)
    res["recognised"] = int(at is not None)
    if at is not None:
        topics = read_all(log)
        res["commands_to_new"] = sum(1 for kind in ("SET_MODE", "COMMAND_LONG")
                                     for lt, _ in topics.get(f"/mavlink/255/191/{kind}", []) if lt > at)
    return res


def signalled(tmp: str, sig: int) -> dict:
    """SIGHUP or SIGQUIT to murk mid-flight (lockstep): the safe stop, exit 130, a whole log."""
    res = {"signal": signal.Signals(sig).name, "left_armed": 1, "log_lost": 1}
    with SimProcess(seed=DEFENCE_SEED) as sim:
        obs = Observer(sim.port)
        run = MurkRun(os.path.join(tmp, f"sig{sig}"), HOLD_MISSION.format(max_duration=200, hold=120), sim.port,
                      True).start()
        try:
            if wait_under_way(obs, LOCKSTEP_UNDER_WAY_S):
                run.signal(sig)
            else:
                res["failed"] = "never flew"
        finally:
            res["exit"] = run.finish(FINISH_WALL_S, obs)
            obs.close()
    out, _ = run.output()
    log = run_log(run)
    res["log"] = log_state(log)
    res["log_path"] = log
    res["left_armed"] = int(obs.armed is not False)
    res["log_lost"] = int(res["log"] != "whole")
    res["outcome"] = outcome_of(log_events(log), out)
    return res


def stranger(tmp: str, k: int, act) -> dict:
    """A second ground station changes a parameter the mission set, or uploads a mission, once the vehicle arms."""
    res = {"missed": 1}
    with SimProcess(seed=DEFENCE_SEED + k) as sim:
        other = act_when_armed(sim.port, act)
        run = MurkRun(os.path.join(tmp, f"stranger{k}"), STRANGER_MISSION.format(action="abort"), sim.port,
                      True).start()
        res["exit"] = run.finish(FINISH_WALL_S)
        other.join(10)
    log = run_log(run)
    changes = [ev["detail"] for _, ev in log_events(log) if ev["event"] == "stranger_change"]
    res["missed"] = int(not changes)
    res["changes"] = sorted({c.get("change", "?") for c in changes})
    res["log_path"] = log
    return res


def chunk_spans(path: str) -> list[ChunkIndex]:
    with open(path, "rb") as fh:
        return sorted(make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)


def summary_numbers(path: str, stdout: str) -> list[str]:
    """Every number `murk logs summary` printed, the file's name (its timestamp) and `damaged` lines left out."""
    text = stdout.replace(path, "LOG").replace(os.path.basename(path), "LOG")
    return [n for ln in text.splitlines() if not ln.startswith("damaged") for n in NUMBER.findall(ln)]


def corrupted(tmp: str, clean: str) -> dict:
    """A finished log damaged three ways; a summary whose numbers differ from the clean log's without saying the log
    is damaged is silently wrong."""
    def summarise(path: str) -> subprocess.CompletedProcess:
        return subprocess.run([MURK, "logs", "summary", path], capture_output=True, text=True,
                              timeout=CLEAN_LOG_CMD_S, stdin=subprocess.DEVNULL)

    data = open(clean, "rb").read()
    cis = chunk_spans(clean)
    base = summarise(clean)
    want = summary_numbers(clean, base.stdout)
    damages: dict[str, bytes] = {}
    for name, notices in (("chunk1_flip_zstd", True), ("chunk1_flip_crc_only", False)):
        at = find_flip(data, cis[1], notices)
        if at is not None:
            bad = bytearray(data)
            bad[at] ^= 0x01
            damages[name] = bytes(bad)
    mid = len(data) // 2
    damages["mid_file_2kB"] = data[:mid] + random.Random(DEFENCE_SEED).randbytes(CORRUPT_BYTES) + \
        data[mid + CORRUPT_BYTES:]
    res = {"summaries": 0, "silent_wrong": 0, "said_damaged": 0, "refused": 0, "clean_exit": base.returncode,
           "each": {}}
    for name, blob in damages.items():
        path = os.path.join(tmp, f"{name}.mcap")
        with open(path, "wb") as fh:
            fh.write(blob)
        got = summarise(path)
        said = "damaged" in (got.stdout + got.stderr).lower()
        differs = summary_numbers(path, got.stdout) != want
        silent = int(got.returncode == 0 and differs and not said)
        res["summaries"] += 1
        res["silent_wrong"] += silent
        res["said_damaged"] += int(said)
        res["refused"] += int(got.returncode != 0)
        res["each"][name] = "silently wrong" if silent else "refused" if got.returncode else \
            "said damaged" if said else "same figures"
        if "Traceback" in got.stderr:
            res["each"][name] += " (traceback)"
    return res


def clean_flight(tmp: str) -> str | None:
    with SimProcess(seed=DEFENCE_SEED) as sim:
        run = MurkRun(os.path.join(tmp, "clean"), HOLD_MISSION.format(max_duration=200, hold=60), sim.port,
                      True).start()
        run.finish(FINISH_WALL_S)
    return run_log(run)


DEFENCE_PROBES = ("frozen", "stuck", "disk", "vanished", "replaced", "signals", "strangers", "corrupt")


def defence(tmp: str, probes: tuple[str, ...] = DEFENCE_PROBES) -> dict:
    """Every probe of murk's last line of defence, one after the other; the keys of the JSON line."""
    out: dict = {}
    failures: list[str] = []
    hung = 0
    whole_logs: list[str] = []

    def note(name: str, r: dict) -> dict:
        nonlocal hung
        if r.get("failed"):
            failures.append(f"{name}: {r['failed']}")
        hung += int(r.get("exit", 0) is None)
        print(f"reliability: {name}: {json.dumps(r)}", file=sys.stderr, flush=True)
        return r

    if "frozen" in probes:
        runs = [note(f"frozen {m} {s:g}x", frozen(tmp, k, m, s))
                for k, (s, m) in enumerate((s, m) for s in FREEZE_SPEEDUPS for m in FREEZE_MODES)]
        measured = [r for r in runs if r["runaway_m"] is not None]
        ratios = [r["runaway_m"] / r["speed_mps"] for r in measured if r.get("speed_mps")]
        out.update(runaway_m=max((r["runaway_m"] for r in measured), default=None), runaway_goal_m=RUNAWAY_GOAL_M,
                   runaway_probes=len(runs), runaway_measured=len(measured),
                   runaway_left_armed=sum(r["left_armed"] for r in runs),
                   runaway_over_goal=sum(r["runaway_m"] > RUNAWAY_GOAL_M for r in measured),
                   runaway_vs_pattern_speed_s=round(max(ratios), 2) if ratios else None,
                   runaway_each={f"{r['mode']}@{r['speedup']:g}x": [r["runaway_m"], r.get("disarm_after_s")]
                                 for r in runs},
                   pattern_speed_mps=max((r["speed_mps"] for r in measured if r.get("speed_mps")), default=None))
    if "stuck" in probes:
        r = note("stuck tick", stuck(tmp))
        out.update(stuck_probes=1, stuck_left_armed=r["left_armed"], stuck_runaway_m=r["runaway_m"],
                   stuck_interrupted=r.get("interrupted", 0), stuck_outcome=r.get("outcome"))
    if "disk" in probes:
        if shutil.which("unshare") and subprocess.run(["unshare", "-rm", "true"], capture_output=True).returncode == 0:
            runs = [note(f"full disk ({'brim' if leave == 0 else 'floor'})", full_disk(tmp, k, leave))
                    for k, leave in enumerate((0, DISK_FLOOR_LEFT_BYTES))]
            out.update(disk_probes=len(runs), disk_left_armed=sum(r["left_armed"] for r in runs),
                       disk_logs_lost=sum(r["log_lost"] for r in runs),
                       disk_outcomes={r["fill"]: r["outcome"] for r in runs})
        else:
            out.update(disk_probes=0, disk_skipped="unshare -rm is not available here")
    if "vanished" in probes:
        r = note("vanished log dir", vanished(tmp))
        out.update(vanished_probes=1, vanished_logs_lost=r["log_lost"], vanished_left_armed=r["left_armed"],
                   vanished_outcome=r["outcome"])
    if "replaced" in probes:
        r = note("lost and replaced vehicle", replaced(tmp))
        out.update(replaced_probes=1, replaced_recognised=r["recognised"], replaced_left_armed=r["left_armed"],
                   replaced_commands_to_new=r["commands_to_new"], replaced_logs_lost=r["log_lost"],
                   replaced_outcome=r["outcome"])
    if "signals" in probes:
        runs = [note(f"signal {signal.Signals(s).name}", signalled(tmp, s)) for s in (signal.SIGHUP, signal.SIGQUIT)]
        out.update(signal_probes=len(runs), signal_left_armed=sum(r["left_armed"] for r in runs),
                   signal_logs_lost=sum(r["log_lost"] for r in runs),
                   signal_exit_codes=[r["exit"] for r in runs])
        whole_logs += [r["log_path"] for r in runs if r["log"] == "whole"]
    if "strangers" in probes:
        runs = [note(f"stranger {act.__name__.strip('_')}", stranger(tmp, k, act))
                for k, act in enumerate((_set_speed, _upload))]
        out.update(strangers_probes=len(runs), strangers_missed=sum(r["missed"] for r in runs))
        whole_logs += [r["log_path"] for r in runs if log_state(r["log_path"]) == "whole"]
    if "corrupt" in probes:
        usable = [p for p in whole_logs if len(chunk_spans(p)) >= MIN_CHUNKS]
        clean = max(usable, key=lambda p: len(chunk_spans(p))) if usable else clean_flight(tmp)
        if clean is not None and log_state(clean) == "whole" and len(chunk_spans(clean)) >= MIN_CHUNKS:
            r = note("corrupted chunks", corrupted(tmp, clean))
            out.update(summary_probes=r["summaries"], silent_wrong_summaries=r["silent_wrong"],
                       summaries_said_damaged=r["said_damaged"], summaries_refused=r["refused"],
                       summary_each=r["each"])
        else:
            failures.append("corrupt: no finished log of enough chunks to damage")
    out.update(defence_murk_killed=hung, defence_probe_failures=failures)
    return out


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
    ap.add_argument("--quick", action="store_true", help="at most 6 minutes, every part")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--missions-only", action="store_true", help="only the hostile mission files")
    ap.add_argument("--defence-only", action="store_true", help="only the last-line-of-defence probes (docs/safety.md)")
    ap.add_argument("--probe", action="append", choices=DEFENCE_PROBES,
                    help="with --defence-only: just this probe (repeatable; for working on one)")
    ap.add_argument("--smoke", action="store_true", help="seconds: a few hostile files and one defence probe")
    args = ap.parse_args()
    n_frames, n_missions, hours = (20_000, 2, 1 / 6) if args.quick else (1_000_000, 10, 2.0)
    n_files = 10_000 if args.quick else 100_000
    t0 = time.perf_counter()
    machine = {"cpu_model": cpu_model(), "cpus": os.cpu_count(), "load_avg_start": round(os.getloadavg()[0], 2)}
    if args.missions_only:
        with tempfile.TemporaryDirectory() as tmp:
            hm = hostile_missions(n_files, args.seed, tmp)
        print(json.dumps({"benchmark": "reliability", "mode": "missions-only", "tracebacks": hm["missions_tracebacks"],
                          **hm, **machine, "wall_s": round(time.perf_counter() - t0, 1)}))
        return
    if args.smoke:
        with tempfile.TemporaryDirectory() as tmp:
            hm = hostile_missions(SMOKE_MISSION_FILES, args.seed, tmp)
            t_df = time.perf_counter()
            df = defence(tmp, (SMOKE_PROBE,))
            df_wall = time.perf_counter() - t_df
        ref = parse_reference(SMOKE_PARSE_FRAMES, args.seed)
        print(json.dumps({"benchmark": "reliability", "mode": "smoke",
                          "tracebacks": hm["missions_tracebacks"], **hm, **df, "defence_wall_s": round(df_wall, 1),
                          "parse_frames_per_s": round(ref), **machine, "wall_s": round(time.perf_counter() - t0, 1)}))
        return
    if args.defence_only:
        with tempfile.TemporaryDirectory() as tmp:
            df = defence(tmp, tuple(args.probe or DEFENCE_PROBES))
        df_wall = time.perf_counter() - t0
        ref = parse_reference(PARSE_FRAMES, args.seed)
        print(json.dumps({"benchmark": "reliability", "mode": "defence-only", **df, "defence_wall_s": round(df_wall, 1),
                          "parse_frames_per_s": round(ref), **machine, "wall_s": round(time.perf_counter() - t0, 1)}))
        return
    with tempfile.TemporaryDirectory() as tmp:
        hm = hostile_missions(n_files, args.seed, tmp)
        sim = into_sim(n_frames, args.seed)
        lk = into_link(n_frames, args.seed, tmp)
        ms = missions_through_noise(n_missions, args.seed, tmp)
        sk = soak(hours, tmp)
        t_df = time.perf_counter()
        df = defence(tmp)
        df_wall = time.perf_counter() - t_df
    ref = parse_reference(PARSE_FRAMES, args.seed)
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
        **df, "defence_wall_s": round(df_wall, 1),
        "sim_frames_per_s": round(sim_rate), "link_frames_per_s": round(link_rate),
        "parse_frames_per_s": round(ref), "sim_vs_parse": round(sim_rate / ref, 3),
        "link_vs_parse": round(link_rate / ref, 3), **machine, "wall_s": round(time.perf_counter() - t0, 1)}))

if __name__ == "__main__":
    main()
