"""A ground station watching a murk run over UDP (`murk run --gcs-udp HOST:PORT`): QGroundControl listens on UDP 14550
by default and shows the vehicle it hears.

Everything the vehicle sends murk is forwarded as it came (the same bytes, so QGC sees sysid 1, the autopilot's own
sequence numbers). What the ground station sends back is telemetry's other half only: its reads (the parameter list
and single parameters, the mission download, message-interval and message requests: READ_ONLY) go to the vehicle, so
QGroundControl or MAVProxy finishes connecting; anything else (an ARM command, a mode, a parameter set, sticks) is
dropped and counted, answered with COMMAND_ACK DENIED where it was a command, and said once per kind in a STATUSTEXT
to the station and a line on murk's console, so nothing but murk commands the vehicle during a mission. Its
heartbeats never go: they would keep the vehicle's GCS failsafe quiet for murk. murk's progress reaches the station
as STATUSTEXTs of murk's own ids (`tell`: each task's start and end, a hand-over). `--gcs-udp-commands` opts in: the
station's frames go to the vehicle, and its MANUAL_CONTROL is a pilot taking over (murk pauses the task, as for a
pilot on the vehicle's own link). A mode it asks for (SET_MODE, MAV_CMD_DO_SET_MODE) is kept (`mode_requests`): the
vehicle changing to it is the operator's change, a hand-over (autonomy/mode_change.py). After a hand-over the
station reaches the vehicle only through murk, so `murk run` keeps relaying (`hold_open`), with nothing of murk's
own, until the station has been silent for the vehicle's FS_GCS_TIMEOUT.
"""

from __future__ import annotations

import math
import os
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from .link import DECODE_ERRORS, Link, Received  # noqa: E402
from .mode_change import ModeRequest  # noqa: E402
from .wire import LOCKSTEP_CMD, mode_name  # noqa: E402

RECV_SIZE = 65536
# what a station may ask of the vehicle through a telemetry-only relay: reads, which change nothing
READ_ONLY = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
                       "MISSION_REQUEST", "MISSION_ACK"})  # MISSION_ACK: the end of the station's download
READ_ONLY_COMMANDS = frozenset({mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL,
                                mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                                mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION})
QUIET_KINDS = frozenset({"HEARTBEAT", "TIMESYNC", "SYSTEM_TIME", "RADIO_STATUS"})  # dropped without a word
READ_RETRY_S = 0.05  # wall s before the relay reads again after a failed read
MODE_REQUESTS_KEPT = 16
HOLD_POLL_S = 0.05  # wall s between looks while the relay is held open after a hand-over


class GcsUdpError(ValueError):
    """A bad --gcs-udp endpoint: one line."""


def parse_endpoint(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) <= 65535:
        raise GcsUdpError(f"--gcs-udp expects HOST:PORT (QGroundControl listens on 127.0.0.1:14550), got {text!r}")
    return host, int(port)


@dataclass
class GcsUdpStats:
    forwarded: int = 0  # vehicle messages sent to the station
    ignored: int = 0  # station messages dropped (telemetry only)
    passed: int = 0  # station messages sent to the vehicle (--gcs-udp-commands, or reads)
    reads_passed: int = 0  # of those, reads a telemetry-only relay let through (READ_ONLY)
    denied: int = 0  # commands answered COMMAND_ACK DENIED (telemetry only)
    send_errors: int = 0  # sends the network refused
    read_errors: int = 0  # reads the socket failed (the relay goes on reading)
    last_read_error: str = ""


class GcsUdp:
    def __init__(self, link: Link, host: str, port: int, commands: bool = False,
                 say: Callable[[str], None] | None = None):
        self.link, self.dest, self.commands = link, (host, port), commands
        self.say = say or (lambda text: None)  # one console line per kind of frame refused
        self._refused_kinds: set[str] = set()
        self.stats = GcsUdpStats()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        self.sock.settimeout(0.2)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._running = True
        self.mode_requests: deque[ModeRequest] = deque(maxlen=MODE_REQUESTS_KEPT)  # what the station asked for
        self.heard_at: tuple[float, float] | None = None  # (murk's vehicle s, monotonic wall s) of its last frame
        self._encoder: mavlink.MAVLink | None = None  # murk's own words to the station (tell), made at first use
        self._vehicle_encoder: mavlink.MAVLink | None = None  # a refused command's ACK, in the vehicle's name
        self._tell_lock = threading.Lock()
        link.listeners.append(self._forward)
        self._thread = threading.Thread(target=self._read, name="murk-gcs-udp", daemon=True)
        self._thread.start()

    def _forward(self, rec: Received, direction: str) -> None:
        msg = rec.msg
        if direction != "in" or msg.get_type() == "BAD_DATA" or msg.get_srcSystem() != self.link.target_system:
            return
        if msg.get_type() == "COMMAND_ACK" and msg.command == LOCKSTEP_CMD:
            return  # murk's own clock machinery, not the vehicle's business
        try:
            self.sock.sendto(bytes(msg.get_msgbuf()), self.dest)
            self.stats.forwarded += 1
        except OSError:  # nobody listening (ICMP refused) or no route: UDP telemetry is best effort, counted
            self.stats.send_errors += 1

    def _read(self) -> None:
        while self._running:
            try:
                data, _ = self.sock.recvfrom(RECV_SIZE)
            except TimeoutError:
                continue
            except OSError as exc:  # a closed socket at close(); while running, counted and logged with the stats
                if not self._running:
                    return
                self.stats.read_errors += 1
                self.stats.last_read_error = f"{type(exc).__name__}: {exc}"
                time.sleep(READ_RETRY_S)
                continue
            try:
                msgs = [m for m in self._parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
            except DECODE_ERRORS:  # hostile bytes from the station: counted as ignored, the parser starts over
                self._parser = mavlink.MAVLink(None)
                self._parser.robust_parsing = True
                self.stats.ignored += 1
                continue
            if not self.commands:
                self._telemetry_only(msgs)
                continue
            if msgs:
                self.heard_at = (self.link.clock.now(), time.monotonic())
            self.link.send_raw(data)
            self.stats.passed += len(msgs)
            for m in msgs:
                if m.get_type() == "MANUAL_CONTROL":
                    self.link.pilot_input_seen(m)
                mode = self._mode_asked(m)
                if mode is not None:
                    self.mode_requests.append(ModeRequest(self.link.clock.now(), mode,
                                                          f"{m.get_srcSystem()}/{m.get_srcComponent()}"))

    def _telemetry_only(self, msgs: list) -> None:
        """The station's frames without --gcs-udp-commands: reads to the vehicle, the rest refused."""
        for m in msgs:
            kind = m.get_type()
            if kind in READ_ONLY or (kind in ("COMMAND_LONG", "COMMAND_INT") and m.command in READ_ONLY_COMMANDS):
                self.link.send_raw(bytes(m.get_msgbuf()))
                self.stats.passed += 1
                self.stats.reads_passed += 1
                continue
            self.stats.ignored += 1
            if kind in QUIET_KINDS:
                continue
            what = kind
            if kind in ("COMMAND_LONG", "COMMAND_INT"):
                entry = mavlink.enums["MAV_CMD"].get(m.command)
                what = entry.name if entry is not None else f"MAV_CMD {m.command}"
                self._deny(m)
            if what not in self._refused_kinds:
                self._refused_kinds.add(what)
                text = f"murk: not relayed: {what}"  # STATUSTEXT carries 50 characters
                self.tell(text, mavlink.MAV_SEVERITY_WARNING)
                self.say(f"murk: the ground station's {what} was not relayed to the vehicle: --gcs-udp is telemetry "
                         "and reads only (--gcs-udp-commands lets its commands through)")

    def _deny(self, m) -> None:
        """COMMAND_ACK DENIED for a command that was not relayed, in the vehicle's name (the station waits for
        the vehicle's answer, and the relay is the vehicle's face to it), to the station that sent it."""
        if self._vehicle_encoder is None:
            self._vehicle_encoder = mavlink.MAVLink(None, srcSystem=self.link.target_system,
                                                    srcComponent=self.link.target_component)
        ack = mavlink.MAVLink_command_ack_message(m.command, mavlink.MAV_RESULT_DENIED, 0, 0, m.get_srcSystem(),
                                                  m.get_srcComponent())
        try:
            self.sock.sendto(bytes(ack.pack(self._vehicle_encoder)), self.dest)
            self.stats.denied += 1
        except OSError:
            self.stats.send_errors += 1

    def _mode_asked(self, m) -> str | None:
        """The mode a station's frame asks our vehicle for (SET_MODE, or MAV_CMD_DO_SET_MODE with a custom mode),
        by ArduSub's name; None for any other frame."""
        kind = m.get_type()
        if kind == "SET_MODE" and m.target_system == self.link.target_system:
            return mode_name(m.custom_mode)
        if kind in ("COMMAND_LONG", "COMMAND_INT") and m.command == mavlink.MAV_CMD_DO_SET_MODE \
                and m.target_system in (0, self.link.target_system):
            return mode_name(int(m.param2))
        return None

    def tell(self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING) -> None:
        """A STATUSTEXT of murk's own (its sysid/compid) to the station: what murk did, which the vehicle's
        messages cannot say (a hand-over)."""
        with self._tell_lock:  # the executor's thread and the relay's both tell
            if self._encoder is None:
                self._encoder = mavlink.MAVLink(None, srcSystem=self.link.sysid, srcComponent=self.link.compid)
            frame = bytes(mavlink.MAVLink_statustext_message(severity, text[:50].encode()).pack(self._encoder))
        try:
            self.sock.sendto(frame, self.dest)
        except OSError:
            self.stats.send_errors += 1

    def silent_for(self) -> tuple[float, float]:
        """(vehicle s, wall s) since the station's last frame relayed (both infinite when it never sent one)."""
        if self.heard_at is None:
            return math.inf, math.inf
        vehicle, wall = self.heard_at
        return self.link.clock.now() - vehicle, time.monotonic() - wall

    def hold_open(self, silent_s: float, stop: Callable[[], bool]) -> str:
        """After a hand-over to an operator who may reach the vehicle only through us: relay on (the station's
        frames to the vehicle, the vehicle's to the station; nothing of murk's own) until the station has been
        silent for `silent_s` of vehicle time (the vehicle's FS_GCS_TIMEOUT: by then its own GCS failsafe has
        acted), or for as much wall time (at least `silent_s`: a lockstep simulator nobody steps has a clock that
        stands still), or until `stop()` (a signal). Returns why it ended, in words."""
        while True:
            vehicle, wall = self.silent_for()
            if math.isinf(vehicle):
                return "the ground station never sent a frame"
            if vehicle >= silent_s:
                return f"the ground station was silent for {vehicle:.1f} s of vehicle time"
            if wall >= max(silent_s, self.link.clock.wall_for(silent_s)):
                return f"the ground station was silent for {wall:.1f} s (the vehicle's clock stood still)"
            if stop():
                return "stopped by a signal"
            time.sleep(HOLD_POLL_S)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self.sock.close()
