"""The wire: endpoints like ArduSub SITL (a TCP server, 127.0.0.1:5760 by default, and UDP out to 127.0.0.1:14550),
several clients at once, MAVLink 2 (ardupilotmega), one event loop that owns vehicle time.

Every client's bytes go through its own parser; bytes that are not MAVLink, frames with bad checksums and
messages that do not decode are dropped and counted. Telemetry and status texts go to every link; an answer
(COMMAND_ACK, a requested PARAM_VALUE, a mission transfer, a requested message) goes only to the link the request
came on, as ArduPilot answers on the requesting channel. Everything passes the fault injector (link pause,
one-way loss, latency); the lockstep step and its acknowledgement always pass.

Free-running, the clock never runs ahead in a burst that hides input: the messages that have arrived are taken in
between physics steps, and a simulator that has fallen more than MAX_DEBT_S of vehicle time behind (starved of CPU)
drops the debt and runs on slower, as ArduPilot SITL does, rather than racing through seconds of vehicle time
without hearing its ground station.
"""

from __future__ import annotations

import heapq
import math
import selectors
import socket
import struct
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .clock import FreeClock, LockstepClock
from .gcs_mavlink import GcsMavlink
from .signing import BAD, OK, UNSIGNED, LinkCounts, Signing
from .telemetry import COMP_AUTOPILOT, COMP_DVL, COMP_USBL, Encoder, Telemetry
from .vehicle import DT, Vehicle

MAV_CMD_LOCKSTEP = mavlink.MAV_CMD_USER_1  # 31010
PARSER_ERRORS = (mavlink.MAVError, struct.error, ValueError, TypeError, IndexError, OverflowError, KeyError,
                 UnicodeError)
FAULT_PARAMS = (b"SIM_LOSS_UP", b"SIM_LOSS_DN", b"SIM_PAUSE_S", b"SIM_LATENCY_MS")  # their reset always passes
SEV_WARNING = mavlink.MAV_SEVERITY_WARNING
ENFORCE_SYSID_BIT = 1  # MAV_OPTIONS bit 0: accept MAVLink only from the ground-station sysids
MAX_CLIENT_BUFFER = 8 * 1024 * 1024  # bytes queued to a slow TCP client before we drop it
CATCH_UP_WALL_S = 0.02  # wall s of physics steps between waits on the sockets
RECV_SIZE = 65536


@dataclass
class Stats:
    bytes_in: int = 0
    messages_in: int = 0
    messages_out: int = 0
    bad_frames: int = 0  # bytes that did not parse as MAVLink
    dropped_in: int = 0  # dropped by fault injection
    refused_sysid: int = 0  # dropped by sysid enforcement (MAV_OPTIONS bit 0)
    refused_signing: int = 0  # dropped by the signing check (unsigned where signing is required, bad, old)
    dropped_out: int = 0
    unknown_in: int = 0  # frames of message ids outside the dialect
    unpackable: int = 0  # outbound messages with a value no field can carry (dropped, reported on stderr)


@dataclass(eq=False)
class Peer:
    """One link: a TCP client, or one address on the UDP socket, with its own parser. It is what a received message
    came on and where an answer to it goes (`route` in gcs_mavlink.py): per-link state (the parser; MAVLink 2
    signing's refusals) lives here; the signing key and stream timestamps are the vehicle's (vehicle_sim/signing.py),
    so a parser reset cannot reopen replay. Compared by identity."""

    parser: mavlink.MAVLink = field(default_factory=lambda: _parser())
    signing: LinkCounts = field(default_factory=LinkCounts)
    addr: tuple | None = None  # UDP: the address an answer goes to
    client: TcpClient | None = None  # TCP: the connection an answer goes to


def _parser() -> mavlink.MAVLink:
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


def _fault_reset(msg: mavlink.MAVLink_message) -> bool:
    """A PARAM_SET that turns a link fault off: the injector never drops it, so a fault cannot lock the vehicle
    out of its own recovery."""
    if msg.get_type() != "PARAM_SET" or msg.param_value != 0:
        return False
    name = msg.param_id.encode() if isinstance(msg.param_id, str) else bytes(msg.param_id)
    return name.rstrip(b"\x00").upper() in FAULT_PARAMS


class TcpClient:
    def __init__(self, sock: socket.socket, addr):
        self.sock = sock
        self.addr = addr
        self.peer = Peer(client=self)
        self.out = bytearray()


class SimServer:
    def __init__(self, vehicle: Vehicle, tcp: tuple[str, int] | None = ("127.0.0.1", 5760),
                 udp_outs: list[tuple[str, int]] | None = None, speedup: float = 1.0, lockstep: bool = False,
                 udp_bind: str = "127.0.0.1", signing_key: bytes | None = None, sign_all_links: bool = False):
        self.v = vehicle
        self.tm = Telemetry(vehicle)
        self.enc = Encoder(int(vehicle.p["MAV_SYSID"]))
        self.gcs = GcsMavlink(vehicle, self.tm, self.send)
        self.lockstep = lockstep
        self.lock_clock = LockstepClock(DT)
        self.speedup = speedup
        vehicle.p.set("SIM_SPEEDUP", 0.0 if lockstep else speedup)
        self.stats = Stats()
        self.signing = Signing()
        self.sign_all_links = sign_all_links  # murk's own option: unsigned frames refused on TCP (SERIAL0) too
        self._signing_reported = (0, 0, 0)
        self._signing_report_t = -math.inf
        self.sel = selectors.DefaultSelector()
        self._wake, self._waker = socket.socketpair()  # stop() writes a byte: a waiting poll returns at once
        for s in (self._wake, self._waker):
            s.setblocking(False)
        self.sel.register(self._wake, selectors.EVENT_READ, ("wake", None))
        self.clients: list[TcpClient] = []
        self.listener: socket.socket | None = None
        self.udp: socket.socket | None = None
        self.udp_outs = list(udp_outs if udp_outs is not None else [("127.0.0.1", 14550)])
        self.udp_peers: dict[tuple, Peer] = {}
        self._delayed: list[tuple[float, int, bytes, object]] = []  # latency-injected frames and their link
        self._delayed_n = 0
        self._stopping = False  # set by stop(), also before serve_forever has begun
        self._origin_sent = False  # GPS_GLOBAL_ORIGIN and HOME_POSITION went out when the EKF got its origin
        self._announced = (vehicle.autopilot.mode, vehicle.autopilot.armed)
        if tcp is not None:
            ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            ls.bind(tcp)
            ls.listen(8)
            ls.setblocking(False)
            self.listener = ls
            self.sel.register(ls, selectors.EVENT_READ, ("listen", None))
        if self.udp_outs:
            us = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            us.bind((udp_bind, 0))  # loopback unless told: a stranger on the network cannot command the vehicle
            us.setblocking(False)
            self.udp = us
            self.sel.register(us, selectors.EVENT_READ, ("udp", None))

    @property
    def tcp_address(self) -> tuple[str, int] | None:
        return self.listener.getsockname() if self.listener else None

    def endpoints(self) -> list[str]:
        out = []
        if self.listener:
            h, p = self.tcp_address
            out.append(f"tcp: {h}:{p}")
        for h, p in self.udp_outs:
            bh, bp = self.udp.getsockname()
            out.append(f"udpout: {h}:{p} (from {bh}:{bp})")
        return out

    # ------------------------------------------------------------------ outbound
    def send(self, msg: mavlink.MAVLink_message, comp: int = COMP_AUTOPILOT, always: bool = False,
             to: Peer | None = None) -> None:
        """Send to every link, or only to `to` (the link a request came on)."""
        try:
            buf = self.enc.pack(msg, comp)
        except (struct.error, OverflowError, ValueError, TypeError) as exc:  # a value no field can carry: a bug
            self.stats.unpackable += 1
            self.gcs.report(f"could not pack {msg.get_type()}", exc)
            return
        self.stats.messages_out += 1
        if not always:
            now, p = self.v.time, self.v.p
            if self.v.faults.active("pause", now) or (p["SIM_LOSS_DN"] > 0 and
                                                      self.v.rng_faults.random() * 100 < p["SIM_LOSS_DN"]):
                self.stats.dropped_out += 1
                return
            if p["SIM_LATENCY_MS"] > 0:
                self._delayed_n += 1
                heapq.heappush(self._delayed, (now + p["SIM_LATENCY_MS"] / 1000.0, self._delayed_n, buf, to))
                return
        self._write(buf, to)

    def _write(self, buf: bytes, to: Peer | None = None) -> None:
        if to is not None:  # an answer: only its link, and nowhere if that link has gone
            if to.client is not None:
                if to.client in self.clients:
                    to.client.out += buf
                    self._flush_client(to.client)
            elif self.udp is not None and to.addr is not None:
                try:
                    self.udp.sendto(buf, to.addr)
                except OSError:
                    pass
            return
        for c in list(self.clients):
            c.out += buf
            self._flush_client(c)
        if self.udp:
            for dest in self.udp_outs:
                try:
                    self.udp.sendto(buf, dest)
                except OSError:
                    pass

    def _flush_client(self, c: TcpClient) -> None:
        if not c.out:
            return
        try:
            n = c.sock.send(c.out)
            del c.out[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._drop_client(c)
            return
        if len(c.out) > MAX_CLIENT_BUFFER:
            self._drop_client(c)
            return
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if c.out else 0)
        try:
            self.sel.modify(c.sock, events, ("tcp", c))
        except (KeyError, ValueError):
            pass

    def _drop_client(self, c: TcpClient) -> None:
        if c in self.clients:
            self.clients.remove(c)
            try:
                self.sel.unregister(c.sock)
            except (KeyError, ValueError):
                pass
            c.sock.close()

    # ------------------------------------------------------------------ inbound
    def _accept(self) -> None:
        try:
            sock, addr = self.listener.accept()
        except OSError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        c = TcpClient(sock, addr)
        self.clients.append(c)
        self.sel.register(sock, selectors.EVENT_READ, ("tcp", c))
        # a newcomer hears who we are and where the datum is straight away (once the EKF has one)
        for msg in (self.tm.heartbeat(), *(self.tm.origin_messages() if self.v.origin_known else ())):
            c.out += self.enc.pack(msg)
        self._flush_client(c)

    def set_signing_key(self, key: bytes, initial_timestamp: int = 0) -> None:
        """SETUP_SIGNING or a key file: check what comes in, sign what goes out (all zeros: signing off)."""
        self.signing.set_key(key, initial_timestamp)
        for m in self.enc.mav.values():
            m.signing.secret_key = self.signing.key
            m.signing.sign_outgoing = self.signing.active
            m.signing.timestamp = self.signing.timestamp

    def _signed_enough(self, peer: Peer, frame: bytes) -> bool:
        """With a key: a signed frame must verify; an unsigned one passes only on TCP (ArduPilot's SERIAL0, which
        accepts unsigned frames, compiled in) unless sign_all_links. Refusals are counted per link and reported."""
        verdict = self.signing.check(frame)
        counts = peer.signing
        if verdict == OK or (verdict == UNSIGNED and peer.client is not None and not self.sign_all_links):
            counts.accepted += 1
            return True
        if verdict == UNSIGNED:
            counts.unsigned += 1
        elif verdict == BAD:
            counts.bad += 1
        else:
            counts.old += 1
        self.stats.refused_signing += 1
        self._report_signing()
        return False

    def _report_signing(self) -> None:
        """A STATUSTEXT of the refusals so far, at most once a vehicle second."""
        if self.v.time - self._signing_report_t < 1.0:
            return
        peers = [c.peer for c in self.clients] + list(self.udp_peers.values())
        totals = tuple(sum(getattr(p.signing, k) for p in peers) for k in ("unsigned", "bad", "old"))
        if totals == self._signing_reported:
            return
        self._signing_reported, self._signing_report_t = totals, self.v.time
        self.send(self.tm.statustext(SEV_WARNING, "Signing refused: {} unsigned {} bad {} old".format(*totals)))

    def _receive(self, peer: Peer, data: bytes) -> None:
        self.stats.bytes_in += len(data)
        try:
            msgs = peer.parser.parse_buffer(data) or []
        except PARSER_ERRORS:  # pymavlink raises a zoo of types on hostile bytes; reset this peer's parser
            self.stats.bad_frames += 1
            peer.parser = _parser()
            return
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.stats.bad_frames += 1
                continue
            if kind.startswith("UNKNOWN"):  # an id outside the dialect: nothing to do with it
                self.stats.unknown_in += 1
                continue
            if self.signing.active and not self._signed_enough(peer, bytes(msg.get_msgbuf())):
                continue
            self.stats.messages_in += 1
            self._dispatch(msg, peer)

    def _dispatch(self, msg: mavlink.MAVLink_message, route: Peer | None = None) -> None:
        if msg.get_srcSystem() == int(self.v.p["MAV_SYSID"]):
            return  # our own echo
        if not self._sysid_accepted(msg):
            self.stats.refused_sysid += 1
            return
        if msg.get_type() == "SETUP_SIGNING":
            if self.gcs.for_us(msg.target_system):
                self.set_signing_key(bytes(msg.secret_key), msg.initial_timestamp)
            return
        if msg.get_type() == "COMMAND_LONG" and msg.command == MAV_CMD_LOCKSTEP:
            self._lockstep_command(msg, route)
            return
        p, now = self.v.p, self.v.time
        if not _fault_reset(msg) and (self.v.faults.active("pause", now) or (
                p["SIM_LOSS_UP"] > 0 and self.v.rng_faults.random() * 100 < p["SIM_LOSS_UP"])):
            self.stats.dropped_in += 1
            return
        self.gcs.handle(msg, route)
        self._announce_state()

    def _sysid_accepted(self, msg: mavlink.MAVLink_message) -> bool:
        """ArduPilot's accept_packet: with MAV_OPTIONS bit 0 (SYSID_ENFORCE) only the ground-station sysids
        MAV_GCS_SYSID..MAV_GCS_SYSID_HI are obeyed; RADIO / RADIO_STATUS always pass (its own system's components
        pass in ArduPilot; here they never reach this: the simulator takes its own sysid for its echo). Off by
        default, as in ArduPilot (stable ArduSub 4.5 has no enforcement at all)."""
        p = self.v.p
        if not int(p["MAV_OPTIONS"]) & ENFORCE_SYSID_BIT:
            return True
        sysid = msg.get_srcSystem()
        if msg.get_type() in ("RADIO", "RADIO_STATUS"):
            return True
        lo = int(p["MAV_GCS_SYSID"])
        return lo <= sysid <= max(lo, int(p["MAV_GCS_SYSID_HI"]))

    def _announce_state(self) -> None:
        """The autopilot's status texts and waypoint events, and a HEARTBEAT on every mode or arming change."""
        ap = self.v.autopilot
        for ev in ap.events:
            if ev.kind == "statustext":
                self.send(self.tm.statustext(ev.severity, ev.text))
            elif ev.kind == "item_reached":
                self.send(self.tm.item_reached(ev.seq))
                self.send(self.tm.mission_current())
        ap.events.clear()
        state = (self.v.autopilot.mode, self.v.autopilot.armed)
        if state != self._announced:
            self._announced = state
            self.send(self.tm.heartbeat())

    def _lockstep_command(self, msg, route: Peer | None = None) -> None:
        if not self.gcs.for_us(msg.target_system):
            return
        ack = mavlink.MAVLink_command_ack_message
        if not self.lockstep or not (math.isfinite(msg.param1) and math.isfinite(msg.param2)) \
                or not 0 <= msg.param1 <= 600_000:
            self.send(ack(MAV_CMD_LOCKSTEP, mavlink.MAV_RESULT_DENIED, 0, 0, msg.get_srcSystem(),
                          msg.get_srcComponent()), to=route)
            return
        ms, seq = msg.param1, msg.param2
        steps = self.lock_clock.steps_for(ms, int(seq))
        for _ in range(steps or 0):
            self.physics_step()
        self._release_delayed()
        self.send(ack(MAV_CMD_LOCKSTEP, mavlink.MAV_RESULT_ACCEPTED, 0, int(seq), msg.get_srcSystem(),
                      msg.get_srcComponent()), always=True, to=route)

    # ------------------------------------------------------------------ time
    def physics_step(self) -> None:
        if not self._origin_sent and self.v.origin_known:
            self._origin_sent = True
            for msg in self.tm.origin_messages():
                self.send(msg)
        out = self.v.step()
        now = self.v.time
        self.gcs.tick(now)
        self._announce_state()
        if out.dvl is not None:
            for msg in self.tm.dvl_messages(out.dvl):
                self.send(msg, COMP_DVL)
        for fix in out.usbl:
            self.send(self.tm.usbl_message(fix), COMP_USBL)
        for msg in self.tm.due(now):
            self.send(msg)

    def _release_delayed(self) -> None:
        now = self.v.time
        while self._delayed and self._delayed[0][0] <= now + 1e-9:
            _, _, buf, to = heapq.heappop(self._delayed)
            self._write(buf, to)

    def poll(self, timeout: float) -> None:
        for key, events in self.sel.select(timeout):
            kind, obj = key.data
            if kind == "listen":
                self._accept()
            elif kind == "udp":
                self._udp_read()
            elif kind == "wake":
                self._drain_wake()
            elif kind == "tcp":
                if events & selectors.EVENT_WRITE:
                    self._flush_client(obj)
                if events & selectors.EVENT_READ:
                    self._tcp_read(obj)

    def _tcp_read(self, c: TcpClient) -> None:
        try:
            data = c.sock.recv(RECV_SIZE)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop_client(c)
            return
        self._receive(c.peer, data)

    def _udp_read(self) -> None:
        for _ in range(64):
            try:
                data, addr = self.udp.recvfrom(RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            peer = self.udp_peers.get(addr)
            if peer is None:
                if len(self.udp_peers) > 64:
                    self.udp_peers.clear()
                peer = self.udp_peers[addr] = Peer(addr=addr)
            self._receive(peer, data)

    def serve_forever(self) -> None:
        if self.lockstep:
            while not self._stopping:
                self.poll(0.2)
            return
        clock = FreeClock(self.speedup)
        while not self._stopping:
            target = clock.target(self.v.time)
            started = time.monotonic()
            while self.v.time + DT <= target + 1e-9:
                self.physics_step()
                self.poll(0.0)  # what arrived meanwhile is heard before the next step, not after a burst
                if time.monotonic() - started > CATCH_UP_WALL_S:
                    break  # let the sockets breathe; the clock catches up on the next pass
            self._release_delayed()
            wait = clock.wall_until(self.v.time + DT)
            self.poll(min(max(wait, 0.0), 0.05))

    def stop(self) -> None:
        """End serve_forever (a signal handler may call it): a poll waiting for a client wakes at once."""
        self._stopping = True
        try:
            self._waker.send(b"\0")
        except OSError:  # full (a stop already pending) or closed: the flag is set either way
            pass

    def _drain_wake(self) -> None:
        try:
            while self._wake.recv(64):
                pass
        except (BlockingIOError, InterruptedError):
            pass

    def close(self) -> None:
        for c in list(self.clients):
            self._drop_client(c)
        for s in (self.listener, self.udp):
            if s is not None:
                try:
                    self.sel.unregister(s)
                except (KeyError, ValueError):
                    pass
                s.close()
        self.sel.close()
        self._wake.close()
        self._waker.close()
