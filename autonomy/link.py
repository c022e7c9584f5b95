"""The MAVLink link to a vehicle: any pymavlink connection string, one receiving thread that sees every message,
a lock around sends, the vehicle clock, GCS heartbeats and MANUAL_CONTROL kept up in every mode, commands that
wait for their COMMAND_ACK, parameters, message intervals and the mission protocol.

Identity is 255/191 by default (ArduSub takes MANUAL_CONTROL only from its GCS sysid 255; QGroundControl is
255/190). Heartbeats go out at 1 Hz and MANUAL_CONTROL at MANUAL_HZ of *vehicle* time from connect on, neutral
unless a task commands otherwise, and both keep going while the vehicle is silent, so ArduSub's pilot-input
failsafe never trips: the schedule is a `Keepalive` (autonomy/keepalive.py). With a free-running vehicle they
come from a keepalive process of their own (autonomy/keepalive_process.py) that the executor, the recorder and the
learners cannot delay, watched by the keepalive thread, which takes the work over should the process die; in
lockstep they go out from the stepping loop (autonomy/vehicle_time.py). When
another ground station's MANUAL_CONTROL appears (a pilot taking over), ours stops and `pilot_override` is set until
the pilot lets go. Broken vehicle data (NaN / infinite fields, exact duplicates) is dropped and counted; a zero time
field is stamped at receipt.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import math
import operator
import os
import select
import socket
import struct
import sys
import termios
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from . import signed_receive  # noqa: E402
from .identity import AUTOPILOT_NAMES, TYPE_NAMES, describe  # noqa: E402
from .keepalive import Keepalive, is_pilot_input  # noqa: E402
from .keepalive_process import KeepaliveProcess  # noqa: E402
from .lease import KeepaliveState, LeaseGuard, LeaseTerms, Silence  # noqa: E402
from .link_errors import LinkError  # noqa: E402, F401 - the link's error, imported from here by its users
from .vehicle_clock import REBOOT_JUMP_S, ClockEvent  # noqa: E402
from .vehicle_protocol import MissionProbe, VehicleProtocol, float32, result_name  # noqa: E402, F401 - re-exported
from .vehicle_time import FreeTime, VehicleTime  # noqa: E402
from .wire import LOCKSTEP_CMD, MANUAL_HZ, NEUTRAL_STICKS, mode_name  # noqa: E402

# wall s between two renewals told to the keepalive process: the executor renews on every loop iteration, and a
# pickled record each time was ~7% of murk's CPU at 20x; a shorter lease (a blocking call's given back) goes at once
LEASE_TELL_WALL_S = 0.01
OTHER_VEHICLE_WAIT_S = 3.0  # wall s another vehicle may heartbeat before its heartbeat is the answer (1 Hz)
TROUBLE_DETAIL = 5  # tracebacks kept per kind of error the link survives (all are counted)
STALL_S = 0.2  # wall s a partial frame may wait for its next byte
MAX_FRAME_BYTES = 280  # a MAVLink 2 frame at most: 10 header + 255 payload + 2 CRC + 13 signature
RECV_CHUNK = 65536  # bytes a TCP read takes at most (the kernel's queue at ArduSub's streams: ~8 kB per vehicle s)
DUPLICATE_WINDOW = 128  # frames per source searched for an exact repeat: under the 256 of a sequence-number cycle,
# so a message whose contents do not change (an idle NAV_CONTROLLER_OUTPUT) is never taken for a repeat
RECEIVE_THREAD, KEEPALIVE_THREAD = "murk-link-rx", "murk-link-tx"
DECODE_ERRORS = (mavlink.MAVError, struct.error, ValueError, TypeError, IndexError, OverflowError, UnicodeError)
LINK_ID = 1  # MAVLink 2 signing link_id of the link (the keepalive process signs as KEEPALIVE_LINK_ID)

GCS_LIKE = {mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_TYPE_GIMBAL,
            mavlink.MAV_TYPE_ADSB, mavlink.MAV_TYPE_CAMERA}


# pymavlink reports connection retries and reconnects with print() ("[Errno 111] Connection refused sleeping",
# "EOF on TCP socket", "Attempting reconnect"). They go to this logger instead of the user's terminal: each Link
# keeps what was said while it lived (Link.said), for the run's log and for the message of a failed connection.
PYMAVLINK_LOG = logging.getLogger("pymavlink")
PYMAVLINK_LOG.setLevel(logging.INFO)
PYMAVLINK_LOG.propagate = False
SAID_KEPT = 64  # pymavlink's last lines a Link keeps
RECONNECT_RETRIES = 3  # connects pymavlink tries after a Unix-socket connection drops (TCP: the schedule below)
# A dropped TCP connection is reopened by the receive thread alone (ReconnectingTcp), on this schedule, for as long
# as the link runs: how long murk waits for the vehicle is the mission's safety.link_loss.timeout, not the link's.
RECONNECT_FIRST_WAIT_S = 0.25  # wall s from the drop to the first try (a restarting peer listens within ms)
RECONNECT_MAX_WAIT_S = 2.0  # wall s between tries at most (the wait doubles from the first up to this)
RECONNECT_CONNECT_S = 1.0  # wall s one connect may take (loopback refuses at once; a routed peer may not answer)
CLOSE_JOIN_S = 2.0  # wall s close() waits for each link thread (a reconnect try takes at most RECONNECT_CONNECT_S)
RECONNECT_POLL_S = 0.05  # wall s the receive thread sleeps at a time while waiting for the next try (close() joins)
HAND_OVER_WAIT_S = 1.0  # wall s hand_over() waits for the keepalive process to confirm that it sends nothing more


def _pymavlink_print(*args, sep: str | None = " ", end: str | None = "\n", file=None, flush: bool = False) -> None:
    if file is not None and file is not sys.stdout:  # not one of its console notices: leave it alone
        print(*args, sep=sep, end=end, file=file, flush=flush)
        return
    PYMAVLINK_LOG.info((" " if sep is None else sep).join(str(a) for a in args))


mavutil.print = _pymavlink_print  # a module global shadows the builtin for mavutil's own calls

DROP_ERRNOS = (errno.ECONNRESET, errno.EPIPE, errno.ENOTCONN, errno.ECONNABORTED, errno.ETIMEDOUT, errno.EBADF)


class ReconnectingTcp(mavutil.mavtcp):
    """pymavlink's TCP connection (`tcp:HOST:PORT`) with its reconnects taken away from whichever thread happens to
    read or write. pymavlink's own (autoreconnect) reconnects inside recv() and write() of any thread: two threads
    reconnecting at once set `port` to None under each other (AttributeError: 'NoneType' object has no attribute
    'connect' in do_connect, a dead receive thread, and close() raising the same). Here a dropped socket is closed
    and marked (`dropped`), reads return nothing and writes are dropped (counted) until the link's receive thread
    reopens it (`reopen`), one try at a time; `select` and `close` work without a socket. The first connect is
    pymavlink's (its `retries`, one a second)."""

    def __init__(self, device: str, **kw):
        self._port_lock = threading.Lock()
        self.dropped: str | None = None  # why the connection dropped, until reopen() succeeds
        self.dropped_at: float | None = None  # monotonic s of the drop
        self.writes_dropped = 0  # writes that found no socket or failed on a dead one (frames never sent)
        super().__init__(device, autoreconnect=False, **kw)

    def drop(self, port: socket.socket | None, why: str) -> None:
        """The socket `port` is dead: close it and mark the connection dropped, unless it was replaced already
        (a writer that failed on the old socket must not drop the one the receive thread just opened)."""
        with self._port_lock:
            if port is None or self.port is not port:
                return
            self.port = None
            if self.dropped is None:
                self.dropped, self.dropped_at = why, time.monotonic()
        port.close()

    def reconnect(self) -> None:
        """pymavlink's handle_eof / handle_disconnect land here (recv and write above no longer call them): drop
        the socket, never connect from the calling thread."""
        self.drop(self.port, "closed by the vehicle")

    def recv(self, n: int | None = None) -> bytes:
        """What the socket has, up to RECV_CHUNK bytes, for pymavlink's parser (which asks for the few bytes its
        next frame needs: a system call per frame half); nothing, without a system call, while the parser already
        holds a whole frame's worth."""
        port = self.port
        if port is None or self.mav.buf_len() >= MAX_FRAME_BYTES:
            return b""
        try:
            data = port.recv(RECV_CHUNK)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:  # a reset, or the socket closed under us: the receive thread logs it and reopens
            self.drop(port, f"{type(exc).__name__}: {exc}")
            raise
        if not data:
            self.drop(port, "EOF: the vehicle closed the connection")
        return data

    def write(self, buf) -> None:
        port = self.port
        if port is None:
            self.writes_dropped += 1
            return
        try:
            port.send(buf)  # a partial send on a full socket is pymavlink's behaviour too
        except (BlockingIOError, InterruptedError):
            self.writes_dropped += 1
        except OSError as exc:
            self.writes_dropped += 1
            if exc.errno in DROP_ERRNOS:
                self.drop(port, f"{type(exc).__name__}: {exc}")

    def select(self, timeout: float) -> bool:
        port = self.port
        if port is None:
            time.sleep(min(timeout, RECONNECT_POLL_S))
            return False
        try:
            readable, _, _ = select.select([port], [], [], timeout)
        except (OSError, ValueError):  # closed under us (fileno -1)
            return False
        return bool(readable)

    def close(self) -> None:
        with self._port_lock:
            port, self.port = self.port, None
        if port is not None:
            port.close()

    def reopen(self, timeout: float) -> None:
        """One connect to the same address (OSError when it fails); the parser starts afresh on the new stream."""
        sock = socket.create_connection(self.destination_addr, timeout=timeout)
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        mav = self.mav
        mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, mavlink.HEADER_LEN_V1 + 2
        with self._port_lock:
            self.port, self.fd = sock, sock.fileno()
            self.dropped = self.dropped_at = None


class _Said(logging.Handler):
    def __init__(self, lines: deque[tuple[float, str]]):
        super().__init__(logging.INFO)
        self.lines = lines

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append((time.time(), record.getMessage()))


@dataclass
class Received:
    """A message as the link saw it: the vehicle time and wall time of receipt."""

    msg: mavlink.MAVLink_message
    vehicle_time: float
    wall_time: float
    time_ok: bool = True  # False: the message's own time field is implausible (the clock refused it)


@dataclass
class LinkStats:
    """What the link saw, each kind of trouble counted on its own (a hostile frame is not link loss)."""

    received: int = 0  # frames of known messages handed on
    sent: int = 0
    lost: int = 0  # sequence gaps: frames the vehicle sent that never arrived (confirmed by the next frame)
    out_of_sequence: int = 0  # frames whose sequence number fits no stream: forged, corrupted or stray
    bad_data: int = 0  # bytes that were no frame: noise, CRC failures
    unknown: int = 0  # frames of a message id the dialect does not know (logged raw)
    hostile: int = 0  # dropped: NaN / infinite values in a field murk uses (USED_FLOAT_FIELDS)
    unknown_values: int = 0  # passed on: NaN in a field murk does not use ("unknown" by the spec's convention)
    duplicates: int = 0  # dropped: exact repeats
    implausible_time: int = 0  # messages whose time field the clock refused (logged, not used for time)
    decode_errors: int = 0  # pymavlink raised while decoding
    handler_errors: int = 0  # murk's own handling of a message raised (a bug: logged with its traceback)
    keepalive_errors: int = 0  # a heartbeat / MANUAL_CONTROL send failed
    keepalive_reports_dropped: int = 0  # what the keepalive process sent but could not report (not logged)
    keepalive_reports_unreadable: int = 0  # what it reported that did not unpickle (not logged)
    connection_drops: int = 0  # the TCP connection dropped (EOF, a reset): the receive thread reopens it
    reconnects: int = 0  # ... and reopened it
    reconnect_failures: int = 0  # tries to reopen it that failed (each logged as a trouble)
    writes_dropped: int = 0  # frames murk could not write while the connection was down (not sent)
    last_heard: dict[tuple[int, int], float] = field(default_factory=dict)  # (sys, comp) -> vehicle time

    @property
    def loss_percent(self) -> float:
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0

    def counts(self) -> dict[str, int]:
        return {k: v for k, v in self.__dict__.items() if isinstance(v, int)}


@dataclass(frozen=True)
class LinkTrouble:
    """Something the link caught instead of dying: what it was doing, the error and its traceback."""

    what: str
    error: str
    traceback: str
    vehicle_time: float


@dataclass(frozen=True)
class VehicleChange:
    """Evidence that the vehicle answering now is not the one murk connected to and armed: what was seen, by kind.
    "boot": its time_boot_ms went back (a reboot, or a new process on the same port); "identity": its heartbeat's
    sysid, type or autopilot changed; both mean a new vehicle. "disarmed" (it answers disarmed where murk had armed
    ours) and "reconnected" (the connection was reopened) are told with them, and alone prove nothing (a failsafe
    disarms the same vehicle; a router restart keeps it)."""

    evidence: dict[str, str]
    vehicle_time: float  # murk vehicle s of the first evidence

    @property
    def new_vehicle(self) -> bool:
        return "boot" in self.evidence or "identity" in self.evidence

    def describe(self) -> str:
        """The evidence in one line, what proves a new vehicle first."""
        order = {kind: i for i, kind in enumerate(("boot", "identity", "disarmed", "reconnected"))}
        return "; ".join(text for _, text in sorted(self.evidence.items(), key=lambda kv: order.get(kv[0], 99)))


def _describe_identity(identity: tuple[int, int, int]) -> str:
    """(sysid, type, autopilot) as identity.describe says a heartbeat."""
    sysid, vtype, autopilot = identity
    return (f"sysid {sysid} ({TYPE_NAMES.get(vtype, f'MAV_TYPE {vtype}')}, "
            f"{AUTOPILOT_NAMES.get(autopilot, f'MAV_AUTOPILOT {autopilot}')})")


def probably_vehicle(msg) -> bool:
    """Like pymavlink's probably_vehicle_heartbeat: skip ground stations, onboard computers and peripherals."""
    return (msg.get_type() == "HEARTBEAT" and msg.type not in GCS_LIKE
            and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID)


# The float fields murk reads, per message (autonomy/nav_feed.py, the executor's hooks, the link): a non-finite
# value there cannot be used and the frame is dropped as hostile. A NaN anywhere else is MAVLink's "unknown"
# (HOME_POSITION.q, a gimbal's angular rates on ArduSub): counted apart, and the frame is passed on (the log
# writes it as null). Integer fields cannot be non-finite.
USED_FLOAT_FIELDS: dict[str, tuple[str, ...]] = {
    "ATTITUDE": ("yaw",), "SCALED_PRESSURE2": ("press_abs",), "VISION_POSITION_DELTA": ("position_delta", "confidence"),
    "GPS_INPUT": ("alt", "horiz_accuracy"), "LOCAL_POSITION_NED": ("x", "y", "z"), "SIM_STATE": ("alt", "yaw"),
    "SIMSTATE": ("yaw",), "PARAM_VALUE": ("param_value",), "NAMED_VALUE_FLOAT": ("value",),
}


def _finite(v) -> bool:
    if isinstance(v, float):
        return math.isfinite(v)
    if isinstance(v, list):
        return all(math.isfinite(x) for x in v if isinstance(x, float))
    return True


_FLOAT_FIELDS: dict[type, tuple[Callable | None, tuple[str, ...]]] = {}  # message class -> float scalars, arrays


def _float_fields(msg) -> tuple[Callable | None, tuple[str, ...]]:
    """The message class's float fields: a getter of its scalar ones (a tuple), and the names of its arrays."""
    cls = type(msg)
    found = _FLOAT_FIELDS.get(cls)
    if found is None:
        lengths = dict(zip(msg.ordered_fieldnames, msg.array_lengths, strict=True))  # pymavlink's: in wire order
        floats = [n for n, t in zip(msg.fieldnames, msg.fieldtypes, strict=True) if t in ("float", "double")]
        scalars = tuple(n for n in floats if not lengths[n])
        getter = (lambda m, n=scalars[0]: (getattr(m, n),)) if len(scalars) == 1 else \
            (operator.attrgetter(*scalars) if scalars else None)
        found = _FLOAT_FIELDS[cls] = (getter, tuple(n for n in floats if lengths[n]))
    return found


def finite_fields(msg, names: tuple[str, ...] | None = None) -> bool:
    """Whether every float field (or those `names`) of msg is finite. For every field, at C speed first: a sum of
    finite floats is finite unless it overflows, and a NaN or an infinity makes it non-finite; only a sum that is
    not finite is looked at field by field."""
    if names is None and not isinstance(msg, mavlink.MAVLink_unknown):
        getter, arrays = _float_fields(msg)
        try:
            total = (sum(getter(msg)) if getter is not None else 0.0) + sum(sum(getattr(msg, n)) for n in arrays)
        except TypeError:  # a field that is not a number (a message built by hand): the slow look decides
            total = math.nan
        if math.isfinite(total):
            return True
    return all(_finite(getattr(msg, name)) for name in (msg.get_fieldnames() if names is None else names))


class _Waiter:
    def __init__(self, pred: Callable[[mavlink.MAVLink_message], bool]):
        self.pred = pred
        self.event = threading.Event()
        self.msg: mavlink.MAVLink_message | None = None


class Link(VehicleProtocol):
    def __init__(self, connection: str, sysid: int = 255, compid: int = 191, clock: VehicleTime | None = None,
                 target_system: int = 1, target_component: int = 1, baud: int = 115200,
                 connect_timeout: float = 30.0, signing_key: bytes | None = None):
        self.connection = connection
        self.connect_timeout = connect_timeout  # wall s: for a TCP connect, and then for the first heartbeat
        self.said: deque[tuple[float, str]] = deque(maxlen=SAID_KEPT)  # (wall time, what pymavlink printed)
        self._said = _Said(self.said)
        PYMAVLINK_LOG.addHandler(self._said)
        self.sysid, self.compid = sysid, compid
        self.target_system, self.target_component = target_system, target_component
        self.clock = clock if clock is not None else FreeTime()  # vehicle time, and how to wait on it
        self.stats = LinkStats()
        self.listeners: list[Callable[[Received, str], None]] = []  # (message, "in" | "out")
        self.latest: dict[str, Received] = {}
        self.mode: str | None = None
        self.mode_command = "DO_SET_MODE"  # how modes are changed: SET_MODE where the vehicle refuses the command
        self.armed = False
        self.system_status = 0
        # heartbeats and sticks: the schedule and whose the sticks are (the keepalive process takes a copy at the fork)
        self.schedule = Keepalive(target_system=target_system, send=self._send_at)
        self.override_released_at: float | None = None  # vehicle s at which the last override's hold ran out
        self._ka_child: KeepaliveProcess | None = None  # the keepalive process, while it runs
        self.lease_guard = LeaseGuard()  # the executor's lease (autonomy/lease.py), as the keepalive thread holds it
        self._lease_told: tuple[float, LeaseTerms] | None = None  # (monotonic s, terms) last told the process
        self.keepalive_silence: Silence | None = None  # set when a keepalive went silent on an expired lease
        self.before_blocking: Callable[[float], None] | None = None  # told a blocking call's wall bound (the lease)
        self._ka_parser = mavlink.MAVLink(None)  # decodes what the keepalive process reports it sent
        self._send_lock = threading.Lock()
        self._keepalive_lock = threading.Lock()  # one keepalive tick at a time here, and none across a hand-over
        self._handed_over = threading.Event()  # the keepalive process confirmed a hand-over (its "handed_over")
        self._waiters: list[_Waiter] = []
        self._waiters_lock = threading.Lock()
        self._recent: dict[tuple[int, int], deque[bytes]] = {}  # per source: its last DUPLICATE_WINDOW frames
        self._recent_set: dict[tuple[int, int], set[bytes]] = {}
        self._last_seq: dict[tuple[int, int], int] = {}
        self._pending_seq: dict[tuple[int, int], int] = {}  # a jump waiting for the next frame to confirm it
        self.troubles: deque[LinkTrouble] = deque(maxlen=256)  # errors survived, for the executor to log
        self._trouble_counts: dict[tuple[str, str], int] = {}
        self._stall: tuple[int, float] = (0, 0.0)  # parser bytes pending, since when
        self._running = False
        self._threads: list[threading.Thread] = []
        self.events: deque[ClockEvent] = deque()  # reboots and clock corrections, for the executor to log
        self.last_critical_text = ""  # the vehicle's last CRITICAL-or-worse STATUSTEXT (which failsafe)
        # which vehicle murk flies, and the evidence that another one answers now (vehicle_change)
        self.identity: tuple[int, int, int] | None = None  # (sysid, type, autopilot) of the heartbeat start() took
        self.armed_by_murk = False  # arm() was confirmed and no disarm() since
        self._change: dict[str, str] = {}
        self._change_at: float | None = None
        self._boot_s: float | None = None  # our vehicle's newest time_boot_ms (s) the clock took
        self._boot_before_drop: float | None = None  # ... when the connection last dropped
        self._armed_before_drop = False  # murk's vehicle was armed (by murk) when the connection dropped
        self._check_boot = False  # on a reopened connection: our vehicle's first SYSTEM_TIME not seen yet
        self._check_heartbeat = False  # ... nor its first heartbeat
        self._dropped_at = 0.0  # monotonic s the connection last dropped
        self._retry_at: float | None = None  # monotonic s of the next reconnect try (None: not dropped)
        self._retry_wait = RECONNECT_FIRST_WAIT_S
        self._tries = 0  # reconnect tries since the drop
        device = connection
        if "," in connection and not connection.startswith(("udp", "tcp")):
            device, _, rate = connection.rpartition(",")  # serial as DEVICE,BAUD (MAVProxy's spelling)
            if rate.isdigit():
                baud = int(rate)
            else:
                device = connection
        retries = max(1, math.ceil(connect_timeout))
        try:
            if device.startswith("tcp:"):  # reconnects by the receive thread alone (ReconnectingTcp)
                mavutil.set_dialect("ardupilotmega")
                self.conn = ReconnectingTcp(device[4:], source_system=sysid, source_component=compid,
                                            retries=retries)
            else:
                self.conn = mavutil.mavlink_connection(device, baud=baud, source_system=sysid,
                                                       source_component=compid, dialect="ardupilotmega",
                                                       autoreconnect=True, retries=retries)
        except ModuleNotFoundError as exc:  # pymavlink imports pyserial only for a serial port
            PYMAVLINK_LOG.removeHandler(self._said)
            raise LinkError(f"cannot open {connection!r}: a serial link needs pyserial (no module {exc.name!r}): "
                            "pip install 'murk-marine[serial]'") from None
        except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors...
            PYMAVLINK_LOG.removeHandler(self._said)
            raise LinkError(f"cannot open {connection!r}: {exc}") from None
        if isinstance(self.conn, mavutil.mavuds):  # later reconnects (autoreconnect) as pymavlink tries by default
            self.conn.retries = RECONNECT_RETRIES
        self.signed = signing_key is not None
        if signing_key is not None:  # MAVLink 2 signing: everything we send is signed, unsigned answers refused
            self.conn.setup_signing(signing_key, sign_outgoing=True, link_id=LINK_ID)
            signed_receive.install(self.conn.mav)  # the signature before the timestamp (pymavlink's order is not)

    # ------------------------------------------------------------------ lifecycle
    def start(self, heartbeat_timeout: float = 30.0, other_wait_s: float = OTHER_VEHICLE_WAIT_S,
              check: Callable[[mavlink.MAVLink_message], None] | None = None) -> mavlink.MAVLink_message:
        """Start the threads and wait (wall seconds) for the autopilot heartbeat of `target_system`. Once another
        vehicle has heartbeated for `other_wait_s` with no word from ours, its heartbeat is taken instead, for
        `check` to refuse (autonomy/identity.py): the target is never rebound to whoever spoke first. `check` sees
        the heartbeat before anything but our heartbeats and neutral sticks is sent; it raises to refuse."""
        self._running = True
        ours = _Waiter(lambda m: probably_vehicle(m) and m.get_srcSystem() == self.target_system)
        other = _Waiter(probably_vehicle)
        with self._waiters_lock:
            self._waiters += [ours, other]  # before the receiver starts: the first heartbeat must not slip past
        self.clock.start(self)  # first: a keepalive process is forked before the receiver thread exists
        rx = threading.Thread(target=self._receive_loop, name=RECEIVE_THREAD, daemon=True)
        rx.start()
        self._threads.append(rx)
        deadline = time.monotonic() + heartbeat_timeout
        other_since: float | None = None
        try:
            self.clock.settle(self)
            while not ours.event.wait(0.2):
                now = time.monotonic()
                if other.event.is_set():
                    other_since = now if other_since is None else other_since
                    if now - other_since > other_wait_s:
                        break
                if now > deadline:
                    raise LinkError(f"no vehicle heartbeat on {self.connection} within {heartbeat_timeout:.0f} s")
                self.clock.poll(self)
        finally:
            with self._waiters_lock:
                self._waiters.remove(ours)
                self._waiters.remove(other)
        hb = ours.msg if ours.event.is_set() else other.msg
        if check is not None:
            check(hb)
        self.target_component = hb.get_srcComponent()
        self.identity = (hb.get_srcSystem(), hb.type, hb.autopilot)
        self.schedule.target_system = self.target_system
        self._to_keepalive("target", self.target_system, self.target_component)
        speedup = self.get_param("SIM_SPEEDUP", timeout=2.0)
        if speedup is not None and speedup > 0:
            self.clock.speedup = speedup
            child = self._ka_child
            if child is not None:  # the sticks paced for this rate from now, not from the next clock push
                child.push_clock(self.clock)
        return hb

    def start_keepalive_thread(self) -> None:
        """Heartbeats and MANUAL_CONTROL for a vehicle whose clock runs on its own: from a forked keepalive process
        (autonomy/keepalive.py) where the connection allows, watched by the keepalive thread, which sends them
        itself where it does not or once the process has died."""
        try:
            self._ka_child = KeepaliveProcess.fork(self.conn, self.schedule, self.lease_guard, self.clock, self.sysid,
                                                   self.compid)
        except OSError as exc:  # no fork, no socket pair: the thread does the work
            self._trouble("starting the keepalive process", exc)
            self._ka_child = None
        tx = threading.Thread(target=self._keepalive_loop, name=KEEPALIVE_THREAD, daemon=True)
        tx.start()
        self._threads.append(tx)

    @property
    def keepalive_process(self) -> KeepaliveProcess | None:
        return self._ka_child

    def close(self) -> None:
        """Stop the threads and the keepalive process and close the connection; never raises for a connection
        that died (what went wrong is a trouble), so the run's log is still finished."""
        self._running = False
        try:
            for t in self._threads:
                t.join(timeout=CLOSE_JOIN_S)
            child, self._ka_child = self._ka_child, None
            if child is not None:
                try:
                    child.stop()
                except OSError as exc:  # its socket pair or its pid already gone
                    self._trouble("stopping the keepalive process", exc)
            try:
                self.conn.close()
            except OSError as exc:  # closing a socket (or serial port) the vehicle already dropped
                self._trouble("closing the connection", exc)
        finally:
            PYMAVLINK_LOG.removeHandler(self._said)

    # ------------------------------------------------------------------ receiving
    def _receive_loop(self) -> None:
        while self._running:
            if getattr(self.conn, "dropped", None) is not None:  # a TCP connection that dropped (ReconnectingTcp)
                self._reconnect_step()
                continue
            try:
                msg = self.conn.recv_msg()
            except DECODE_ERRORS as exc:  # pymavlink on bytes it could not decode: counted, the loop goes on
                self.stats.decode_errors += 1
                self._trouble("decoding a frame", exc)
                continue
            except OSError as exc:  # the socket or serial port (a dropped TCP connection is reopened above)
                self._trouble("reading the connection", exc)
                time.sleep(0.05)
                continue
            if msg is None:
                self.stats.writes_dropped = getattr(self.conn, "writes_dropped", 0)  # kept by ReconnectingTcp
                self._unstick_parser()
                try:
                    self.conn.select(0.05)
                except OSError as exc:
                    self._trouble("waiting on the connection", exc)
                    time.sleep(0.05)
                continue
            self._handle(msg)

    def _reconnect_step(self) -> None:
        """The receive thread's part while the TCP connection is down: note the drop, then try to reopen it on the
        schedule (RECONNECT_FIRST_WAIT_S doubling to RECONNECT_MAX_WAIT_S), each failure a trouble. Giving up is not
        the link's call: to the executor the vehicle is silent (safety.link_loss.timeout)."""
        conn = self.conn
        now = time.monotonic()
        self.stats.writes_dropped = conn.writes_dropped
        if self._retry_at is None:  # the drop itself
            self.stats.connection_drops += 1
            self._retry_wait, self._tries = RECONNECT_FIRST_WAIT_S, 0
            self._retry_at = now + self._retry_wait
            self._boot_before_drop, self._armed_before_drop = self._boot_s, self.armed_by_murk and self.armed
            self._dropped_at = conn.dropped_at if conn.dropped_at is not None else now
            self._record_trouble("reading the connection", "dropped", f"the connection to {self.connection} "
                                 f"dropped ({conn.dropped}): reopening it, a try at most every "
                                 f"{RECONNECT_MAX_WAIT_S:g} s", lambda: "")
            return
        if now < self._retry_at:
            time.sleep(min(RECONNECT_POLL_S, self._retry_at - now))
            return
        self._tries += 1
        try:
            conn.reopen(RECONNECT_CONNECT_S)
        except OSError as exc:  # refused, unreachable, timed out: the vehicle is still gone
            self.stats.reconnect_failures += 1
            self._trouble(f"reopening the connection to {self.connection}", exc)
            self._retry_wait = min(2.0 * self._retry_wait, RECONNECT_MAX_WAIT_S)
            self._retry_at = time.monotonic() + self._retry_wait
            return
        down_s = time.monotonic() - self._dropped_at
        self.stats.reconnects += 1
        self._retry_at = None
        self._forget_streams()
        self._check_boot = self._check_heartbeat = True
        tries = f"{self._tries} {'try' if self._tries == 1 else 'tries'}"
        self._note_change("reconnected", f"the connection was reopened {down_s:.1f} s after it dropped ({tries})")
        self._record_trouble("reading the connection", "reconnected", f"the connection to {self.connection} "
                             f"was reopened {down_s:.1f} s after it dropped ({tries}); whoever answers is checked "
                             "against the vehicle murk connected to (boot time, identity, armed)", lambda: "")

    def _forget_streams(self) -> None:
        """A new connection is a new stream: sequence numbers, exact repeats and a stalled partial frame of the old
        one say nothing about it."""
        self._recent.clear()
        self._recent_set.clear()
        self._last_seq.clear()
        self._pending_seq.clear()
        self._stall = (0, 0.0)

    def _note_change(self, kind: str, text: str) -> None:
        """Evidence (of `kind`, see VehicleChange) that the vehicle answering may not be the one murk armed."""
        if kind not in self._change:
            self._change[kind] = text
            if self._change_at is None:
                self._change_at = self.clock.now()

    @property
    def checking_vehicle(self) -> bool:
        """A reopened connection whose vehicle's first SYSTEM_TIME or heartbeat has not come yet: whether it is
        the vehicle murk connected to is not known yet."""
        return self._check_boot or self._check_heartbeat

    @property
    def vehicle_change(self) -> VehicleChange | None:
        """What says that another vehicle answers now than the one murk connected to (None: nothing)."""
        change = dict(self._change)
        if not change:
            return None
        return VehicleChange(change, self._change_at if self._change_at is not None else self.clock.now())

    def _check_vehicle(self, msg, kind: str, ours: bool) -> None:
        """On a reopened connection: whether the vehicle speaking is still the one murk connected to. Its first
        SYSTEM_TIME against the boot time before the drop, its heartbeat's identity, and whether it is disarmed
        where murk had armed its vehicle. (A reboot on a connection that stayed up is the clock's ClockEvent.)"""
        if kind == "SYSTEM_TIME" and ours and self._check_boot:
            self._check_boot = False
            boot, before = msg.time_boot_ms / 1000.0, self._boot_before_drop
            if before is not None and boot < before - REBOOT_JUMP_S:  # one stamp on a new connection suffices
                self._note_change("boot", f"time_boot_ms on the reopened connection is {boot:.1f} s, it was "
                                  f"{before:.1f} s before the connection dropped (a reboot or a new process)")
        # only our vehicle's heartbeat: one of another sysid is not ours (ours stays silent: link_loss.timeout)
        if kind != "HEARTBEAT" or not ours or not probably_vehicle(msg) or self.identity is None:
            return
        if (msg.get_srcSystem(), msg.type, msg.autopilot) != self.identity:
            self._note_change("identity", f"its heartbeat says {describe(msg)}, murk connected to "
                              f"{_describe_identity(self.identity)}")
        if self._check_heartbeat:
            self._check_heartbeat = False
            if self._armed_before_drop and not msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                self._note_change("disarmed", "it answers disarmed; murk had armed its vehicle")

    def _handle(self, msg) -> None:
        try:
            self._on_message(msg)
        except Exception as exc:  # noqa: BLE001 - murk's own bug on one message must not kill the receiver
            self.stats.handler_errors += 1
            self._trouble(f"handling {msg.get_type()}", exc)

    def _trouble(self, what: str, exc: BaseException) -> None:
        """Count and keep an error the link survived; the first few of each kind keep their traceback."""
        self._record_trouble(what, type(exc).__name__, f"{type(exc).__name__}: {exc}",
                             lambda: "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))

    def _record_trouble(self, what: str, kind: str, error: str, tb: Callable[[], str]) -> None:
        key = (what, kind)
        n = self._trouble_counts.get(key, 0) + 1
        self._trouble_counts[key] = n
        if n <= TROUBLE_DETAIL:
            self.troubles.append(LinkTrouble(what, error, tb(), self.clock.now()))

    def _sequence(self, src: tuple[int, int], seq: int) -> None:
        """Sequence accounting per source. A jump counts as loss only when the next frame continues from it; a
        frame that fits no stream (a forged or corrupted one) is out of sequence, not loss."""
        last = self._last_seq.get(src)
        if last is None:
            self._last_seq[src] = seq
            return
        if seq == (last + 1) % 256:
            self._last_seq[src] = seq
            if src in self._pending_seq:
                self.stats.out_of_sequence += 1  # the frame that jumped was a stray
                del self._pending_seq[src]
            return
        pending = self._pending_seq.get(src)
        if pending is not None and seq == (pending + 1) % 256:
            self.stats.lost += (pending - last - 1) % 256
            self._last_seq[src] = seq
            del self._pending_seq[src]
            return
        if pending is not None:
            self.stats.out_of_sequence += 1
        self._pending_seq[src] = seq

    def _unstick_parser(self) -> None:
        """A parser that has held a partial frame for STALL_S with no byte arriving gives it up: a stray 0xFD
        and a length byte of line noise would otherwise swallow the frames after it, and on a quiet line (a
        lockstep simulator waits for us) they never complete. The first byte is dropped and the rest re-parsed.
        (pymavlink's parser keeps its buffer in `buf` from `buf_index`.)"""
        mav = self.conn.mav
        pending = mav.buf_len()
        now = time.monotonic()
        if pending == 0 or pending != self._stall[0]:
            self._stall = (pending, now)
            return
        if now - self._stall[1] < STALL_S:
            return
        self.stats.bad_data += 1
        mav.buf_index += 1
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        self._stall = (0, now)
        while (msg := mav.parse_char(b"")) is not None:
            self._handle(msg)

    def _rescan(self, bad) -> None:
        """A frame that failed its CRC may have swallowed real frames (noise that looked like a header): its
        bytes after the first go back to the parser, to be searched again."""
        data = bytes(bad.data)
        if len(data) > 1 and bad.reason != "Bad prefix":
            mav = self.conn.mav
            mav.buf[mav.buf_index:mav.buf_index] = data[1:]

    def _on_message(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.stats.bad_data += 1
            self._rescan(msg)
            return
        if kind.startswith("UNKNOWN"):  # an id outside the dialect: no CRC can be checked; logged raw
            self.stats.unknown += 1
            rec = Received(msg, self.clock.now(), time.time(), time_ok=False)
            self._tell_listeners(rec, "in")
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        buf = bytes(msg.get_msgbuf())
        recent = self._recent.setdefault(src, deque(maxlen=DUPLICATE_WINDOW))
        recent_set = self._recent_set.setdefault(src, set())
        if buf in recent_set:
            self.stats.duplicates += 1
            return
        if len(recent) == recent.maxlen:
            recent_set.discard(recent[0])
        recent.append(buf)
        recent_set.add(buf)
        self._sequence(src, msg.get_seq())
        if not finite_fields(msg):  # one scan for the common case; the fields murk uses only for a NaN frame
            if not finite_fields(msg, USED_FLOAT_FIELDS.get(kind, ())):
                self.stats.hostile += 1
                return
            self.stats.unknown_values += 1
        self.stats.received += 1
        time_ok = True
        ours = src == (self.target_system, self.target_component)
        if ours and getattr(msg, "time_boot_ms", 0):
            time_ok, clock_event = self.clock.observe(msg.time_boot_ms / 1000.0, kind)
            if not time_ok:
                self.stats.implausible_time += 1
            else:
                self._boot_s = msg.time_boot_ms / 1000.0
            if clock_event is not None:
                self.events.append(clock_event)
                # after murk armed it, the vehicle murk armed is not the one answering any more; before, a reboot
                # is only a reboot (and the first stamp, which the clock takes unchecked, may have been a forgery)
                if clock_event.kind == "reboot" and self.armed_by_murk:
                    self._note_change("boot", clock_event.text)
                    if self.armed_by_murk and not self.armed:
                        self._note_change("disarmed", "it answers disarmed; murk had armed its vehicle")
        self._check_vehicle(msg, kind, ours)
        now = self.clock.now()
        if not (kind == "COMMAND_ACK" and msg.command == LOCKSTEP_CMD):
            self.stats.last_heard[src] = now  # the simulator's clock machinery is not the vehicle speaking
        if kind == "HEARTBEAT" and src == (self.target_system, self.target_component):
            self.mode = mode_name(msg.custom_mode)
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.system_status = msg.system_status
        if kind == "STATUSTEXT" and msg.severity <= mavlink.MAV_SEVERITY_CRITICAL:
            self.last_critical_text = msg.text
        if kind == "MANUAL_CONTROL" and self.is_pilot_input(msg):
            self._pilot_input(now)  # another ground station's pilot has the sticks
        rec = Received(msg, now, time.time(), time_ok)
        self.latest[kind] = rec
        self._tell_listeners(rec, "in")
        with self._waiters_lock:
            for w in self._waiters:
                if not w.event.is_set() and w.pred(msg):
                    w.msg = msg
                    w.event.set()

    def _tell_listeners(self, rec: Received, direction: str) -> None:
        for cb in self.listeners:
            try:
                cb(rec, direction)
            except Exception as exc:  # noqa: BLE001 - one listener's bug (the recorder's) must not stop the others
                self.stats.handler_errors += 1
                self._trouble(f"listener {getattr(cb, '__qualname__', cb)} on {rec.msg.get_type()}", exc)

    def dead_threads(self) -> list[str]:
        """Names of the link's threads that have died while the link runs (the executor's watchdog)."""
        return [t.name for t in self._threads if self._running and not t.is_alive()]

    def unread_bytes(self) -> int | None:
        """Bytes the vehicle has sent that murk has not taken in yet: the kernel's receive queue of a TCP socket
        (FIONREAD) or a serial port (pyserial's in_waiting), plus what pymavlink holds unparsed. A receive thread
        that cannot keep up with the streams shows here first: murk is then acting on telemetry that much behind
        the vehicle. None where the connection cannot say (UDP: the kernel gives only the next datagram's size)."""
        port = getattr(self.conn, "port", None)
        try:
            if isinstance(port, socket.socket) and port.type == socket.SOCK_STREAM:
                queued = struct.unpack("i", fcntl.ioctl(port.fileno(), termios.FIONREAD, b"\0\0\0\0"))[0]
            elif hasattr(port, "in_waiting"):
                queued = int(port.in_waiting)
            else:
                return None
        except (OSError, ValueError):  # closed, or reconnecting
            return None
        parser = self.conn.mav
        return queued + max(0, len(parser.buf) - parser.buf_index)

    @property
    def keepalive_running(self) -> bool:
        return any(t.name == KEEPALIVE_THREAD and t.is_alive() for t in self._threads)

    def request(self, msg, pred, timeout: float = 1.5, retries: int = 3, advance: bool = True):
        """Send msg and wait for the answer pred picks, re-sending up to `retries` times. Before a re-send the
        clock may let vehicle time pass (`advance`: in lockstep an answer held back by latency comes only when the
        vehicle runs; the step command itself does not advance)."""
        with self._blocking(timeout * retries):
            return self._request(msg, pred, timeout, retries, advance)

    def _request(self, msg, pred, timeout: float, retries: int, advance: bool):
        with self.watching(pred) as w:
            for attempt in range(retries):
                self.send(msg)
                if w.event.wait(timeout):
                    return w.msg
                if advance and attempt < retries - 1:
                    self.clock.before_retry(self)
                    if w.event.is_set():
                        return w.msg
            return None

    @contextlib.contextmanager
    def watching(self, pred: Callable[[mavlink.MAVLink_message], bool]) -> Iterator[_Waiter]:
        """A waiter that sees every message received while the block runs (`pred` decides what satisfies it)."""
        w = _Waiter(pred)
        with self._waiters_lock:
            self._waiters.append(w)
        try:
            yield w
        finally:
            with self._waiters_lock:
                self._waiters.remove(w)

    # ------------------------------------------------------------------ sending
    def send(self, msg) -> None:
        self._send_at(msg, self.clock.now())

    def _send_at(self, msg, at: float) -> None:
        """Send, logged at vehicle time `at` (the keepalive schedule's instant)."""
        with self._send_lock:
            self.conn.mav.send(msg)
            self.stats.sent += 1
        self._tell_listeners(Received(msg, at, time.time()), "out")

    @property
    def manual_axes(self) -> tuple[int, int, int, int]:
        """The sticks our MANUAL_CONTROL carries (x, y, z, r)."""
        return self.schedule.axes

    @manual_axes.setter
    def manual_axes(self, axes) -> None:
        self.schedule.axes = tuple(axes)
        self._to_keepalive("axes", self.schedule.axes)

    @property
    def pilot_hold_s(self) -> float:
        """Vehicle s a pilot's override lasts after their last input (set before start(): the process inherits it)."""
        return self.schedule.pilot_hold_s

    @pilot_hold_s.setter
    def pilot_hold_s(self, seconds: float) -> None:
        self.schedule.pilot_hold_s = seconds

    @property
    def hands_off(self) -> bool:
        """Handed over to an operator: no MANUAL_CONTROL from murk at all."""
        return self.schedule.hands_off

    def is_pilot_input(self, msg) -> bool:
        """MANUAL_CONTROL from another station's pilot that the vehicle obeys (autonomy/keepalive.py)."""
        return is_pilot_input(msg, self.sysid, self.compid, self.target_system)

    @property
    def pilot_override(self) -> bool:
        """Another ground station's pilot has the sticks (until pilot_hold_s of vehicle time without their input)."""
        return self._check_override(self.clock.now())

    def _check_override(self, now: float) -> bool:
        ka = self.schedule
        was = ka.override
        on = ka.pilot_override(now)
        if was and not on:  # the hold ran out: murk's sticks resume (the process hears it too)
            self.override_released_at = ka.released_at
            self._to_keepalive("override", False, ka.pilot_seen_at)
        return on

    def _pilot_input(self, now: float) -> None:
        self.schedule.pilot_input(now)
        self._to_keepalive("override", True, now)

    def _to_keepalive(self, *record) -> None:
        child = self._ka_child
        if child is not None and not child.push(*record):
            self._record_trouble("telling the keepalive process", "push", f"{record[0]} not delivered",
                                 lambda: "")

    def send_raw(self, data: bytes) -> None:
        """Frames from elsewhere (a ground station murk relays for) to the vehicle, as they came."""
        with self._send_lock:
            self.conn.write(data)

    def pilot_input_seen(self, msg) -> None:
        """MANUAL_CONTROL seen on a relayed link: if it is a pilot's input (is_pilot_input), ours stop and the task
        pauses."""
        if not self.is_pilot_input(msg):
            return
        self._pilot_input(self.clock.now())

    def keepalive(self, neutral: bool = False) -> None:
        """Heartbeat at 1 Hz and MANUAL_CONTROL at MANUAL_HZ of vehicle time, whatever the vehicle is doing
        (`neutral`: neutral sticks instead of murk's, for an overdue lease)."""
        now = self.clock.now()
        self._check_override(now)  # a pilot's hold that ran out gives the sticks back (and says so) first
        with self._keepalive_lock:
            self.schedule.tick(now, neutral)

    def _keepalive_loop(self) -> None:
        """The keepalive thread: it watches the keepalive process and takes in what it reports; without one (or
        once it has died) it sends the heartbeats and sticks itself."""
        while self._running:
            child = self._ka_child
            if child is not None and child.alive:
                try:
                    child.sync(self.conn, self.clock, self._trouble)
                    for rec in child.reports(0.05):
                        self._keepalive_report(rec)
                    self.stats.keepalive_reports_dropped = child.dropped_reports
                    self.stats.keepalive_reports_unreadable = child.unreadable_reports
                except Exception as exc:  # noqa: BLE001 - the process goes on sending whatever we fail at here
                    self._trouble("watching the keepalive process", exc)
                    time.sleep(0.05)
                continue
            if child is not None:
                self._ka_child = None
                self._record_trouble("the keepalive process", "exit", f"exited with code {child.exit_code}: "
                                     "heartbeats and MANUAL_CONTROL go on from the keepalive thread", lambda: "")
            try:
                self._lease_allows()
            except Exception as exc:  # noqa: BLE001 - a dead socket reconnects (autoreconnect): keep trying, loudly
                self.stats.keepalive_errors += 1
                self._trouble("sending heartbeat / MANUAL_CONTROL", exc)
            time.sleep(max(0.002, min(0.05, self.clock.wall_for(1.0 / (4 * MANUAL_HZ)))))

    def _keepalive_report(self, rec: tuple) -> None:
        """A record from the keepalive process: a frame it sent (logged as ours), or an error it survived."""
        if rec[0] == "sent":  # ("sent", monotonic wall s, frame, the child's vehicle time when it sent it)
            msgs = [m for m in (self._ka_parser.parse_buffer(rec[2]) or []) if m.get_type() != "BAD_DATA"]
            ago = max(0.0, time.monotonic() - rec[1])
            # logged at our clock's vehicle time for the instant it went out: the child's own clock is re-anchored
            # only every CLOCK_PUSH_WALL_S, and a starved vehicle's rate moves in between (its stamps then showed
            # gaps of 1.2-1.7 s the vehicle never saw: 0.54-0.60 s, tests/test_keepalive_load.py)
            t = self.clock.at_wall(rec[1])
            for msg in msgs:
                self.stats.sent += 1
                self._tell_listeners(Received(msg, t, time.time() - ago), "out")
        elif rec[0] == "trouble":
            self.stats.keepalive_errors += 1
            self._record_trouble(rec[1], rec[2].split(":")[0], rec[2], lambda: rec[3])
        elif rec[0] == "handed_over":  # the process has taken the hand-over in: nothing more from it
            self._handed_over.set()
        elif rec[0] == "silenced":  # ("silenced", Silence fields): the process let the lease run out
            silence = Silence(*rec[1:])
            self.lease_guard.latch(silence)  # should the process die now, the thread stays silent too
            self.keepalive_silence = silence

    # ------------------------------------------------------------------ the executor's lease (autonomy/lease.py)
    @property
    def holds_sticks(self) -> bool:
        """murk's MANUAL_CONTROL is the vehicle's: no other pilot has the sticks and nobody was handed them."""
        return not self.hands_off and not self.pilot_override

    @contextlib.contextmanager
    def _blocking(self, wall_s: float) -> Iterator[None]:
        """A bounded blocking call of up to `wall_s`: the executor's lease is renewed for it, and back to its usual
        span once it returns (a frozen murk is not covered by a call it has finished)."""
        self._blocking_on(wall_s)
        try:
            yield
        finally:
            self._blocking_on(0.0)

    def _blocking_on(self, wall_s: float) -> None:
        if self.before_blocking is not None:
            self.before_blocking(wall_s)

    def grant_lease(self, terms: LeaseTerms, hold: bool = False) -> None:
        """The executor's renewal (only its main thread calls this: autonomy/lease.py Lease), to the keepalive."""
        self.lease_guard.renew(terms, hold)
        now, last = time.monotonic(), self._lease_told
        if hold or last is None or now - last[0] >= LEASE_TELL_WALL_S or terms.shorter_than(last[1]):
            self._lease_told = (now, terms)
            self._to_keepalive("lease", terms, hold)

    def resume_keepalive(self, terms: LeaseTerms) -> None:
        """After a silence: heartbeats and (neutral) sticks again, for the safe stop. The sticks go first."""
        self.manual_axes = NEUTRAL_STICKS
        self.lease_guard.resume(terms)
        self._to_keepalive("resume", terms)
        self.keepalive_silence = None

    def hand_over(self, wait_s: float = HAND_OVER_WAIT_S) -> bool:
        """The vehicle is an operator's from now on: nothing more from murk's keepalive, latched, neither
        MANUAL_CONTROL (ArduSub takes sticks from any sender with its GCS sysid: ours would overwrite the operator's
        joystick) nor heartbeats (they would keep its failsafes quiet for an operator who streams nothing). The
        keepalive thread's and the stepping loop's ticks stop here at once; the keepalive process is told and its
        answer waited for (up to `wait_s` wall s), after which no frame of its can still be on its way; without an
        answer it is stopped (the keepalive thread, handed over too, sends nothing in its place). Returns whether
        the process answered (True without one)."""
        with self._keepalive_lock:
            self.schedule.hand_over()
        child = self._ka_child
        if child is None or not child.alive:
            return True
        self._to_keepalive("hand_over")
        if self._handed_over.wait(wait_s):
            return True
        try:
            child.stop()
        except OSError as exc:  # its socket pair or its pid already gone
            self._trouble("stopping the keepalive process at a hand-over", exc)
        return False

    def _lease_allows(self) -> bool:
        """The keepalive thread's send, as the lease allows (the process has its own look, keepalive.py)."""
        state = self.lease_guard.step(self.clock.now(), time.monotonic(), self.holds_sticks)
        if state is KeepaliveState.SILENT:
            self.keepalive_silence = self.lease_guard.silence
            return False
        self.keepalive(neutral=state is KeepaliveState.NEUTRAL)
        return True
