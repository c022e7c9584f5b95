"""Losing the vehicle ends cleanly. The TCP connection dropping (the simulator killed) is
survived by the receive thread, which reopens it on its own schedule (autonomy/link.py ReconnectingTcp); close()
never raises; safety.link_loss.timeout decides when to abort, with a sentence for the reason; a vehicle that
answers on the same port afterwards (a new process: its boot time went back) is recognised as one murk never armed
and is not claimed disarmed. The Link tests run against a scripted fake vehicle over loopback; the runs go through
`murk run` against a free-running simulator process, killed mid-flight."""

from __future__ import annotations

import contextlib
import glob
import socket
import subprocess
import threading
import time

import pytest
from harness import MURK
from logread import events, read_all
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

from autonomy.link import RECONNECT_MAX_WAIT_S, Link

SUBMARINE, QUADROTOR = mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_TYPE_QUADROTOR
ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
HEARTBEAT_EVERY_S = 0.2  # the fake vehicle's heartbeat and SYSTEM_TIME period, wall s
WAIT_S = 10.0  # wall s any one thing the tests wait for may take


class FakeVehicle:
    """A TCP server on `port` (0: any) that answers one link as an autopilot: heartbeats and SYSTEM_TIME every
    HEARTBEAT_EVERY_S (its boot time `boot_s` at start, running on in wall time), arming on request, and a record
    of what it received. close() drops the connection and stops listening, as a killed process does."""

    def __init__(self, port: int = 0, boot_s: float = 100.0, mav_type: int = SUBMARINE, armed: bool = False):
        self.ls = socket.socket()
        self.ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.ls.bind(("127.0.0.1", port))
        self.ls.listen(1)
        self.port = self.ls.getsockname()[1]
        self.boot_s, self.started = boot_s, time.monotonic()
        self.mav_type, self.armed = mav_type, armed
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.received: list[mavlink.MAVLink_message] = []
        self.conn: socket.socket | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        threading.Thread(target=self._serve, daemon=True).start()

    def send(self, msg) -> None:
        with self._lock:
            buf = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
            if self.conn is not None:
                self.conn.sendall(buf)

    def _serve(self) -> None:
        try:
            self.conn, _ = self.ls.accept()
        except OSError:  # closed before anyone connected
            return
        threading.Thread(target=self._talk, daemon=True).start()
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        while not self._stop.is_set():
            try:
                data = self.conn.recv(4096)
            except OSError:
                return
            if not data:
                return
            for m in parser.parse_buffer(data) or []:
                self.received.append(m)
                if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                    self.armed = m.param1 == 1
                    self.send(mavlink.MAVLink_command_ack_message(m.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0,
                                                                  m.get_srcSystem(), m.get_srcComponent()))
                    self._heartbeat()
                elif m.get_type() == "PARAM_REQUEST_READ":
                    self.send(mavlink.MAVLink_param_value_message(m.param_id.encode(), 1.0, 9, 1, 0))

    def _heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(self.mav_type, ARDUPILOT, ARMED if self.armed else
                                                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 19, 4, 3))

    def _talk(self) -> None:
        while not self._stop.is_set():
            try:
                self._heartbeat()
                boot_ms = int((self.boot_s + time.monotonic() - self.started) * 1000)
                self.send(mavlink.MAVLink_system_time_message(0, boot_ms))
                self.send(mavlink.MAVLink_attitude_message(boot_ms, 0, 0, 0, 0, 0, 0))
            except OSError:
                return
            time.sleep(HEARTBEAT_EVERY_S)

    def sent_by_murk(self, kind: str) -> int:
        return sum(1 for m in self.received if m.get_type() == kind and (m.get_srcSystem(), m.get_srcComponent())
                   == (255, 191))

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            conn, self.conn = self.conn, None
        if conn is not None:
            with contextlib.suppress(OSError):  # the link may have closed its end first
                conn.shutdown(socket.SHUT_RDWR)  # the FIN now: close() alone waits for the thread blocked in recv()
            conn.close()
        # shut down, not only closed: murk's keepalive process, forked from this process, holds a copy of the
        # listening socket that would otherwise go on accepting (a real vehicle is another process)
        with contextlib.suppress(OSError):  # never listened to the end (nothing connected)
            self.ls.shutdown(socket.SHUT_RDWR)
        self.ls.close()


def wait_until(pred, what: str, timeout: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout:g} s")
        time.sleep(0.05)


def connected_link(vehicle: FakeVehicle) -> Link:
    link = Link(f"tcp:127.0.0.1:{vehicle.port}", connect_timeout=5.0)
    link.start(heartbeat_timeout=5.0)
    return link


def test_close_after_the_connection_died_does_not_raise_and_the_receiver_lives(tmp_path):
    vehicle = FakeVehicle()
    link = connected_link(vehicle)
    try:
        wait_until(lambda: link.latest.get("SYSTEM_TIME") is not None, "the fake vehicle's SYSTEM_TIME")
        vehicle.close()  # the vehicle is gone and nothing listens on its port: every reopen is refused
        wait_until(lambda: link.stats.reconnect_failures >= 2, "two refused reconnect tries")
        assert link.dead_threads() == [] and link.stats.connection_drops == 1 and link.stats.reconnects == 0
        troubles = [t for t in link.troubles if "connection" in t.what]
        assert any("dropped (EOF" in t.error for t in troubles)
        assert any(t.error.startswith("ConnectionRefusedError") for t in troubles)
        link.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # no socket: dropped and counted, no error
        assert link.conn.writes_dropped >= 1
    finally:
        t0 = time.monotonic()
        link.close()  # pymavlink's own close() raised AttributeError here (its port was None)
        closed_in = time.monotonic() - t0
    assert closed_in < 2 * RECONNECT_MAX_WAIT_S
    link.close()  # twice: still nothing raised


@pytest.mark.parametrize("after", ["the same vehicle", "a rebooted vehicle", "another vehicle type"])
def test_a_reopened_connection_is_checked_for_whose_vehicle_answers(after):
    """The same port answers again after a drop: the link reopens the connection, the keepalive process is handed
    the new socket (heartbeats and sticks reach the new peer), and what answers is judged: the same vehicle (its
    boot time runs on) is no change; a boot time gone back, or another type, is a new vehicle."""
    first = FakeVehicle(boot_s=100.0)
    link = connected_link(first)
    second = None
    try:
        link.arm()
        assert link.armed_by_murk and link.keepalive_process is not None
        boot_then = 100.0 + time.monotonic() - first.started
        first.close()
        wait_until(lambda: link.stats.connection_drops == 1, "the drop noticed")
        time.sleep(0.5)  # a gap, as a restarting vehicle leaves one
        same = after == "the same vehicle"
        second = FakeVehicle(first.port, boot_s=boot_then + 0.5 if same else 2.0,
                             mav_type=QUADROTOR if after == "another vehicle type" else SUBMARINE, armed=same)
        wait_until(lambda: link.stats.reconnects == 1, "the connection reopened")
        wait_until(lambda: second.sent_by_murk("HEARTBEAT") >= 2 and second.sent_by_murk("MANUAL_CONTROL") >= 4,
                   "murk's heartbeats and sticks on the new connection")
        assert link.keepalive_process.alive  # the process sends them (the thread would only once it had died)
        wait_until(lambda: not link.checking_vehicle, "the new connection's SYSTEM_TIME and heartbeat")
        change = link.vehicle_change
        assert change is not None and "reconnected" in change.evidence
        if same:
            assert not change.new_vehicle and set(change.evidence) == {"reconnected"}, change.evidence
        else:
            assert change.new_vehicle and "disarmed" in change.evidence, change.evidence
            assert ("boot" if after == "a rebooted vehicle" else "identity") in change.evidence, change.evidence
        assert link.dead_threads() == []
    finally:
        link.close()
        first.close()
        if second is not None:
            second.close()


MISSION = """
name: vehicle_lost
safety: {geofence: {radius: 60}, max_depth: 10, max_duration: 600, link_loss: {action: continue, timeout: TIMEOUT}}
tasks:
  - {kind: hold, duration: 300}
"""
SPEEDUP = 4.0  # the simulator's (vehicle s per wall s)
FLOWN_WALL_S = 1.0  # wall s flown after the vehicle reports armed before the simulator is killed
RESTART_AFTER_S = 3.0  # wall s from the kill to the new simulator on the same port
RUN_WALL_S = 240.0  # wall s the whole `murk run` may take


def _fly_and_lose(tmp_path, timeout_s: float, restart: bool):
    """`murk run` against a free-running simulator, killed (SIGKILL) once the vehicle has flown armed for a moment;
    with `restart`, a new simulator process on the same port RESTART_AFTER_S later. Returns the finished process,
    its stderr, and the log read back (its summary checked: the log was finished)."""
    m = tmp_path / "m.yaml"
    m.write_text(MISSION.replace("TIMEOUT", f"{timeout_s:g}"))
    new_sim = None
    with SimProcess(seed=5, lockstep=False, speedup=SPEEDUP) as sim:
        port = sim.port
        proc = subprocess.Popen([MURK, "run", str(m), "--connect", f"tcp:127.0.0.1:{port}", "--log-dir",
                                 str(tmp_path / "logs"), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        try:
            watcher = Client(port, sysid=250)  # a silent ground station that only listens
            armed = watcher.wait_for(lambda msg: msg.get_type() == "HEARTBEAT" and msg.base_mode & ARMED == ARMED,
                                     timeout=120)
            watcher.close()
            assert armed is not None, "the vehicle never armed"
            time.sleep(FLOWN_WALL_S)
            sim.proc.kill()
            sim.proc.wait(10)
            if restart:
                time.sleep(RESTART_AFTER_S)
                new_sim = SimProcess(seed=6, lockstep=False, speedup=SPEEDUP,
                                     extra=["--tcp", f"127.0.0.1:{port}"]).__enter__()
                assert new_sim.port == port
            out, err = proc.communicate(timeout=RUN_WALL_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            if new_sim is not None:
                new_sim.__exit__(None, None, None)
    log = glob.glob(str(tmp_path / "logs" / "*.mcap"))[0]
    with open(log, "rb") as fh:
        assert make_reader(fh).get_summary() is not None  # the footer: the log was finished
    return proc, out, err, read_all(log)


def _event(topics, name: str) -> dict:
    """The first event `name`: its vehicle time "t" and its "detail"."""
    return next(d for _, d in topics["/mission/events"] if d["event"] == name)


def _commands_after(topics, t: float) -> list[float]:
    """Vehicle times of the commands murk sent (SET_MODE, COMMAND_LONG) after vehicle time t."""
    t0 = topics["/mission/events"][0][0] - topics["/mission/events"][0][1]["t"]  # log time of vehicle time 0
    sent = [lt - t0 for kind in ("SET_MODE", "COMMAND_LONG") for lt, _ in topics.get(f"/mavlink/255/191/{kind}", [])]
    return sorted(v for v in sent if v > t)


@pytest.mark.slow
@pytest.mark.serial
def test_the_vehicle_killed_mid_flight_aborts_after_link_loss_timeout_with_a_finished_log(tmp_path):
    timeout_s = 8.0
    proc, out, err, topics = _fly_and_lose(tmp_path, timeout_s, restart=False)
    reason = f"the vehicle was silent for more than {timeout_s:g} s (link_loss.timeout)"
    assert proc.returncode == 1, out + err
    assert "Traceback" not in err, err
    assert f"murk run: aborted: {reason}" in err, err
    ev = events(topics)
    assert ev[-1] == "finished" and _event(topics, "finished")["detail"]["outcome"] == f"aborted: {reason}"
    assert "armed" in ev and "link_lost" in ev and "disarmed" not in ev and "vehicle_replaced" not in ev
    # honoured: the finish's first command (SURFACE) comes link_loss.timeout after the loss was declared, not ~1 s
    lost_t = _event(topics, "link_lost")["t"]
    first_command = _commands_after(topics, lost_t)[0]
    assert timeout_s <= first_command - lost_t <= timeout_s + 2.5, (lost_t, first_command)
    counts = _event(topics, "finished")["detail"]["link"]
    assert counts["connection_drops"] == 1 and counts["reconnect_failures"] >= 2 and counts["reconnects"] == 0
    logged = [d["message"] for _, d in topics.get("/log", [])]
    assert any("ConnectionRefusedError" in text and "reopening the connection" in text for text in logged)


@pytest.mark.slow
@pytest.mark.serial
def test_a_new_simulator_on_the_same_port_is_a_new_vehicle_not_claimed_disarmed(tmp_path):
    timeout_s = 30.0
    proc, out, err, topics = _fly_and_lose(tmp_path, timeout_s, restart=True)
    assert proc.returncode == 1, out + err
    assert "Traceback" not in err, err
    ev = events(topics)
    assert ev[-1] == "finished" and "armed" in ev and "vehicle_replaced" in ev, ev
    replaced = _event(topics, "vehicle_replaced")
    assert "boot" in replaced["detail"]["evidence"] and "disarmed" in replaced["detail"]["evidence"], replaced
    outcome = _event(topics, "finished")["detail"]["outcome"]
    assert outcome.startswith("aborted: the vehicle answering after the link loss is not the one murk armed"), outcome
    assert "disarmed" not in ev and "disarm_not_sent" in ev  # murk disarmed nothing: the new vehicle never armed
    # recognised well before link_loss.timeout ran out, and no SURFACE or disarm went to the new vehicle
    lost_t = _event(topics, "link_lost")["t"]
    assert replaced["t"] - lost_t < timeout_s / 2, (lost_t, replaced["t"])
    assert _commands_after(topics, replaced["t"]) == []
    counts = _event(topics, "finished")["detail"]["link"]
    assert counts["connection_drops"] == 1 and counts["reconnects"] == 1
