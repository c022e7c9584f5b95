"""A MAVLink man in the middle for the tests: `murk run --connect tcp:127.0.0.1:<proxy.port>` talks to a simulator
through it, frame by frame, and the test rewrites or injects frames in either direction.

Both directions are parsed into whole frames (so an injected frame never splits a real one) and re-sent as they
came (bytes unchanged) unless a rewriter returns something else. `to_murk(frame, msg) -> list[bytes]` and
`to_vehicle(...)` see every frame; return `[frame]` to pass it, `[]` to drop it, more to inject.
"""

from __future__ import annotations

import os
import socket
import threading
from collections.abc import Callable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

Rewriter = Callable[[bytes, mavlink.MAVLink_message], list[bytes]]


def _pass(frame: bytes, msg) -> list[bytes]:
    return [frame]


class WireProxy:
    def __init__(self, vehicle_port: int, to_murk: Rewriter = _pass, to_vehicle: Rewriter = _pass):
        self.vehicle_port = vehicle_port
        self.to_murk, self.to_vehicle = to_murk, to_vehicle
        self.ls = socket.socket()
        self.ls.bind(("127.0.0.1", 0))
        self.ls.listen(1)
        self.port = self.ls.getsockname()[1]
        self.frames = {"to_murk": 0, "to_vehicle": 0}
        self.lock = threading.Lock()
        self._socks: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        try:
            murk, _ = self.ls.accept()
        except OSError:
            return
        vehicle = socket.create_connection(("127.0.0.1", self.vehicle_port))
        for s in (murk, vehicle):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._socks += [murk, vehicle]
        threading.Thread(target=self._pump, args=(vehicle, murk, "to_murk"), daemon=True).start()
        self._pump(murk, vehicle, "to_vehicle")

    def _pump(self, src: socket.socket, dst: socket.socket, direction: str) -> None:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        rewrite = self.to_murk if direction == "to_murk" else self.to_vehicle
        while True:
            try:
                data = src.recv(65536)
            except OSError:
                break
            if not data:
                break
            out = []
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                frame = bytes(msg.get_msgbuf())
                with self.lock:
                    self.frames[direction] += 1
                    out += rewrite(frame, msg)
            try:
                dst.sendall(b"".join(out))
            except OSError:
                break
        for s in (src, dst):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def close(self) -> None:
        self.ls.close()
        for s in self._socks:
            s.close()
