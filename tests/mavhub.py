"""A shared link for the tests, as BlueOS's router or mavlink-router makes one: every client sees everything the
vehicle sends (answers to the others included) and what the other clients send, and each client's frames reach the
vehicle whole.

`MavHub(port, route=True)` routes as mavlink-router does instead (its README, "Message Routing", and
Endpoint::accept_msg in src/mavlink-router/endpoint.cpp; https://github.com/mavlink-router/mavlink-router#message-routing,
and issue #388: "Only if there's a target address, the message will only be routed to the endpoint at which the
targeted system is connected ... It doesn't fall back to broadcast though, if a target address is not known"). Each
endpoint (the vehicle's connection, each client) remembers the (sysid, compid) pairs it has sent from; a frame is
offered to every endpoint but its own, and one endpoint takes it when: its sender is not one of that endpoint's
pairs (no loops), and it has no target system (or 0: a broadcast), or its target component is set and the endpoint
has that pair, or its target component is 0 / absent and the endpoint has that system. Everything else is dropped.
So MANUAL_CONTROL (its target system is the `target` field, as in MAVLink's C routing tables) and commands reach
the vehicle only, and a COMMAND_ACK only the station it answers: murk does not see another station's sticks or
commands, only its broadcasts (heartbeats) and the vehicle's."""

from __future__ import annotations

import os
import socket
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


def target_of(msg) -> tuple[int, int]:
    """(target system, target component) of a frame as MAVLink's routing reads them; -1 where it has no such field
    (MANUAL_CONTROL's target system is its `target`, pymavlink's mavparse.is_target_system_field)."""
    system = getattr(msg, "target" if msg.get_type() == "MANUAL_CONTROL" else "target_system", -1)
    return int(system), int(getattr(msg, "target_component", -1))


def accepts(ids: set[tuple[int, int]], msg) -> bool:
    """mavlink-router's Endpoint::accept_msg for an endpoint that has sent from `ids`."""
    src = (msg.get_srcSystem(), msg.get_srcComponent())
    if src in ids:
        return False
    system, component = target_of(msg)
    if system in (0, -1):
        return True
    if component > 0:
        return (system, component) in ids
    return any(s == system for s, _ in ids)


class MavHub:
    """`gate(msg)`, if given, is called (on that client's thread) before a client's frame goes to the vehicle; it may
    wait. `sent_to[c]` counts the bytes each client was sent, `frames_from[c]` the frames it sent that went on.
    `route`: mavlink-router's routing (above) instead of everything to everyone. `keep`: `passed` keeps every
    client frame, in order, as (the vehicle's time_boot_ms s when it passed, the client, the message)."""

    def __init__(self, vehicle_port: int, gate=None, route: bool = False, keep: bool = False):
        self.gate = gate
        self.route, self.keep = route, keep
        self.sent_to: dict[socket.socket, int] = {}
        self.frames_from: dict[socket.socket, int] = {}
        self.ids: dict[socket.socket, set[tuple[int, int]]] = {}  # per endpoint: the (sys, comp) it sent from
        self.passed: list[tuple[float, socket.socket, object]] = []
        self.vehicle_t = 0.0  # the vehicle's latest time_boot_ms, s
        self.vehicle = socket.create_connection(("127.0.0.1", vehicle_port))
        self.vehicle.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.ids[self.vehicle] = set()
        self.ls = socket.create_server(("127.0.0.1", 0))
        self.port = self.ls.getsockname()[1]
        self.clients: list[socket.socket] = []
        self.lock = threading.Lock()
        self.send_locks: dict[socket.socket, threading.Lock] = {}  # one writer at a time per client: frames whole
        threading.Thread(target=self._accept, daemon=True).start()
        threading.Thread(target=self._down, daemon=True).start()
        if route:  # the simulator greets a newcomer with its heartbeat: the vehicle's endpoint knows sysid 1 then
            deadline = time.monotonic() + 10
            while not self.ids[self.vehicle] and time.monotonic() < deadline:
                time.sleep(0.01)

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
                self.ids[c] = set()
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
            msgs = [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
            with self.lock:
                clients = list(self.clients)
                for m in msgs:
                    self.ids[self.vehicle].add((m.get_srcSystem(), m.get_srcComponent()))
                    if m.get_srcSystem() == 1 and getattr(m, "time_boot_ms", 0):
                        self.vehicle_t = max(self.vehicle_t, m.time_boot_ms / 1000.0)
                ids = {c: set(self.ids[c]) for c in clients}
            for c in clients:
                frames = b"".join(bytes(m.get_msgbuf()) for m in msgs if not self.route or accepts(ids[c], m))
                if frames:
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
                        self.ids[c].add((m.get_srcSystem(), m.get_srcComponent()))
                        if self.keep:
                            self.passed.append((self.vehicle_t, c, m))
                        if not self.route or accepts(self.ids[self.vehicle], m):
                            self.vehicle.sendall(frame)
                        others = [o for o in self.clients if o is not c and (not self.route or accepts(self.ids[o], m))]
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
