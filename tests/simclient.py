"""A small pymavlink ground station for the tests: launches `python -m vehicle_sim` as a real process and talks
to it over loopback TCP (never in-process), in lockstep by default so long runs are deterministic and fast."""

from __future__ import annotations

import math
import os
import re
import socket
import subprocess
import sys
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

LOCKSTEP = mavlink.MAV_CMD_USER_1


@dataclass
class Stamped:
    t: float  # vehicle time (s) at the end of the step it arrived in
    msg: mavlink.MAVLink_message


class SimProcess:
    """`with SimProcess(seed=1, params={...}) as sim:` -> sim.port, sim.proc."""

    def __init__(self, seed: int = 0, lockstep: bool = True, speedup: float | None = None,
                 params: dict[str, float] | None = None, extra: list[str] | None = None):
        self.args = [sys.executable, "-m", "vehicle_sim", "--tcp", "127.0.0.1:0", "--seed", str(seed)]
        self.args += ["--lockstep"] if lockstep else ["--speedup", str(speedup or 1.0)]
        if not any(a.startswith("--out") for a in (extra or [])):
            self.args += ["--out", "none"]
        for k, v in (params or {}).items():
            self.args += ["--param", f"{k}={v}"]
        self.args += extra or []
        self.proc: subprocess.Popen | None = None
        self.port = 0
        self.banner: list[str] = []

    def __enter__(self) -> SimProcess:
        self.proc = subprocess.Popen(self.args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError(f"simulator exited: {self.proc.stderr.read()}")
            self.banner.append(line.rstrip())
            m = re.search(r"tcp: ([\d.]+):(\d+)", line)
            if m:
                self.port = int(m.group(2))
            if "Ctrl-C" in line:
                return self
        raise RuntimeError("simulator did not start")

    def __exit__(self, *exc) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


class Client:
    def __init__(self, port: int, sysid: int = 255, compid: int = 191):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.t = 0.0  # vehicle time we have stepped to
        self.log: list[Stamped] = []
        self._seq = 0
        self._last_hb = -math.inf

    def close(self) -> None:
        self.sock.close()

    # ------------------------------------------------------------------ raw I/O
    def send(self, msg: mavlink.MAVLink_message) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendall(buf)

    def send_bytes(self, data: bytes) -> None:
        self.sock.sendall(data)

    def _read(self, timeout: float) -> list[mavlink.MAVLink_message]:
        self.sock.settimeout(timeout)
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return []
        if not data:
            raise ConnectionError("simulator closed the connection")
        msgs = [m for m in (self.parser.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        self.log.extend(Stamped(self.t, m) for m in msgs)
        return msgs

    def wait_for(self, pred, timeout: float = 5.0):
        """Read until a message satisfies pred (wall timeout); returns it or None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for m in self._read(0.2):
                if pred(m):
                    return m
        return None

    def drain(self, quiet: float = 0.05) -> list[mavlink.MAVLink_message]:
        out = []
        while True:
            got = self._read(quiet)
            if not got:
                return out
            out.extend(got)

    # ------------------------------------------------------------------ lockstep
    def step(self, ms: float = 20.0) -> list[mavlink.MAVLink_message]:
        """Advance the vehicle clock by ms; returns the messages of that span (the ACK included)."""
        self._seq += 1
        seq = self._seq
        start = len(self.log)
        self.send(mavlink.MAVLink_command_long_message(1, 1, LOCKSTEP, 0, ms, seq, 0, 0, 0, 0, 0))
        self.t += ms / 1000.0
        got = self.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == LOCKSTEP
                            and m.result_param2 == seq, timeout=30)
        if got is None:
            raise TimeoutError("no lockstep ack")
        return [s.msg for s in self.log[start:]]

    def run(self, seconds: float, step_ms: float = 100.0, heartbeat: bool = True, manual=None,
            every_step=None) -> list[Stamped]:
        """Step for `seconds` of vehicle time, heartbeating at 1 Hz and sending `manual` (x, y, z, r) each step."""
        start = len(self.log)
        n = int(round(seconds * 1000.0 / step_ms))
        for _ in range(n):
            if heartbeat and self.t - self._last_hb >= 1.0 - 1e-9:
                self.heartbeat()
                self._last_hb = self.t
            if manual is not None:
                self.manual(*manual)
            if every_step is not None:
                every_step(self)
            self.step(step_ms)
        return self.log[start:]

    # ------------------------------------------------------------------ helpers
    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def manual(self, x: int = 0, y: int = 0, z: int = 500, r: int = 0) -> None:
        self.send(mavlink.MAVLink_manual_control_message(1, x, y, z, r, 0))

    def command(self, cmd: int, *params: float, target: int = 1) -> mavlink.MAVLink_message | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mavlink.MAVLink_command_long_message(target, 1, cmd, 0, *p))
        return self.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout=3)

    def arm(self, force: bool = False):
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989 if force else 0)

    def set_mode(self, name: str):
        """MAV_CMD_DO_SET_MODE (base mode MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom mode `name`): the COMMAND_ACK,
        or None. ArduPilot acknowledges this command; a SET_MODE message it no longer answers (set_mode_message)."""
        from vehicle_sim.autopilot import MODES

        return self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODES[name])

    def set_mode_message(self, name: str, base_mode: int = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) -> None:
        """A SET_MODE message, sent and not waited for: ArduPilot answers it with no COMMAND_ACK (SIM_SET_MODE_ACK 1
        restores the old one); watch the HEARTBEAT and the STATUSTEXT."""
        from vehicle_sim.autopilot import MODES

        self.send(mavlink.MAVLink_set_mode_message(1, base_mode, MODES[name]))

    def set_param(self, name: str, value: float):
        self.send(mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32))
        return self.wait_for(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, timeout=3)

    def get_param(self, name: str) -> float | None:
        self.send(mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
        m = self.wait_for(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, timeout=3)
        return None if m is None else m.param_value

    def set_interval(self, msg_id: int, hz: float):
        us = -1 if hz < 0 else 0 if hz == 0 else 1e6 / hz
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, us)

    def of_type(self, kind: str, since: int = 0) -> list[Stamped]:
        return [s for s in self.log[since:] if s.msg.get_type() == kind]

    def latest(self, kind: str):
        for s in reversed(self.log):
            if s.msg.get_type() == kind:
                return s.msg
        return None


def truth_ne(msg, origin=None) -> tuple[float, float]:
    """SIM_STATE lat_int/lon_int -> NED north/east about `origin` (lat, lon[, alt]; the simulator's default, CMAC,
    unless given), m."""
    from vehicle_sim.geodesy import Origin

    o = Origin() if origin is None else Origin(*origin)
    return o.to_ne(msg.lat_int / 1e7, msg.lon_int / 1e7)


def truth_depth(msg, origin_alt: float | None = None) -> float:
    """SIM_STATE alt (m AMSL) -> depth below the surface (m), the surface at the origin's altitude (the simulator's
    default, CMAC's 584 m, unless given)."""
    from vehicle_sim.geodesy import Origin

    return (Origin().alt if origin_alt is None else origin_alt) - msg.alt
