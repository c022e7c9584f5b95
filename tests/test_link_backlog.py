"""How far murk's reading lags the vehicle: Link.unread_bytes counts what the vehicle has sent and the link has not
taken in (the kernel's queue plus pymavlink's unparsed bytes), every executor tick records it, the finished event
keeps the largest, and the log warns once it passes UNREAD_WARN_BYTES (murk at 20x on a loaded 2-core machine read
its telemetry tens of vehicle seconds late: docs/benchmarks.md)."""

from __future__ import annotations

import glob
import socket
import time

from logread import read_all
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autonomy import executor
from autonomy.link import Link
from autonomy.run import RunOptions, run_mission


def test_unread_bytes_are_what_the_vehicle_sent_and_the_link_has_not_read():
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(1)
        link = Link(f"tcp:127.0.0.1:{listener.getsockname()[1]}", connect_timeout=5)
        vehicle, _ = listener.accept()
        try:
            mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            frames = [bytes(mavlink.MAVLink_attitude_message(1000 + i, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav))
                      for i in range(200)]
            assert link.unread_bytes() == 0
            vehicle.sendall(b"".join(frames))
            deadline = time.monotonic() + 5
            while link.unread_bytes() < sum(map(len, frames)) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert link.unread_bytes() == sum(map(len, frames))
            for _ in range(50):  # the receive thread is not running: read by hand
                assert link.conn.recv_msg().get_type() == "ATTITUDE"
            assert link.unread_bytes() == sum(map(len, frames[50:]))
        finally:
            vehicle.close()
            link.close()


def test_each_tick_records_the_unread_bytes_and_a_late_reader_is_told(tmp_path, monkeypatch):
    late = executor.UNREAD_WARN_BYTES + 1
    monkeypatch.setattr(Link, "unread_bytes", lambda self: late)
    m = tmp_path / "m.yaml"
    m.write_text("name: late\nsafety: {geofence: {radius: 50}}\ntasks:\n  - {kind: hold, duration: 3, depth: 1}\n")
    res = run_mission(RunOptions(mission=str(m), speedup=5.0, log_dir=str(tmp_path / "logs"), quiet=True),
                      out=lambda s: None, err=lambda s: None)
    assert res.code == 0, res.outcome
    topics = read_all(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])
    ticks = topics["/executor/tick"]
    assert ticks and all(d["unread_bytes"] == late for _, d in ticks)
    finished = [d for _, d in topics["/mission/events"] if d["event"] == "finished"][0]["detail"]
    assert finished["unread_bytes_max"] == late
    warnings = [d["message"] for _, d in topics["/log"] if "reading the vehicle's telemetry late" in d["message"]]
    assert len(warnings) == 1, warnings  # said once, not at every tick
