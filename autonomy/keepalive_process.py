"""Heartbeats and MANUAL_CONTROL from a process of their own, so that nothing murk does can delay them.

ArduSub disarms when MANUAL_CONTROL stops for FS_PILOT_TIMEOUT (3 s of vehicle time) and holds, surfaces or disarms
when heartbeats stop for FS_GCS_TIMEOUT. At a speed-up of 20, 3 s of vehicle time are 150 ms of wall time: a
keepalive thread inside `murk run` shares the interpreter lock with the executor, the recorder and the learners, and
one that waits while a busy thread is descheduled under load misses that (the failure issue 20 measured). So the
keepalive is a forked child process with its own interpreter and its own timer on vehicle time (wall time x the
vehicle's measured rate, re-anchored on the parent's vehicle clock every CLOCK_PUSH_WALL_S): it owns a copy of the
link's `Keepalive` schedule (autonomy/keepalive.py) with a send path of its own and writes the frames to the vehicle
on the same connection (the inherited socket or serial port). What it sent comes back to the parent over a socket
pair, record by record, for the log and the link's counts; errors it survived come back as troubles. The parent
pushes what changes: the sticks, a pilot's override, the target system, the clock, a hand-over to an operator
(after which the child sends nothing, latched, and says so: `handed_over`), and a new socket after pymavlink
reconnects.

Where the OS allows it (root, or CAP_SYS_NICE / RLIMIT_RTPRIO), the child runs under real-time scheduling (SCHED_RR,
the lowest real-time priority), so that a machine whose cores are all busy still wakes it on time: on a 2-core
machine at a load average of 9 the largest gap between its wake-ups fell from about 120-200 ms to 13 ms. It blocks
between frames and uses a few per cent of a core; RLIMIT_RTTIME bounds what a runaway loop could take (the kernel
stops it, and the parent's keepalive thread carries on). Without the permission it runs as a normal process.

It speaks only for an executor that makes progress: the executor's lease (autonomy/lease.py) comes over the socket
pair, and the child asks its `LeaseGuard` before each send (neutral sticks once a renewal is overdue, silence once
the lease has expired, latched until the executor resumes it). It dies with `murk run`: the kernel kills it when its
parent dies (PR_SET_PDEATHSIG), and it exits when the socket pair closes. The child touches nothing another
thread could hold at the fork (no printing, no logging, no clock lock, no recorder): its clock, schedule, lease
guard and send path are its own objects, and it knows nothing of the Link. Where the connection is of a kind it
cannot write (anything but TCP, UDP and serial) the link keeps the in-process keepalive thread.

The keepalive's frames carry their own MAVLink sequence numbers (a receiver counting sequence gaps per link sees two
interleaved streams from murk's sysid/compid); frames are written whole, one system call each.
"""

from __future__ import annotations

import ctypes
import math
import os
import pickle
import resource
import select
import signal
import socket
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .keepalive import Keepalive
from .lease import KeepaliveState, LeaseGuard
from .wire import MANUAL_HZ

KEEPALIVE_LINK_ID = 2  # MAVLink 2 signing link_id of the keepalive process: a stream of its own beside the link's
PR_SET_PDEATHSIG = 1
RT_PRIORITY = 1  # the lowest SCHED_RR priority: above every normal process, below every real-time one
RT_CPU_LIMIT_US = (200_000, 500_000)  # RLIMIT_RTTIME soft / hard: CPU us without blocking before the kernel stops it
CLOCK_PUSH_WALL_S = 0.2  # how often the parent re-anchors the child's vehicle clock
RECORD_MAX = 4096  # bytes of one record on the socket pair
IDLE_WALL_S = 0.05  # the longest the child waits between looks
PUSH_WAIT_S = 0.5  # wall s the parent waits for room on the socket pair
REPORTS_PER_LOOK = 256  # records taken in at one look
PAIR_BUFFER = 1 << 20  # bytes asked for on each side of the socket pair (the OS may cap it)


class ParentClock(Protocol):
    """What the parent's vehicle clock tells the child (autonomy/vehicle_clock.py's VehicleClock has it)."""

    speedup: float

    @property
    def rate(self) -> float: ...

    def now(self) -> float: ...


@dataclass
class ChildClock:
    """The child's vehicle clock: the parent's vehicle time at a wall instant, run on at the vehicle's measured
    rate (`speedup`); `fastest` is the rate the vehicle may run at (its stated speed-up), which bounds the wall time
    between two MANUAL_CONTROL frames."""

    vehicle: float = 0.0
    wall: float = 0.0
    speedup: float = 1.0
    fastest: float = 1.0

    def now(self) -> float:
        return self.vehicle + (time.monotonic() - self.wall) * self.speedup

    def wall_for(self, vehicle_seconds: float) -> float:
        return vehicle_seconds / self.speedup if self.speedup > 0 else vehicle_seconds

    def manual_period_wall(self, vehicle_period: float) -> float:
        """The longest wall time between two MANUAL_CONTROL frames: `vehicle_period` at the fastest rate."""
        return vehicle_period / max(self.fastest, self.speedup, 1e-9)

    def anchor(self, vehicle: float, wall: float, speedup: float, fastest: float | None = None) -> None:
        ahead = self.now()
        self.speedup = speedup
        if fastest is not None:
            self.fastest = fastest
        self.vehicle, self.wall = vehicle, wall
        if self.now() < ahead:  # never backwards: hold the extrapolation until the parent's clock has caught up
            self.vehicle += ahead - self.now()


def writer_kind(conn) -> str | None:
    """How the child can write on this pymavlink connection: "tcp", "udp", "serial", or None (keep the thread)."""
    if isinstance(conn, mavutil.mavtcp):
        return "tcp"
    if isinstance(conn, mavutil.mavudp):
        return "udp"
    if isinstance(conn, mavutil.mavserial):
        return "serial"
    return None


def _udp_state(conn) -> dict:
    """A copy of where pymavlink's UDP connection sends (its peers): copied, so a later look sees what changed."""
    return {k: (set(v) if isinstance(v, set) else dict(v) if isinstance(v, dict) else v)
            for k, v in ((k, getattr(conn, k)) for k in ("clients", "clients_last_alive", "destination_addr",
                                                          "last_address", "broadcast") if hasattr(conn, k))}


def _send_record(sock: socket.socket, record: tuple, fds: list[int] | None = None) -> bool:
    """One record on the socket pair, whole or not at all (SOCK_SEQPACKET); False when it would block."""
    data = pickle.dumps(record)
    try:
        if fds:
            socket.send_fds(sock, [data], fds)
        else:
            sock.send(data)
    except (BlockingIOError, InterruptedError):
        return False
    return True


class KeepaliveProcess:
    """The parent's handle on the forked keepalive."""

    def __init__(self, pid: int, sock: socket.socket, kind: str):
        self.pid = pid
        self.sock = sock
        self.kind = kind
        self.ready = False
        self.realtime: bool | None = None  # whether the child runs under real-time scheduling (known once ready)
        self.exit_code: int | None = None
        self.dropped_reports = 0
        self.unreadable_reports = 0  # records from the child that did not unpickle (never expected: counted, kept)
        self.last_unreadable = ""
        self._conn_port = None
        self._udp: dict = {}
        self._last_clock_push = -math.inf
        self._pushed_speedup: float | None = None  # the stated speed-up the child last heard

    @classmethod
    def fork(cls, conn, schedule: Keepalive, guard: LeaseGuard, clock: ParentClock, sysid: int,
             compid: int) -> KeepaliveProcess | None:
        """Fork the keepalive for the pymavlink connection `conn` (its copies of `schedule` and `guard` are the
        child's); None where the connection is of a kind the child cannot write."""
        kind = writer_kind(conn)
        if kind is None:
            return None
        parent_sock, child_sock = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        for sock, opt in ((child_sock, socket.SO_SNDBUF), (parent_sock, socket.SO_RCVBUF)):
            sock.setsockopt(socket.SOL_SOCKET, opt, PAIR_BUFFER)  # room for the reports of a parent that lags
        parent_pid = os.getpid()
        child_clock = ChildClock(clock.now(), time.monotonic(), clock.rate, clock.speedup)  # before: no lock after
        pid = os.fork()
        if pid == 0:  # the child: never returns
            code = 0
            try:
                parent_sock.close()
                _child_main(conn, schedule, guard, child_sock, kind, parent_pid, child_clock, sysid, compid)
            except BaseException:  # noqa: BLE001 - whatever ends the child, it must leave through os._exit
                code = 1
            finally:
                os._exit(code)
        child_sock.close()
        parent_sock.setblocking(False)
        handle = cls(pid, parent_sock, kind)
        handle._conn_port = getattr(conn, "port", None)
        if kind == "udp":
            handle._udp = _udp_state(conn)
        return handle

    # ------------------------------------------------------------------ parent -> child
    def push(self, *record) -> bool:
        """Send a record to the child, waiting up to PUSH_WAIT_S for room; False if it could not go."""
        try:
            if _send_record(self.sock, record):
                return True
            _, writable, _ = select.select([], [self.sock], [], PUSH_WAIT_S)
            return bool(writable) and _send_record(self.sock, record)
        except (OSError, ValueError):
            return False

    def push_clock(self, clock: ParentClock) -> None:
        """Re-anchor the child's clock on the parent's now (any thread may: one record, one system call)."""
        now = time.monotonic()
        speedup = clock.speedup
        self._last_clock_push, self._pushed_speedup = now, speedup
        self.push("clock", clock.now(), now, clock.rate, speedup)

    def sync(self, conn, clock: ParentClock, trouble: Callable[[str, BaseException], None]) -> None:
        """Keep the child's clock anchored and its connection current (a reconnected socket, UDP peers). A new
        stated speed-up goes at once: until it arrives the child paces its sticks for the old one (at 1x where the
        vehicle runs at 20x, one MANUAL_CONTROL every 5 vehicle s: the start-up gap a vehicle armed into)."""
        if time.monotonic() - self._last_clock_push >= CLOCK_PUSH_WALL_S or \
                clock.speedup != self._pushed_speedup:
            self.push_clock(clock)
        port = getattr(conn, "port", None)  # read once: the receive thread may drop it (a lost connection) meanwhile
        if self.kind == "tcp" and port is not None and port is not self._conn_port:
            self._conn_port = port
            try:
                _send_record(self.sock, ("fd",), [port.fileno()])
            except (OSError, ValueError) as exc:  # closed between the look and the send: the next sync sends the next
                trouble("handing the keepalive process the reopened socket", exc)
                self._conn_port = None
        if self.kind == "udp":
            state = _udp_state(conn)
            if state != self._udp:
                self._udp = state
                self.push("udp", state)

    # ------------------------------------------------------------------ child -> parent
    def reports(self, timeout: float) -> list[tuple]:
        """The records the child sent (waiting up to `timeout` wall s for the first)."""
        out = []
        try:
            ready, _, _ = select.select([self.sock], [], [], timeout)
        except (OSError, ValueError):
            return out
        while ready and len(out) < REPORTS_PER_LOOK:
            try:
                data = self.sock.recv(RECORD_MAX)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if not data:
                break
            try:
                out.append(pickle.loads(data))
            except (pickle.UnpicklingError, EOFError, ValueError) as exc:  # counted: the link reports the count
                self.unreadable_reports += 1
                self.last_unreadable = f"{type(exc).__name__}: {exc}"
        for rec in out:
            if rec[0] == "ready":
                self.ready, self.realtime = True, bool(rec[1])
            elif rec[0] == "dropped":
                self.dropped_reports = rec[1]
        return out

    @property
    def alive(self) -> bool:
        if self.exit_code is not None:
            return False
        try:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
        except ChildProcessError:
            self.exit_code = -1
            return False
        if pid == 0:
            return True
        self.exit_code = os.waitstatus_to_exitcode(status)
        return False

    def stop(self, timeout: float = 2.0) -> None:
        self.push("stop")
        deadline = time.monotonic() + timeout
        while self.alive and time.monotonic() < deadline:
            time.sleep(0.01)
        if self.alive:
            try:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
            self.exit_code = -signal.SIGKILL
        self.sock.close()


# ---------------------------------------------------------------------- the child
class _ChildWriter:
    """Writes one frame with one system call on the inherited connection."""

    def __init__(self, conn, kind: str):
        self.conn, self.kind = conn, kind
        self.sock = conn.port if kind == "tcp" else None

    def write(self, frame: bytes) -> None:
        if self.kind == "tcp":
            sent = self.sock.send(frame)  # OSError (a dead socket) is the caller's trouble
            if sent != len(frame):
                raise OSError(f"partial write of a {len(frame)}-byte frame ({sent} bytes): the socket is full")
        elif self.kind == "udp":
            self.conn.write(frame)
        else:
            self.conn.port.write(frame)


def _realtime() -> bool:
    """SCHED_RR at the lowest real-time priority, bounded by RLIMIT_RTTIME; False where the OS refuses."""
    try:
        resource.setrlimit(resource.RLIMIT_RTTIME, RT_CPU_LIMIT_US)
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(RT_PRIORITY))
    except (OSError, ValueError, AttributeError):
        return False
    return True


@dataclass
class _Child:
    """What the child owns: the inherited connection, its copy of the schedule and the lease guard, its clock."""

    conn: object
    schedule: Keepalive
    guard: LeaseGuard
    clock: ChildClock
    writer: _ChildWriter


def _child_main(conn, schedule: Keepalive, guard: LeaseGuard, sock: socket.socket, kind: str, parent_pid: int,
                clock: ChildClock, sysid: int, compid: int) -> None:
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:
        pass
    if os.getppid() != parent_pid:  # the parent died before the death signal was set
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it stops us through the socket pair
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    realtime = _realtime()
    sock.setblocking(False)
    writer = _ChildWriter(conn, kind)
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    parent_signing = conn.mav.signing
    if parent_signing.secret_key is not None:  # signed as the parent signs, on a stream of its own (link_id)
        enc.signing.secret_key, enc.signing.sign_outgoing = parent_signing.secret_key, True
        enc.signing.timestamp, enc.signing.link_id = parent_signing.timestamp, KEEPALIVE_LINK_ID
    dropped = [0, 0]  # records the parent's full socket refused; the count last told

    def report(record: tuple) -> None:
        if not _send_record(sock, record):
            dropped[0] += 1

    last_manual_wall = [time.monotonic()]

    def child_send(msg, at: float) -> None:
        frame = bytes(msg.pack(enc))
        enc.seq = (enc.seq + 1) % 256
        writer.write(frame)
        sent = time.monotonic()
        if msg.get_type() == "MANUAL_CONTROL":
            last_manual_wall[0] = sent
        report(("sent", sent, frame, at))

    child = _Child(conn, schedule.with_send(child_send), guard, clock, writer)
    report(("ready", realtime))
    manual_s = 1.0 / MANUAL_HZ
    told_silence = False
    while True:
        period_wall = clock.manual_period_wall(manual_s)
        try:
            readable, _, _ = select.select([sock], [], [], max(0.002, min(IDLE_WALL_S, period_wall / 4.0)))
        except InterruptedError:
            readable = []
        if readable:
            if _child_commands(child, sock) == "stop":
                return
        now = clock.now()
        if time.monotonic() - last_manual_wall[0] >= clock.manual_period_wall(manual_s):
            # the vehicle may be running faster than measured (a starved simulator catching up): the sticks go
            # out at least every 1/MANUAL_HZ of vehicle time at its fastest rate, not only by the measured clock
            child.schedule.hurry_sticks(now)
        state = guard.step(now, time.monotonic(), child.schedule.holds_sticks(now))
        if state is KeepaliveState.SILENT:  # the executor stopped renewing its lease: nothing from murk's sysid
            if not told_silence:
                s = guard.silence
                told_silence = _send_record(sock, ("silenced", s.expired_at, s.silent_at, s.neutral_window))
            continue
        told_silence = False
        try:
            child.schedule.tick(clock.now(), neutral=state is KeepaliveState.NEUTRAL)
        except Exception as exc:  # noqa: BLE001 - a failed send is reported and retried; the child never stops
            report(("trouble", "sending heartbeat / MANUAL_CONTROL", f"{type(exc).__name__}: {exc}",
                    "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))[-2000:]))
        if dropped[0] != dropped[1] and _send_record(sock, ("dropped", dropped[0])):
            dropped[1] = dropped[0]


def _child_commands(child: _Child, sock: socket.socket) -> str | None:
    ka = child.schedule
    while True:
        try:
            data, fds, _flags, _addr = socket.recv_fds(sock, RECORD_MAX, 4)
        except (BlockingIOError, InterruptedError):
            return None
        if not data:
            return "stop"  # the parent closed its end: it has gone
        try:
            rec = pickle.loads(data)
        except (pickle.UnpicklingError, EOFError, ValueError) as exc:  # told to the parent as a trouble
            _send_record(sock, ("trouble", "reading the parent's record", f"{type(exc).__name__}: {exc}", ""))
            continue
        what = rec[0]
        if what == "stop":
            return "stop"
        if what == "axes":
            ka.axes = tuple(rec[1])
        elif what == "override":
            ka.override, ka.pilot_seen_at = rec[1], rec[2]
        elif what == "target":
            ka.target_system = rec[1]
        elif what == "clock":
            child.clock.anchor(*rec[1:5])
        elif what == "udp":
            for k, v in rec[1].items():
                setattr(child.conn, k, v)
        elif what == "lease":
            child.guard.renew(rec[1], rec[2])
        elif what == "resume":
            child.guard.resume(rec[1])
        elif what == "hands_off":
            ka.hands_off = rec[1]
        elif what == "hand_over":  # an operator has the vehicle: nothing more from us, latched; the parent waits
            ka.hand_over()  # for this answer, after which no frame of ours can still be on its way
            _send_record(sock, ("handed_over", time.monotonic()))
        elif what == "fd" and fds:
            child.writer.sock = socket.socket(fileno=fds[0])
