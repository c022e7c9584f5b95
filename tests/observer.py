"""A passive observer of a simulator for the tests: a TCP client that sends nothing and reads the vehicle's own view
(its time, arming, mode, depth and ground-truth position from SIM_STATE, its STATUSTEXT), and a proxy that records
what murk sends to the vehicle, frame by frame, with the wall time it passed."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client
from wireproxy import WireProxy

from vehicle_sim.geodesy import CMAC

EARTH_M_PER_DEG = 111_319.49  # metres per degree of latitude (and of longitude at the equator)


@dataclass
class Sample:
    t: float  # the vehicle's time_boot_ms, s
    wall: float  # time.monotonic() when it was read
    n: float  # m north of CMAC (the simulator's default origin)
    e: float
    depth: float
    armed: bool


@dataclass
class Observer:
    """`Observer(port)`, then `poll(seconds)` to read; the state is the latest the vehicle said."""

    port: int
    t: float = 0.0
    armed: bool | None = None
    mode: int | None = None
    depth: float | None = None
    disarmed_at: float | None = None
    samples: list[Sample] = field(default_factory=list)
    texts: list[tuple[float, str]] = field(default_factory=list)

    def __post_init__(self):
        self.sock = socket.create_connection(("127.0.0.1", self.port))
        self.sock.settimeout(0.1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True

    def poll(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            if not data:
                return
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA" and m.get_srcSystem() == 1:
                    self._take(m)

    def _take(self, m) -> None:
        self.t = max(self.t, getattr(m, "time_boot_ms", 0) / 1000.0)
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if self.armed and not armed and self.disarmed_at is None:
                self.disarmed_at = self.t
            self.armed, self.mode = armed, m.custom_mode
        elif kind == "SIM_STATE":
            self.depth = CMAC[2] - m.alt
            n = (m.lat_int / 1e7 - CMAC[0]) * EARTH_M_PER_DEG
            e = (m.lon_int / 1e7 - CMAC[1]) * EARTH_M_PER_DEG * math.cos(math.radians(CMAC[0]))
            self.samples.append(Sample(self.t, time.monotonic(), n, e, self.depth, bool(self.armed)))
        elif kind == "STATUSTEXT":
            self.texts.append((self.t, m.text))

    def wait(self, until, timeout: float) -> bool:
        """Poll until `until(self)` holds or `timeout` wall s pass."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if until(self):
                return True
            self.poll(0.1)
        return until(self)

    def travelled_since(self, wall: float) -> float:
        """The largest horizontal distance (m, from ground truth) from where the vehicle was at wall time `wall`
        (horizontal: a disarmed vehicle rises on its buoyancy, which is no runaway)."""
        after = [s for s in self.samples if s.wall >= wall]
        if not after:
            return 0.0
        s0 = after[0]
        return max(math.hypot(s.n - s0.n, s.e - s0.e) for s in after)

    def travelled_since_vehicle(self, t: float) -> float:
        """As travelled_since, from where the vehicle was at its own time `t` (s, time_boot_ms)."""
        after = [s for s in self.samples if s.t >= t]
        if not after:
            return 0.0
        s0 = after[0]
        return max(math.hypot(s.n - s0.n, s.e - s0.e) for s in after)

    def speed_before(self, wall: float, span_s: float = 1.0) -> float | None:
        """The horizontal ground speed (m per vehicle s, from ground truth) over the last `span_s` vehicle s of
        samples read before wall time `wall`; None when fewer than two samples span it."""
        before = [s for s in self.samples if s.wall < wall]
        if len(before) < 2:
            return None
        last = before[-1]
        first = next((s for s in before if s.t >= last.t - span_s), before[0])
        if last.t <= first.t:
            return None
        return math.hypot(last.n - first.n, last.e - first.e) / (last.t - first.t)

    def close(self) -> None:
        self.sock.close()


@dataclass
class Sent:
    wall: float  # time.monotonic() when the proxy passed it on
    kind: str
    src: tuple[int, int]
    msg: mavlink.MAVLink_message


class RecordingProxy(WireProxy):
    """A WireProxy in front of the vehicle that keeps every frame murk sends (`sent`)."""

    def __init__(self, vehicle_port: int):
        self.sent: list[Sent] = []
        super().__init__(vehicle_port, to_vehicle=self._keep)

    def _keep(self, frame: bytes, msg) -> list[bytes]:
        self.sent.append(Sent(time.monotonic(), msg.get_type(), (msg.get_srcSystem(), msg.get_srcComponent()), msg))
        return [frame]

    def from_murk(self, kinds: tuple[str, ...], sysid: int = 255, after: float = -math.inf) -> list[Sent]:
        return [s for s in list(self.sent) if s.kind in kinds and s.src[0] == sysid and s.wall >= after]


def act_when_armed(port: int, act: Callable[[Client], None], sysid: int = 42) -> threading.Thread:
    """A second ground station (sysid/1) on the simulator that waits for the vehicle to arm, then does
    `act(client)`: a stranger's PARAM_SET or mission upload, a change to the world."""
    def run():
        c = Client(port, sysid=sysid, compid=1)
        try:
            c.heartbeat()  # a ground station that says hello: the vehicle streams to it from then on
            armed = c.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
                               and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, timeout=120)
            if armed is not None:
                act(c)
        finally:
            c.close()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t
