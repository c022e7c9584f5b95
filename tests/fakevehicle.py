"""A fake vehicle for the tests: whatever heartbeat and answers a test needs, on loopback TCP."""

from __future__ import annotations

import os
import socket
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


class FakeVehicle:
    """A TCP server that heartbeats as (sysid, MAV_TYPE) at 10 Hz, keeps what arrives, and sends what
    `answer(msg)` returns for each message (messages, packed with its own MAVLink)."""

    def __init__(self, sysid: int, mav_type: int, answer=None):
        self.answer = answer
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.mav_type = mav_type
        self.received: list = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        self.srv.settimeout(0.1)
        conn = None
        while not self.stop.is_set():
            if conn is None:
                try:
                    conn, _ = self.srv.accept()
                    conn.settimeout(0.1)
                except TimeoutError:
                    continue
            hb = mavlink.MAVLink_heartbeat_message(self.mav_type, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                                                   mavlink.MAV_STATE_STANDBY, 3)
            try:
                conn.sendall(packed(hb, self.mav))
                data = conn.recv(65536)
                if not data:
                    conn = None
                    continue
                for m in self.parser.parse_buffer(data) or []:
                    if m.get_type() != "BAD_DATA":
                        self.received.append(m)
                        for reply in (self.answer(m) if self.answer else []):
                            conn.sendall(packed(reply, self.mav))
            except TimeoutError:
                pass
            except OSError:
                conn = None
            time.sleep(0.02)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.srv.close()


def packed(msg, mav: mavlink.MAVLink) -> bytes:
    """msg as mav sends it: its next sequence number (msg.pack alone does not advance it)."""
    frame = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return frame
