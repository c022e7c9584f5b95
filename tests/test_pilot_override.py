"""A pilot at another ground station (QGroundControl, 255/190) on the same link, in lockstep: a neutral stream does
not pause the task; sticks outside the deadband do, murk sends no MANUAL_CONTROL of its own until the pilot's
sticks have been neutral for safety.pilot_override.hold, then the task resumes; an override that never ends ends the
mission as safety.pilot_override.action says (here: yield, the vehicle left armed to the pilot)."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from fakevehicle import packed
from harness import murk_run
from logread import read_all
from mavhub import MavHub
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import SimProcess

from autonomy.executor import TICK_S
from autonomy.vehicle_time import LOCKSTEP_SUB_STEP_MS

pytestmark = pytest.mark.slow

NEUTRAL = (0, 0, 500, 0)
PUSH = (300, 0, 500, 0)
PILOT_HZ = 10  # of vehicle time
HOLD = 3.0


class Pilot:
    """Streams MANUAL_CONTROL at PILOT_HZ of vehicle time (read from the vehicle's time_boot_ms on the link):
    `sticks(t, t_armed)` says which, in vehicle seconds (t_armed: when the vehicle's heartbeat first said armed)."""

    def __init__(self, port: int, sticks):
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.sticks = sticks
        self.t_armed: float | None = None
        self.sent: list[tuple[float, tuple]] = []
        self.bytes_in = 0  # what it has read and answered
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        next_t, t = 0.0, -1.0
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            msgs = self.parser.parse_buffer(data) or []
            for m in msgs:
                if m.get_srcSystem() != 1:
                    continue
                t = max(t, getattr(m, "time_boot_ms", 0) / 1000.0)
                if (m.get_type() == "HEARTBEAT" and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                        and self.t_armed is None):
                    self.t_armed = t
            while t >= next_t:
                axes = self.sticks(next_t, self.t_armed)
                self.sock.sendall(packed(mavlink.MAVLink_manual_control_message(1, *axes, 0), self.mav))
                self.sent.append((next_t, axes))
                next_t += 1.0 / PILOT_HZ
            self.bytes_in += len(data)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


def fly_with_pilot(tmp_path, mission: str, sticks):
    """murk run in lockstep through a shared link with the pilot on it: (run, events (t, name, detail), murk's own
    MANUAL_CONTROL vehicle times, the pilot)."""
    m = tmp_path / "m.yaml"
    m.write_text(mission)
    box = {}

    def pilot_keeps_up(msg) -> None:
        """murk's lockstep step waits until the pilot has read everything the vehicle sent and its answers are on
        their way: the pilot streams at PILOT_HZ of vehicle time however fast murk steps."""
        if msg.get_type() != "COMMAND_LONG" or msg.command != mavlink.MAV_CMD_USER_1 or "pilot" not in box:
            return
        pilot, sock = box["pilot"], box.get("sock")
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            if sock is None:
                sock = box["sock"] = next((c for c in list(hub.sent_to) if hub.frames_from.get(c, 0) and
                                           c.getpeername()[1] == pilot.sock.getsockname()[1]), None)
            if sock is not None and pilot.bytes_in >= hub.sent_to[sock] and hub.frames_from[sock] >= len(pilot.sent):
                return
            time.sleep(0.001)

    with SimProcess(seed=3) as sim:
        hub = MavHub(sim.port, gate=pilot_keeps_up)
        pilot = box["pilot"] = Pilot(hub.port, sticks)
        try:
            proc, log = murk_run(m, tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{hub.port}", "--lockstep",
                                 timeout=300)
        finally:
            pilot.close()
            hub.close()
    assert log is not None, proc.stdout + proc.stderr
    topics = read_all(log)
    evs = [(d["t"], d["event"], d["detail"]) for _, d in topics["/mission/events"]]
    zero = topics["/mission/events"][0][0] - topics["/mission/events"][0][1]["t"]  # log time - vehicle time
    ours = [lt - zero for lt, _ in topics.get("/mavlink/255/191/MANUAL_CONTROL", [])]
    return proc, evs, ours, pilot


def when(evs, name) -> list[float]:
    return [t for t, e, _ in evs if e == name]


def test_neutral_sticks_do_not_pause_and_a_pilot_pauses_until_the_hold(tmp_path):
    mission = f"""
name: pilot
safety: {{max_duration: 200, pilot_override: {{hold: {HOLD}, timeout: 60}}}}
tasks:
  - {{kind: hold, duration: 30}}
"""

    def sticks(t, t_armed):  # neutral (QGroundControl at rest) but for 5 s, 5 s after arming
        return PUSH if t_armed is not None and t_armed + 5 <= t < t_armed + 10 else NEUTRAL

    proc, evs, ours, pilot = fly_with_pilot(tmp_path, mission, sticks)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    names = [e for _, e, _ in evs]
    assert names.count("pilot_override") == 1 and names.count("pilot_released") == 1, names
    (t_on,), (t_logged,) = when(evs, "pilot_override"), when(evs, "pilot_released")
    t_off = next(d for _, e, d in evs if e == "pilot_released")["released_at"]  # when the link gave murk the sticks
    assert t_off <= t_logged <= t_off + TICK_S + 0.01  # the executor's next tick logs it
    pushes = [t for t, axes in pilot.sent if axes == PUSH]
    neutral_before = [t for t, axes in pilot.sent if axes == NEUTRAL and t < pushes[0]]
    assert len(neutral_before) >= 4 * PILOT_HZ and min(when(evs, "task_start")) < pushes[0]  # streamed, no pause
    # murk stamps a pilot's frame with its clock, the last acknowledged step: the pilot, which reads the vehicle's
    # stamps as they come, may be up to one step ahead of it
    step_s = LOCKSTEP_SUB_STEP_MS / 1000.0
    assert pushes[0] - step_s <= t_on <= pushes[0] + 2 and t_off >= pushes[-1] + HOLD - step_s
    assert t_off <= pushes[-1] + HOLD + 2
    during = [t for t in ours if t_on + 0.5 < t < t_off - 0.5]
    assert during == [], during[:5]  # murk's own sticks stop while the pilot has them
    assert any(t > t_off for t in ours) and any(t < t_on for t in ours)


def test_an_override_that_never_ends_ends_the_mission_as_it_says(tmp_path):
    mission = """
name: pilot
safety: {max_duration: 300, pilot_override: {hold: 3, timeout: 10, action: yield}}
tasks:
  - {kind: hold, duration: 120}
"""

    def sticks(t, t_armed):
        return PUSH if t_armed is not None and t >= t_armed + 3 else NEUTRAL

    proc, evs, ours, pilot = fly_with_pilot(tmp_path, mission, sticks)
    assert proc.returncode == 1
    assert "murk run: yielded: pilot override for more than 10 s: the vehicle is left to the pilot" in proc.stderr
    (t_on,), (t_out,) = when(evs, "pilot_override"), when(evs, "pilot_override_timeout")
    assert 10 <= t_out - t_on <= 12
    names = [e for _, e, _ in evs]
    assert names[-2:] == ["finish", "finished"] and evs[-2][2] == {"action": "yield"}
    assert "disarmed" not in names and not [t for t in ours if t_on + 0.5 < t]
