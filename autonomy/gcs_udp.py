"""A ground station watching a murk run over UDP (`murk run --gcs-udp HOST:PORT`): QGroundControl listens on
UDP 14550 by default and shows the vehicle it hears.

Everything the vehicle sends murk is forwarded as it came (the same bytes, so QGC sees sysid 1, the autopilot's
own sequence numbers). Telemetry only: what the ground station sends back (heartbeats, parameter reads, an ARM
command) is counted and dropped, so nothing but murk commands the vehicle during a mission. `--gcs-udp-commands`
opts in: the station's frames go to the vehicle, and its MANUAL_CONTROL is a pilot taking over (murk pauses the
task, as for a pilot on the vehicle's own link).
"""

from __future__ import annotations

import os
import socket
import threading
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from .link import DECODE_ERRORS, Link, Received  # noqa: E402
from .wire import LOCKSTEP_CMD  # noqa: E402

RECV_SIZE = 65536
READ_RETRY_S = 0.05  # wall s before the relay reads again after a failed read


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
    passed: int = 0  # station messages sent to the vehicle (--gcs-udp-commands)
    send_errors: int = 0  # sends the network refused
    read_errors: int = 0  # reads the socket failed (the relay goes on reading)
    last_read_error: str = ""


class GcsUdp:
    def __init__(self, link: Link, host: str, port: int, commands: bool = False):
        self.link, self.dest, self.commands = link, (host, port), commands
        self.stats = GcsUdpStats()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        self.sock.settimeout(0.2)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._running = True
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
                self.stats.ignored += len(msgs)
                continue
            self.link.send_raw(data)
            self.stats.passed += len(msgs)
            for m in msgs:
                if m.get_type() == "MANUAL_CONTROL":
                    self.link.pilot_input_seen(m)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self.sock.close()
