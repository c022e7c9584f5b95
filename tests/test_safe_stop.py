"""The safe stop always disarms: an exception inside each step of the finish (a task's close, the SURFACE
command, the surfacing wait, the disarm, the final event) is logged and the next step still runs; a dead receive
thread is noticed by the watchdog. The executor runs in this process (so the tests can break its parts) against
the embedded lockstep simulator, or a free-running one for the dead thread."""

from __future__ import annotations

import glob
import threading

import pytest
from logread import events, read_all
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

from autonomy import executor as executor_mod
from autonomy.link import Link, LinkError
from autonomy.run import RunOptions, run_mission
from autonomy.tasks.basic import Hold

MISSION = """
name: safestop
safety: {geofence: {radius: 60}, max_depth: 10, max_duration: 400}
tasks:
  - {kind: goto, n: 4, e: 0, depth: 2, tolerance: 1.5, timeout: 120}
  - {kind: hold, duration: 3}
"""


def fly(tmp_path, connect: str | None = None, lockstep: bool = True):
    m = tmp_path / "m.yaml"
    m.write_text(MISSION)
    said: list[str] = []
    res = run_mission(RunOptions(mission=str(m), connect=connect, lockstep=lockstep, log_dir=str(tmp_path / "logs"),
                                 quiet=True), out=said.append, err=said.append)
    log = glob.glob(str(tmp_path / "logs" / "*.mcap"))[0]
    with open(log, "rb") as fh:
        assert make_reader(fh).get_summary() is not None  # the log is whole
    return res, read_all(log), said


def last_vehicle_heartbeat_disarmed(topics) -> bool:
    hb = topics["/mavlink/1/1/HEARTBEAT"][-1][1]
    return not hb["base_mode"] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def logged(topics, text: str) -> bool:
    return any(text in d["message"] for _, d in topics.get("/log", []))


def test_a_clean_finish_surfaces_and_disarms(tmp_path):
    res, topics, _ = fly(tmp_path)
    assert res.code == 0 and last_vehicle_heartbeat_disarmed(topics)
    ev = events(topics)
    assert ev[-3:] == ["finish", "disarmed", "finished"]


def _raise(*_a, **_k):
    raise RuntimeError("injected")


@pytest.mark.parametrize("step", ["task close", "surface", "surfacing wait", "disarm", "final event"])
def test_an_exception_in_a_finish_step_still_disarms(tmp_path, monkeypatch, step):
    if step == "task close":
        monkeypatch.setattr(Hold, "close", _raise)
    elif step == "surface":
        real = Link.set_mode

        def set_mode(self, name, timeout=5.0):
            if name == "SURFACE":
                raise LinkError("injected: mode change to SURFACE refused")
            return real(self, name, timeout)

        monkeypatch.setattr(Link, "set_mode", set_mode)
    elif step == "surfacing wait":
        real_tick = executor_mod.Executor.next_tick

        def next_tick(self, due):
            if self._finishing:
                raise RuntimeError("injected")
            return real_tick(self, due)

        monkeypatch.setattr(executor_mod.Executor, "next_tick", next_tick)
    elif step == "disarm":
        real_disarm = Link.disarm

        def disarm(self, force=False, timeout=5.0):
            if not force:
                raise LinkError("injected: no COMMAND_ACK")
            return real_disarm(self, force, timeout)

        monkeypatch.setattr(Link, "disarm", disarm)
    else:
        monkeypatch.setattr(executor_mod.Executor, "_final_event", _raise)
    res, topics, _ = fly(tmp_path)
    assert last_vehicle_heartbeat_disarmed(topics), step
    assert logged(topics, "finish: ") and logged(topics, "injected"), step
    ev = events(topics)
    assert "disarmed" in ev
    if step != "final event":
        assert ev[-1] == "finished"


class ThreadDeath(BaseException):
    """What kills a thread outright (no `except Exception` stops it): the watchdog's business."""


@pytest.mark.slow
@pytest.mark.serial
@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_dead_receive_thread_is_noticed_and_the_vehicle_is_disarmed(tmp_path, monkeypatch):
    real = Link._on_message
    armed_seen = threading.Event()

    def on_message(self, msg):
        if armed_seen.is_set() and msg.get_type() == "ATTITUDE" and self.clock.now() > self._armed_at + 3.0:
            raise ThreadDeath()
        real(self, msg)
        if self.armed and not armed_seen.is_set():
            self._armed_at = self.clock.now()
            armed_seen.set()

    monkeypatch.setattr(Link, "_on_message", on_message)
    with SimProcess(seed=3, lockstep=False, speedup=4.0) as sim:
        res, topics, said = fly(tmp_path, connect=f"tcp:127.0.0.1:{sim.port}", lockstep=False)
        monkeypatch.setattr(Link, "_on_message", real)
        c = Client(sim.port)
        hb = c.wait_for(lambda m: m.get_type() == "HEARTBEAT", timeout=5)
        c.close()
    assert res.code == 1 and "link thread murk-link-rx died" in res.outcome, res.outcome
    assert hb is not None and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert "disarm_unconfirmed" in events(topics) and events(topics)[-1] == "finished"  # deaf: sent, not seen
