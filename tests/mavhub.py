"""A shared link for the tests, as BlueOS's router or mavlink-router makes one: every client sees everything the
vehicle sends (answers to the others included) and what the other clients send, and each client's frames reach the
vehicle whole."""

from __future__ import annotations

import os
import socket
import threading

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


class MavHub:
    """`gate(msg)`, if given, is called (on that client's thread) before a client's frame goes to the vehicle; it may
    wait. `sent_to[c]` counts the bytes each client was sent, `frames_from[c]` the frames it sent that went on."""

    def __init__(self, vehicle_port: int, gate=None):
        self.gate = gate
        self.sent_to: dict[socket.socket, int] = {}
        self.frames_from: dict[socket.socket, int] = {}
        self.vehicle = socket.create_connection(("127.0.0.1", vehicle_port))
        self.vehicle.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.ls = socket.create_server(("127.0.0.1", 0))
        self.port = self.ls.getsockname()[1]
        self.clients: list[socket.socket] = []
        self.lock = threading.Lock()
        self.send_locks: dict[socket.socket, threading.Lock] = {}  # one writer at a time per client: frames whole
        threading.Thread(target=self._accept, daemon=True).start()
        threading.Thread(target=self._down, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                c, _ = self.ls.accept()
            except OSError:
                return
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self.lock:
                self.send_locks[c] = threading.Lock()
                self.sent_to[c], self.frames_from[c] = 0, 0
                self.clients.append(c)
            threading.Thread(target=self._up, args=(c,), daemon=True).start()

    def _down(self) -> None:  # the vehicle's frames to every client, whole (another client's may come between)
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        while True:
            try:
                data = self.vehicle.recv(65536)
            except OSError:
                return
            if not data:
                return
            frames = b"".join(bytes(m.get_msgbuf()) for m in parser.parse_buffer(data) or []
                              if m.get_type() != "BAD_DATA")
            with self.lock:
                clients = list(self.clients)
            for c in clients:
                self._to(c, frames)

    def _up(self, c: socket.socket) -> None:  # one client's frames to the vehicle, whole
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        while True:
            try:
                data = c.recv(65536)
            except OSError:
                return
            if not data:
                return
            for m in parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    frame = bytes(m.get_msgbuf())
                    if self.gate is not None:
                        self.gate(m)
                    with self.lock:
                        self.frames_from[c] += 1
                        self.vehicle.sendall(frame)
                        others = [o for o in self.clients if o is not c]
                    for o in others:
                        self._to(o, frame)

    def _to(self, c: socket.socket, data: bytes) -> None:
        try:
            with self.send_locks[c]:
                c.sendall(data)
                self.sent_to[c] += len(data)
        except OSError:
            with self.lock:
                if c in self.clients:
                    self.clients.remove(c)

    def close(self) -> None:
        self.ls.close()
        with self.lock:
            for c in self.clients:
                c.close()
        self.vehicle.close()
