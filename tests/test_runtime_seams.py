"""The runtime seams: Ctrl-C runs the same safe stop at the tick rate (bounded CPU), a failing keepalive is
loud, a task kind registered in one place flies, and validating a mission imports no learner."""

from __future__ import annotations

import glob
import os
import signal
import subprocess
import sys
import time

import psutil
import pytest
from harness import MURK
from logread import events, read_all

from autonomy.keepalive import Keepalive
from autonomy.link import Link
from autonomy.run import RunOptions, run_mission
from autonomy.tasks import registry
from autonomy.tasks.api import Command, Task
from autonomy.tasks.registry import NUM, Option, TaskKind, positive

ROOT = os.path.dirname(os.path.dirname(__file__))


@pytest.mark.serial
def test_sigint_mid_mission_stops_safely_at_the_tick_rate(tmp_path):
    proc = subprocess.Popen([MURK, "run", os.path.join(ROOT, "missions", "demo.yaml"), "--speedup", "2",
                             "--log-dir", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    me = psutil.Process(proc.pid)
    for line in proc.stdout:  # progress lines come every 10 ticks once the first task flies
        if "task 1/5 goto" in line:
            break
    cpu_fly, wall_fly = sum(me.cpu_times()[:2]), time.monotonic()
    time.sleep(4.0)  # diving
    assert proc.poll() is None, f"the run ended before the signal: {proc.stderr.read()}"
    cpu0, wall0 = sum(me.cpu_times()[:2]), time.monotonic()
    flying = (cpu0 - cpu_fly) / (wall0 - wall_fly)  # what flying costs (receive, filter, recorder threads)
    proc.send_signal(signal.SIGINT)
    for line in proc.stdout:  # no progress line comes during the safe stop: the next one is the outcome, printed
        if "interrupted by SIGINT" in line:  # once the vehicle is disarmed and the log closed
            break
    cpu1, wall1 = sum(me.cpu_times()[:2]), time.monotonic()  # the stop itself, not the interpreter's exit
    proc.wait(60)
    stop_wall = wall1 - wall0
    assert proc.returncode == 130, proc.stderr.read()
    assert stop_wall > 1.0  # it did wait for the vehicle to come up
    # not spinning through the surfacing wait: a loop that never sleeps adds a whole core to what flying costs
    assert (cpu1 - cpu0) / stop_wall < flying + 0.5, (cpu1 - cpu0, stop_wall, flying)
    topics = read_all(glob.glob(str(tmp_path / "*.mcap"))[0])
    ev = events(topics)
    assert ev[-3:] == ["finish", "disarmed", "finished"]
    finish = [d for _, d in topics["/mission/events"] if d["event"] == "finish"][0]
    assert finish["detail"]["action"] == "surface"
    finished = [d for _, d in topics["/mission/events"] if d["event"] == "finished"][0]["detail"]
    assert finished["outcome"] == "aborted: interrupted by SIGINT"
    mc = topics["/mavlink/255/191/MANUAL_CONTROL"][-1][1]
    assert (mc["x"], mc["y"], mc["z"], mc["r"]) == (0, 0, 500, 0)
    depths = [d["murk"]["state_ned"][2] for _, d in topics["/nav/estimate"]]
    assert max(depths) > 1.0 and depths[-1] < 0.3  # it had dived, and surfaced before disarming


@pytest.mark.serial
def test_a_failing_keepalive_is_logged_and_the_mission_goes_on(tmp_path, monkeypatch):
    real = Keepalive.tick  # the schedule's send: the keepalive process's (forked after the patch) and the thread's
    calls = [0]

    def flaky(self, *args, **kw):
        calls[0] += 1
        if calls[0] % 7 == 0:
            raise OSError("injected: the socket refused a write")
        real(self, *args, **kw)

    monkeypatch.setattr(Keepalive, "tick", flaky)
    m = tmp_path / "m.yaml"
    m.write_text("name: flaky\nsafety: {geofence: {radius: 50}}\ntasks:\n  - {kind: hold, duration: 5, depth: 1}\n")
    res = run_mission(RunOptions(mission=str(m), speedup=5.0, log_dir=str(tmp_path / "logs"), quiet=True),
                      out=lambda s: None, err=lambda s: None)
    topics = read_all(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])
    assert res.code == 0, res.outcome
    finished = [d for _, d in topics["/mission/events"] if d["event"] == "finished"][0]["detail"]
    assert finished["link"]["keepalive_errors"] >= 3
    assert any("sending heartbeat / MANUAL_CONTROL: OSError: injected" in d["message"] for _, d in topics["/log"])


class Dip(Task):
    """A test-only task: GUIDED down to a depth and back to 1 m, done when both were reached."""

    kind = "dip"

    def start(self, obs):
        super().start(obs)
        self.phase = "down"

    def tick(self, obs):
        target = self.options["depth"] if self.phase == "down" else 1.0
        if abs(obs.position[2] - target) < 0.4:
            if self.phase == "up":
                self.done = True
            self.phase = "up"
        return Command(mode="GUIDED", position=(0.0, 0.0, target), info={"phase": self.phase})


def test_a_task_kind_registered_in_one_place_validates_and_flies(tmp_path, monkeypatch):
    monkeypatch.setitem(registry._KINDS, "dip", TaskKind("dip", f"{__name__}:Dip", "down and up again", options=(
        Option("depth", NUM, 3.0, unit="m", check=positive),)))
    m = tmp_path / "m.yaml"
    m.write_text("name: dip\nsafety: {geofence: {radius: 50}}\ntasks:\n  - {kind: dip, depth: 2.5}\n")
    res = run_mission(RunOptions(mission=str(m), lockstep=True, log_dir=str(tmp_path / "logs"), quiet=True),
                      out=lambda s: None, err=lambda s: None)
    assert res.code == 0, res.outcome
    topics = read_all(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])
    phases = [d["info"]["phase"] for _, d in topics["/tasks/dip/step"]]
    assert "down" in phases and "up" in phases
    assert max(d["murk"]["state_ned"][2] for _, d in topics["/nav/estimate"]) > 2.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: dip\ntasks:\n  - {kind: dip, depth: -1}\n")
    proc = run_mission(RunOptions(mission=str(bad), lockstep=True, log_dir=str(tmp_path / "logs2"), quiet=True),
                       out=lambda s: None, err=lambda s: None)
    assert proc.code == 2 and "tasks[0].depth: must be > 0" in proc.outcome


def test_validating_a_mission_imports_neither_torch_nor_scipy():
    missions = [os.path.join(ROOT, "missions", f) for f in ("demo.yaml", "rings.yaml", "hetero_goal.yaml")]
    code = ("import sys; from autonomy.mission import load_mission; "
            f"[load_mission(m) for m in {missions!r}]; print('torch' in sys.modules, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["False", "False"], out.stderr


def test_no_code_outside_the_time_module_asks_for_the_time_mode():
    """Option parsing (cli, run) and the simulator launch may name lockstep; no other code reads the time mode, by
    flag, isinstance or name (Link's default clock for a real vehicle is a FreeTime it never asks about). Choosing
    the mode for a run, as `murk run --lockstep` does, is option setting: `RunOptions(lockstep=...)` anywhere (the
    vehicle experiments fly lockstep runs)."""
    import ast

    allowed = {"autonomy/vehicle_time.py", "autonomy/cli.py", "autonomy/run.py"}
    offenders = []
    for path in glob.glob(os.path.join(ROOT, "autonomy", "**", "*.py"), recursive=True):
        rel = os.path.relpath(path, ROOT)
        if rel in allowed:
            continue
        tree = ast.parse(open(path).read())
        chosen = {id(k) for call in ast.walk(tree) if isinstance(call, ast.Call)
                  and getattr(call.func, "id", "") == "RunOptions" for k in call.keywords}
        for node in ast.walk(tree):
            if id(node) in chosen:
                continue
            named = (node.attr if isinstance(node, ast.Attribute) else node.id if isinstance(node, ast.Name)
                     else node.arg if isinstance(node, ast.arg | ast.keyword) else None)
            if named in ("lockstep", "LockstepTime") or (
                    isinstance(node, ast.Call) and getattr(node.func, "id", "") == "isinstance"
                    and any(getattr(a, "id", "") in ("FreeTime", "LockstepTime", "VehicleTime") for a in node.args)):
                offenders.append(f"{rel}:{node.lineno}")
    assert not offenders, offenders


def test_a_free_clock_maps_a_past_wall_instant_from_its_newest_stamp(monkeypatch):
    """FreeTime.at_wall: what the keepalive process's frames are logged at. A vehicle at 20x whose stamps came
    0.05 wall s apart: a frame sent 0.02 wall s after the newest stamp is at that stamp + 0.4 vehicle s, and a
    mapping never runs ahead of now()."""
    from autonomy.vehicle_time import FreeTime

    wall = [100.0]
    monkeypatch.setattr(time, "monotonic", lambda: wall[0])
    clock = FreeTime()
    clock.speedup = 20.0
    for k in range(40):  # 2 wall s of stamps, 1 vehicle s apart: the measured rate is 20
        wall[0] = 100.0 + 0.05 * k
        clock.observe(10.0 + k, "SYSTEM_TIME")
    newest_wall = wall[0]
    wall[0] = newest_wall + 0.03
    assert abs(clock.at_wall(newest_wall + 0.02) - (49.0 + 0.4)) < 1e-9
    assert clock.at_wall(newest_wall + 1.0) == clock.now()  # not ahead of the clock itself


def test_the_keepalive_paces_the_sticks_for_the_stated_speedup_as_soon_as_the_link_reads_it(monkeypatch):
    """The keepalive process is forked before the link knows the vehicle's speed-up (SIM_SPEEDUP is read at the
    end of Link.start), so it first paces MANUAL_CONTROL at 1x: one frame every 0.25 wall s, 5 vehicle s at 20x.
    The new speed-up reaches it at once, not at its next periodic clock push (0.2 wall s later, when a demo at 20x
    had armed into a 4.3 s gap): with the periodic push held off, every gap between the frames it sends after
    start() returns stays under half of FS_PILOT_TIMEOUT (3 s), the bound of tests/test_keepalive_load.py."""
    from simclient import SimProcess

    from autonomy import keepalive_process
    from autonomy.vehicle_time import FreeTime

    speedup = 20.0
    monkeypatch.setattr(keepalive_process, "CLOCK_PUSH_WALL_S", 60.0)  # only a change of speed-up re-anchors the child
    with SimProcess(lockstep=False, speedup=speedup) as sim:
        link = Link(f"tcp:127.0.0.1:{sim.port}", clock=FreeTime(), connect_timeout=10)
        sent: list[float] = []
        link.listeners.append(lambda rec, d: sent.append(rec.wall_time)
                              if d == "out" and rec.msg.get_type() == "MANUAL_CONTROL" else None)
        try:
            link.start()
            started = time.time()
            assert link.keepalive_process is not None
            time.sleep(0.6)
        finally:
            link.close()
    after = [started] + [t for t in sent if t >= started]
    gaps = [b - a for a, b in zip(after, after[1:], strict=False)]
    assert len(gaps) > 10, gaps  # 0.6 wall s at 20x: ~48 frames
    assert max(gaps) * speedup < 1.5, f"largest gap {max(gaps) * speedup:.2f} vehicle s"
