"""An operator's mode change is a hand-over, not an abort (issue 38): whose a mode change is (autonomy/mode_change.py),
and what murk does then.

- The rules on their own (no vehicle): the vehicle's own (CRITICAL, a WARNING text within 1 s), the end of murk's
  surfacing, an operator's (a relayed request, another station with the GCS sysid heard within 3 s), a stranger's.
- An operator's POSHOLD from a second TCP client of the simulator, murk and the operator both clients of a router
  that routes as mavlink-router does (tests/mavhub.py, route=True), in lockstep: murk yields (no SURFACE, no
  disarm), its STATUSTEXT is the last frame of murk's sysid on the wire, and once murk has gone the operator steps
  the vehicle itself: still armed in POSHOLD FS_GCS_TIMEOUT + FS_PILOT_TIMEOUT + 2 s after the hand-over while it
  streams heartbeats and sticks; without a joystick (heartbeats only) the pilot-input failsafe disarms it.
- The same through `--gcs-udp --gcs-udp-commands` (the operator reaches the vehicle only through murk), free-running:
  murk stays alive relaying, with nothing of its own on the wire (a recording proxy in front of the vehicle), until
  the station has been silent for FS_GCS_TIMEOUT.
- A stranger's POSHOLD (sysid 42) ends with the safe stop; a leak failsafe's SURFACE (the vehicle's own, after its
  "Leak Detected") still ends safe, and is not called a stranger's.
"""

from __future__ import annotations

import socket
import threading
import time

import pytest
from harness import murk, murk_run
from logread import read_all
from mavhub import MavHub
from observer import Observer, RecordingProxy, act_when_armed
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess

from autonomy.mode_change import (
    OPERATOR,
    STRANGER,
    SURFACED,
    VEHICLE,
    Evidence,
    ModeChange,
    ModeRequest,
    handover_text,
    handover_warning,
    whose,
)
from autonomy.wire import MODES

FS_GCS_TIMEOUT, FS_PILOT_TIMEOUT = 5.0, 3.0  # the simulator's (ArduSub's) defaults
AFTER_S = FS_GCS_TIMEOUT + FS_PILOT_TIMEOUT + 2.0  # how long after the hand-over the operator must still have it
POSHOLD_AFTER_S = 6.0  # vehicle s after arming that the operator asks for POSHOLD
OPERATOR_IDS = (255, 190)  # QGroundControl's
MURK_IDS = (255, 191)
STICKS_HZ = 10.0
SEQ_BASE = 1_000_000  # the operator's lockstep sequence numbers: apart from murk's
MISSION = """
name: handover
safety: {geofence: {radius: 80}, max_depth: 10, max_duration: 300}
tasks:
  - {kind: hold, depth: 2, duration: 120}
"""
FAILSAFES = {"FS_GCS_ENABLE": 2.0, "FS_GCS_TIMEOUT": FS_GCS_TIMEOUT, "FS_PILOT_INPUT": 2.0,
             "FS_PILOT_TIMEOUT": FS_PILOT_TIMEOUT}


# ---------------------------------------------------------------------- the rules
def test_whose_a_mode_change_is():
    change = ModeChange("POSHOLD", "GUIDED", at=100.0, before=99.2)
    quiet = Evidence(mavlink.MAV_STATE_ACTIVE, heard={(1, 1): 100.0, MURK_IDS: 100.0})
    assert whose(change, quiet).whose == STRANGER  # nobody else of the GCS sysid: murk's own frames do not count
    stranger = Evidence(mavlink.MAV_STATE_ACTIVE, heard={(42, 1): 99.9})
    assert whose(change, stranger).whose == STRANGER
    qgc = Evidence(mavlink.MAV_STATE_ACTIVE, heard={OPERATOR_IDS: 97.5})
    verdict = whose(change, qgc)
    assert verdict.whose == OPERATOR and verdict.who == "255/190"
    assert whose(change, Evidence(mavlink.MAV_STATE_ACTIVE, heard={OPERATOR_IDS: 96.9})).whose == STRANGER  # > 3 s
    relayed = Evidence(mavlink.MAV_STATE_ACTIVE, relayed=[ModeRequest(98.0, "POSHOLD", "255/190")])
    assert whose(change, relayed).whose == OPERATOR and "--gcs-udp" in whose(change, relayed).who
    other_mode = Evidence(mavlink.MAV_STATE_ACTIVE, relayed=[ModeRequest(98.0, "MANUAL", "255/190")])
    assert whose(change, other_mode).whose == STRANGER  # the station asked for another mode
    # the vehicle's own beats an operator's: CRITICAL, or a WARNING-or-worse text within 1 s
    assert whose(change, Evidence(mavlink.MAV_STATE_CRITICAL, heard={OPERATOR_IDS: 100.0})).whose == VEHICLE
    assert whose(change, Evidence(mavlink.MAV_STATE_EMERGENCY)).whose == VEHICLE
    leak = Evidence(mavlink.MAV_STATE_ACTIVE, texts=[(98.5, mavlink.MAV_SEVERITY_CRITICAL, "Leak Detected")],
                    heard={OPERATOR_IDS: 100.0})
    verdict = whose(change, leak)
    assert verdict.whose == VEHICLE and "Leak Detected" in verdict.why
    old_text = Evidence(mavlink.MAV_STATE_ACTIVE, texts=[(98.1, mavlink.MAV_SEVERITY_CRITICAL, "Leak Detected")])
    assert whose(change, old_text).whose == STRANGER  # more than 1 s before the last heartbeat in the old mode
    info = Evidence(mavlink.MAV_STATE_ACTIVE, texts=[(99.9, mavlink.MAV_SEVERITY_INFO, "Mission: 1 WP")])
    assert whose(change, info).whose == STRANGER
    surfaced = ModeChange("ALT_HOLD", "SURFACE", at=100.0)
    assert whose(surfaced, Evidence(mavlink.MAV_STATE_CRITICAL)).whose == SURFACED


def test_the_hand_over_says_what_the_failsafes_will_do():
    warning = handover_warning(FAILSAFES)
    assert warning.index("disarm after 3 s without its MANUAL_CONTROL") < warning.index("disarm after 5 s without")
    assert "FS_PILOT_TIMEOUT" in warning and "FS_GCS_TIMEOUT" in warning
    assert "off or unknown" in handover_warning({"FS_GCS_ENABLE": 0.0, "FS_PILOT_INPUT": 0.0})
    assert len(handover_text(FAILSAFES)) <= 50 and "3 s" in handover_text(FAILSAFES)
    assert handover_text({}) == "murk handed over: the vehicle is yours"


def test_a_mode_change_policy_is_one_with_the_sticks(tmp_path):
    from autonomy.mission import load_mission

    (tmp_path / "a.yaml").write_text(MISSION)
    po = load_mission(str(tmp_path / "a.yaml")).safety.pilot_override
    assert (po.sticks_action, po.mode_action) == ("abort", "yield")  # the defaults: sticks abort, modes yield
    (tmp_path / "b.yaml").write_text(MISSION.replace("max_duration: 300", "max_duration: 300, "
                                                     "pilot_override: {action: abort}"))
    po = load_mission(str(tmp_path / "b.yaml")).safety.pilot_override
    assert (po.sticks_action, po.mode_action) == ("abort", "abort")


def test_a_handed_over_keepalive_sends_nothing_at_all():
    from autonomy.keepalive import Keepalive

    sent = []
    ka = Keepalive(send=lambda msg, at: sent.append(msg.get_type()))
    ka.tick(0.0)
    assert sent == ["HEARTBEAT", "MANUAL_CONTROL"]
    ka.hand_over()
    for t in (0.5, 1.0, 2.0, 10.0):
        ka.tick(t, neutral=True)
    assert sent == ["HEARTBEAT", "MANUAL_CONTROL"] and not ka.holds_sticks(10.0)  # latched: no heartbeat either
    copy = ka.with_send(lambda msg, at: sent.append("copy"))  # the keepalive process's copy keeps it
    copy.tick(20.0)
    assert "copy" not in sent


# ---------------------------------------------------------------------- helpers
def _events(log) -> tuple[list[tuple[float, str, dict]], dict]:
    topics = read_all(log)
    return [(d["t"], d["event"], d["detail"]) for _, d in topics["/mission/events"]], topics


def _assert_yielded(proc, evs, who: str) -> None:
    names = [e for _, e, _ in evs]
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f"murk run: yielded: an operator ({who}) changed the mode to POSHOLD" in proc.stderr, proc.stderr
    assert "murk run: warning: the vehicle is the operator's; murk sends nothing more" in proc.stderr
    assert "disarm after 3 s without its MANUAL_CONTROL" in proc.stderr
    assert "murk: handed the vehicle over to" in proc.stdout, proc.stdout
    change = next(d for _, e, d in evs if e == "operator_mode_change")
    assert change["mode"] == "POSHOLD" and change["action"] == "yield"
    assert names[-3:] == ["handed_over", "finish", "finished"] and evs[-2][2] == {"action": "yield"}
    assert "disarmed" not in names and "stranger_change" not in names and "abort" not in names
    assert next(d for _, e, d in evs if e == "finished")["outcome"].startswith("yielded")


def _follow_vehicle(station, m) -> None:
    """A station's view of the vehicle from one of its frames: its time (the stamps), its heartbeats as (t, armed,
    custom_mode), and when it first said armed."""
    station.t = max(station.t, getattr(m, "time_boot_ms", 0) / 1000.0)
    if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
        armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        station.heartbeats.append((station.t, armed, m.custom_mode))
        if armed and station.t_armed is None:
            station.t_armed = station.t


class Operator:
    """A ground station (255/190, QGroundControl's ids) on a lockstep simulator behind the hub. While murk flies,
    a reader thread follows the vehicle's time from its stamps and sends what is due at it: a heartbeat every
    vehicle s, MANUAL_CONTROL at STICKS_HZ (`sticks`: a joystick, neutral), and POSHOLD POSHOLD_AFTER_S after the
    vehicle armed; `caught_up()` says whether it has answered everything it was sent (the hub's gate holds murk's
    steps for it). Once murk has gone, `fly(until)` steps the vehicle itself, sending the same."""

    def __init__(self, port: int, sticks: bool):
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.mav = mavlink.MAVLink(None, srcSystem=OPERATOR_IDS[0], srcComponent=OPERATOR_IDS[1])
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.sticks = sticks
        self.t = 0.0
        self.t_armed: float | None = None
        self.asked_at: float | None = None  # vehicle s the POSHOLD went
        self.next_hb = self.next_stick = 0.0
        self.frames = 0
        self.bytes_in = 0
        self.heartbeats: list[tuple[float, bool, int]] = []  # (t, armed, custom_mode) of the autopilot's
        self.texts: list[tuple[float, str]] = []
        self.seen_from: set[tuple[int, int]] = set()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._read_loop, daemon=True)
        self.thread.start()

    def _send(self, msg) -> None:
        self.sock.sendall(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.frames += 1

    def _take(self, data: bytes) -> list:
        msgs = [m for m in self.parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        for m in msgs:
            self.seen_from.add((m.get_srcSystem(), m.get_srcComponent()))
            if m.get_srcSystem() != 1:
                continue
            _follow_vehicle(self, m)
            if m.get_type() == "STATUSTEXT":
                self.texts.append((self.t, m.text))
        return msgs

    def _due(self, heartbeats: bool = True) -> None:
        while heartbeats and self.t >= self.next_hb:
            self._send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                         mavlink.MAV_STATE_ACTIVE, 3))
            self.next_hb += 1.0
        while self.sticks and self.t >= self.next_stick:
            self._send(mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))
            self.next_stick += 1.0 / STICKS_HZ
        if self.asked_at is None and self.t_armed is not None and self.t >= self.t_armed + POSHOLD_AFTER_S:
            self.asked_at = self.t
            self._send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                                            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                            MODES["POSHOLD"], 0, 0, 0, 0, 0))

    def _read_loop(self) -> None:
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self._take(data)
            self._due()
            self.bytes_in += len(data)

    def caught_up(self, hub: MavHub) -> bool:
        ours = next((c for c in list(hub.sent_to) if c.getpeername()[1] == self.sock.getsockname()[1]), None)
        return ours is not None and self.bytes_in >= hub.sent_to[ours] and hub.frames_from[ours] >= self.frames

    def fly(self, until: float, heartbeats: bool = True) -> None:
        """murk has gone: step the vehicle 100 ms at a time up to vehicle time `until`, sending what is due."""
        self.stop.set()
        self.thread.join(2)
        self.sock.settimeout(10)
        seq = SEQ_BASE
        while self.t < until:
            self._due(heartbeats)
            seq += 1
            self._send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_USER_1, 0, 100, seq, 0, 0, 0, 0, 0))
            acked = False
            while not acked:
                acked = any(m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_USER_1
                            and m.result_param2 == seq for m in self._take(self.sock.recv(65536)))

    def state_at(self, t: float) -> tuple[bool, int]:
        """(armed, custom_mode) of the vehicle's last heartbeat at or before vehicle time t."""
        armed, mode = next((a, m) for tt, a, m in reversed(self.heartbeats) if tt <= t)
        return armed, mode

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


def _fly_beside_an_operator(tmp_path, sticks: bool):
    """murk in lockstep through a mavlink-router-like hub, the operator beside it: (run, events, the hub, the
    operator), with the hub's record of every client frame."""
    (tmp_path / "m.yaml").write_text(MISSION)
    box: dict = {}

    def operator_keeps_up(msg) -> None:  # murk's step waits until the operator has answered all it was sent
        if msg.get_type() != "COMMAND_LONG" or msg.command != mavlink.MAV_CMD_USER_1 or "op" not in box:
            return
        if (msg.get_srcSystem(), msg.get_srcComponent()) != MURK_IDS:
            return
        end = time.monotonic() + 5.0
        while time.monotonic() < end and not box["op"].caught_up(hub):
            time.sleep(0.0005)

    sim = SimProcess(seed=4).__enter__()
    hub = MavHub(sim.port, gate=operator_keeps_up, route=True, keep=True)
    op = box["op"] = Operator(hub.port, sticks)
    try:
        proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{hub.port}",
                             "--lockstep", timeout=300)
        assert log is not None, proc.stdout + proc.stderr
        evs, _ = _events(log)
        return proc, evs, hub, op, sim
    except BaseException:
        op.close()
        hub.close()
        sim.__exit__(None, None, None)
        raise


def _murk_frames_after_its_hand_over(passed) -> tuple[float, list]:
    """(the vehicle's time when murk's hand-over STATUSTEXT passed, murk's frames after it)."""
    murk_sock = next(c for _, c, m in passed if (m.get_srcSystem(), m.get_srcComponent()) == MURK_IDS)
    mine = [(t, m) for t, c, m in passed if c is murk_sock]
    i = next(i for i, (_, m) in enumerate(mine) if m.get_type() == "STATUSTEXT" and m.text.startswith("murk handed"))
    return mine[i][0], [m for _, m in mine[i + 1:] if (m.get_srcSystem(), m.get_srcComponent()) == MURK_IDS]


@pytest.mark.parametrize("sticks", [True, False], ids=["streaming", "no_joystick"])
def test_an_operators_poshold_on_a_router_is_a_hand_over(tmp_path, sticks):
    proc, evs, hub, op, sim = _fly_beside_an_operator(tmp_path, sticks)
    try:
        _assert_yielded(proc, evs, "255/190")
        t_hand, after = _murk_frames_after_its_hand_over(list(hub.passed))
        assert after == [], [m.get_type() for m in after]  # its STATUSTEXT was murk's last frame on the wire
        assert op.asked_at is not None and op.asked_at <= t_hand <= op.asked_at + 1.5  # at murk's next tick
        assert any(src == MURK_IDS for src in op.seen_from)  # the router showed murk's broadcasts to the operator
        op.fly(t_hand + AFTER_S + 0.5, heartbeats=True)
        if sticks:  # the operator has the vehicle, armed in its mode, for as long as it streams
            assert op.state_at(t_hand + AFTER_S) == (True, MODES["POSHOLD"]), op.heartbeats[-5:]
            assert not [text for t, text in op.texts if t > t_hand and "Lost manual control" in text]
        else:  # no joystick: nobody sends MANUAL_CONTROL, and ArduSub's pilot-input failsafe disarms
            lost = [t for t, text in op.texts if "Lost manual control" in text and t > t_hand]
            assert lost and lost[0] <= t_hand + FS_PILOT_TIMEOUT + 0.5, op.texts[-5:]
            disarmed = next(t for t, armed, _ in op.heartbeats if t > t_hand and not armed)
            assert disarmed <= lost[0] + 0.2
    finally:
        op.close()
        hub.close()
        sim.__exit__(None, None, None)


# ---------------------------------------------------------------------- through murk's relay (--gcs-udp)
SPEEDUP = 4.0


class UdpStation:
    """A ground station (255/190) on murk's --gcs-udp port: it hears the vehicle through murk's relay (and murk's
    own hand-over STATUSTEXT) and answers to where that came from. It heartbeats every vehicle s, streams neutral
    sticks at STICKS_HZ (`stream`), asks for POSHOLD POSHOLD_AFTER_S after the vehicle armed, and after the
    hand-over goes on for `stream_s` vehicle s (with `stream`), or falls silent at once (without)."""

    def __init__(self, stream: bool, stream_s: float = AFTER_S + 1.0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.01)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=OPERATOR_IDS[0], srcComponent=OPERATOR_IDS[1])
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.stream, self.stream_s = stream, stream_s
        self.murk_addr = None
        self.t = 0.0
        self.t_armed: float | None = None
        self.asked_at: float | None = None
        self.t_hand: float | None = None  # vehicle s murk's hand-over STATUSTEXT arrived
        self.quiet_at: float | None = None  # vehicle s it fell silent
        self.next_hb = self.next_stick = 0.0
        self.heartbeats: list[tuple[float, bool, int]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _send(self, msg) -> None:
        if self.murk_addr is not None:
            self.sock.sendto(msg.pack(self.mav), self.murk_addr)
            self.mav.seq = (self.mav.seq + 1) % 256

    def _quiet(self) -> bool:
        if self.t_hand is None:
            return False
        quiet = not self.stream or self.t >= self.t_hand + self.stream_s
        if quiet and self.quiet_at is None:
            self.quiet_at = self.t
        return quiet

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
                self.murk_addr = addr
                for m in self.parser.parse_buffer(data) or []:
                    if m.get_type() == "BAD_DATA":
                        continue
                    if m.get_type() == "STATUSTEXT" and (m.get_srcSystem(), m.get_srcComponent()) == MURK_IDS \
                            and m.text.startswith("murk handed") and self.t_hand is None:
                        self.t_hand = self.t
                    if m.get_srcSystem() == 1:
                        _follow_vehicle(self, m)
            except TimeoutError:
                pass
            if self._quiet():
                continue
            while self.t >= self.next_hb:
                self._send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0,
                                                             0, mavlink.MAV_STATE_ACTIVE, 3))
                self.next_hb = max(self.next_hb + 1.0, self.t)
            while self.stream and self.t >= self.next_stick:
                self._send(mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))
                self.next_stick = max(self.next_stick + 1.0 / STICKS_HZ, self.t)
            if self.asked_at is None and self.t_armed is not None and self.t >= self.t_armed + POSHOLD_AFTER_S:
                self.asked_at = self.t
                self._send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                                                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                                MODES["POSHOLD"], 0, 0, 0, 0, 0))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


@pytest.mark.serial
@pytest.mark.parametrize("stream", [True, False], ids=["streaming", "silent"])
def test_an_operators_poshold_through_the_relay_is_a_hand_over(tmp_path, stream):
    (tmp_path / "m.yaml").write_text(MISSION)
    station = UdpStation(stream)
    with SimProcess(seed=5, lockstep=False, speedup=SPEEDUP) as sim:
        proxy = RecordingProxy(sim.port)
        watcher = Observer(sim.port)
        try:
            proc = murk("run", str(tmp_path / "m.yaml"), "--connect", f"tcp:127.0.0.1:{proxy.port}", "--yes",
                        "--gcs-udp", f"127.0.0.1:{station.port}", "--gcs-udp-commands",
                        "--log-dir", str(tmp_path / "logs"), "--quiet", timeout=180)
            watcher.poll(0.5)
        finally:
            station.close()
    log = next((tmp_path / "logs").glob("*.mcap"))
    evs, _ = _events(log)
    _assert_yielded(proc, evs, "255/190 on --gcs-udp")
    assert next(d for _, e, d in evs if e == "handed_over")["keepalive_confirmed"] is True  # the process's answer
    assert "murk: relaying the ground station's frames to the vehicle until it has been silent for 5 s" \
        in proc.stdout
    assert "murk: the relay ended: the ground station was silent for" in proc.stdout, proc.stdout
    assert station.t_hand is not None and station.asked_at <= station.t_hand <= station.asked_at + 2.0
    sent = list(proxy.sent)
    i = next(i for i, s in enumerate(sent) if s.kind == "STATUSTEXT" and s.src == MURK_IDS)
    assert sent[i].msg.text.startswith("murk handed")
    ours_after = [s.kind for s in sent[i + 1:] if s.src == MURK_IDS]
    assert ours_after == [], ours_after  # nothing of murk's sysid on the wire after its hand-over
    relayed_after = [s for s in sent[i + 1:] if s.src == OPERATOR_IDS]
    if stream:  # the relay kept the operator's stream going; the vehicle stayed armed in POSHOLD
        assert {s.kind for s in relayed_after} >= {"HEARTBEAT", "MANUAL_CONTROL"}
        late = [(armed, mode) for t, armed, mode in station.heartbeats if t >= station.t_hand + AFTER_S]
        assert late and late[0] == (True, MODES["POSHOLD"]), station.heartbeats[-5:]
        assert not [t for t, text in watcher.texts if "Lost manual control" in text
                    and station.t_hand < t < station.quiet_at]
    else:  # the station fell silent after its POSHOLD: the pilot-input failsafe disarmed the vehicle
        lost = [t for t, text in watcher.texts if "Lost manual control" in text and t > station.t_hand]
        assert lost and lost[0] <= station.t_hand + FS_PILOT_TIMEOUT + 1.0, watcher.texts[-5:]
        assert watcher.disarmed_at is not None and watcher.disarmed_at <= lost[0] + 0.5


# ---------------------------------------------------------------------- a stranger's change, the vehicle's own
def _after_arming(seconds: float, act):
    """act_when_armed's act, `seconds` of vehicle time after the vehicle armed (murk has set its task's mode)."""
    def run(c: Client) -> None:
        t0 = None

        def late(m) -> bool:
            nonlocal t0
            t = getattr(m, "time_boot_ms", 0) / 1000.0 if m.get_srcSystem() == 1 else 0.0
            t0 = t if t0 is None and t else t0
            return t0 is not None and t >= t0 + seconds
        if c.wait_for(late, timeout=60) is not None:
            act(c)
    return run


def _fly_with(tmp_path, act, params=None):
    (tmp_path / "m.yaml").write_text(MISSION)
    with SimProcess(seed=6, params=params) as sim:
        other = act_when_armed(sim.port, _after_arming(4.0, act))
        proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{sim.port}",
                             "--lockstep", "--yes", timeout=300)
        other.join(10)
    assert log is not None, proc.stdout + proc.stderr
    return proc, *_events(log)


def test_a_strangers_poshold_ends_with_the_safe_stop(tmp_path):
    proc, evs, topics = _fly_with(tmp_path, lambda c: c.set_mode("POSHOLD"))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "murk run: aborted: the vehicle changed mode to POSHOLD underneath us" in proc.stderr, proc.stderr
    change = next(d for _, e, d in evs if e == "stranger_change")
    assert change["change"] == "mode" and change["mode"] == "POSHOLD" and change["action"] == "abort"
    assert "no operator" in change["text"]
    names = [e for _, e, _ in evs]
    assert names[-3:] == ["finish", "disarmed", "finished"] and "handed_over" not in names
    hb = topics["/mavlink/1/1/HEARTBEAT"][-1][1]
    assert not hb["base_mode"] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_a_leak_failsafes_surface_is_the_vehicles_own_and_ends_safe(tmp_path):
    proc, evs, topics = _fly_with(tmp_path, lambda c: c.set_param("SIM_LEAK", 1), params={"FS_LEAK_ENABLE": 2})
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "murk run: aborted: the vehicle changed mode to SURFACE by itself: the vehicle said 'Leak Detected'" \
        in proc.stderr, proc.stderr
    names = [e for _, e, _ in evs]
    own = next(d for _, e, d in evs if e == "vehicle_mode_change")
    assert own["mode"] == "SURFACE" and "stranger_change" not in names and "handed_over" not in names
    assert names[-3:] == ["finish", "disarmed", "finished"]
    assert next(d for _, e, d in evs if e == "finish") == {"action": "surface"}
    hb = topics["/mavlink/1/1/HEARTBEAT"][-1][1]
    assert not hb["base_mode"] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
