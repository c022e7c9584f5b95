"""Failures that used to vanish are counted and said: the --gcs-udp relay's failed read, a log's unreadable
attached mission in `murk logs plot`."""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autonomy.gcs_udp import GcsUdp
from autonomy.logs import plots


class _FakeLink:
    target_system = 1

    def __init__(self):
        self.listeners = []

    def send_raw(self, data: bytes) -> None:
        pass

    def pilot_input_seen(self, msg) -> None:
        pass


class _FailingOnce:
    """A socket whose first read fails as a dead network would; then the real one."""

    def __init__(self, sock: socket.socket):
        self.sock, self.failed = sock, False

    def recvfrom(self, n: int):
        if not self.failed:
            self.failed = True
            raise OSError(101, "Network is unreachable")
        return self.sock.recvfrom(n)

    def __getattr__(self, name):
        return getattr(self.sock, name)


def test_a_failed_relay_read_is_counted_and_the_relay_reads_on():
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    relay = GcsUdp(_FakeLink(), "127.0.0.1", station.getsockname()[1])
    real = relay.sock
    relay.sock = _FailingOnce(real)
    try:
        deadline = time.monotonic() + 5.0
        while relay.stats.read_errors == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert relay.stats.read_errors == 1 and "Network is unreachable" in relay.stats.last_read_error
        hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mavlink.MAVLink(None, 255, 190))
        station.sendto(hb, real.getsockname())
        while relay.stats.ignored == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert relay._thread.is_alive() and relay.stats.ignored >= 1  # still reading after the failure
    finally:
        relay.sock = real
        relay.close()
        real.close()
        station.close()


class _Log:
    attachments = {"mission.yaml": b"tasks: [unclosed"}


def test_an_unreadable_attached_mission_is_said_and_the_default_goal_drawn(capsys):
    goal = plots._learn_spgp_goal(_Log())
    assert tuple(goal) == plots.DEFAULT_RING_GOAL
    err = capsys.readouterr().err
    assert "mission.yaml cannot be read" in err and err.count("\n") == 1
